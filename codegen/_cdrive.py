"""A first result without numba: one plain Dormand-Prince run in C, on the model's kernels.

Loading numba's compiled integrators costs about 0.7 s in every new process (numba's
own start-up: its import and the registries its first compiled function needs), more
than a small model takes to derive and build. :class:`Runner` does the one run that
:meth:`codegen.CompiledModel.simulate` most often starts with, a plain Dormand-Prince run
(one mode, no transitions), in C: ``codegen/csrc/bl_drive.c`` on the C port of the
integrator (``bl_dopri5.c``, the same operations in the same order as the compiled
integrator, with the same C kernels), through ctypes. It writes the same arrays as the
compiled ``integrate`` (:mod:`codegen._abi`), so the result is decoded by the same code
and is the same to the last bit (tests/codegen/test_cdrive.py compares the two on
models with events, inputs, closed chains, outputs and failures).

When it is used (:func:`wanted`, ``$BONDLEG_DRIVER``):

* ``auto`` (default): for the plain Dormand-Prince runs of :meth:`CompiledModel.simulate`
  as long as this process has not loaded the compiled ``integrate`` (any other run:
  another method, a batch, a hybrid run, a prepared run, loads it, and from then on
  every run takes it: it is 3-5 us a call faster than this path through ctypes);
* ``numba``: never;
* ``c``: for every such run, loaded integrators or not.

Without a C compiler the compiled integrators serve every run.

Trust. The library is code: it is built from the package's own C files into the
private cache (``<cache>/integrators``), named by the sha256 of those files, the
compiler's identity and the flags, with a checksum beside it, and loaded from there
only (:func:`codegen.cache.load_binary`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
import threading
import warnings
from importlib import resources
from pathlib import Path

import numpy as np

from . import _abi, _cbuild, cache, integrators
from .errors import CodegenCacheWarning, CodegenError

__all__ = ["library", "wanted", "servable", "Runner", "DRIVERS", "SOURCES", "EXTRA_FLAGS"]

#: Values of ``$BONDLEG_DRIVER``.
DRIVERS = ("auto", "c", "numba")
#: The C files of the driver library (codegen/csrc), all part of its content hash.
SOURCES = ("bl_dopri5.c", "bl_drive.c")
HEADERS = ("bl_dopri5.h", "bl_model.h")
#: Its flags beyond those of every shared library (codegen._cbuild.compile_shared: -O2,
#: C99, symbols hidden but ``bl_drive``): as the kernels', no FMA contraction.
EXTRA_FLAGS = ("-ffp-contract=off", "-fno-math-errno")

_STATE: dict = {}  # "lib": (ctypes function) or False (no compiler / failed)
_LOCK = threading.Lock()
_F64, _I64 = np.float64, np.int64
_READY = integrators.READY
_P = ctypes.c_void_p


def _texts() -> dict:
    base = resources.files("codegen") / "csrc"
    return {name: (base / name).read_text(encoding="utf-8") for name in SOURCES + HEADERS}


def _name(texts: dict, ident: str) -> str:
    h = hashlib.sha256()
    flags = " ".join((*_cbuild.SHARED_FLAGS, *EXTRA_FLAGS))  # what compile_shared runs
    for part in (*(f"{k}\0{v}" for k, v in sorted(texts.items())), ident, flags):
        h.update(part.encode())
        h.update(b"\0")
    return f"bl_{h.hexdigest()[:32]}.so"


def _build(cc, texts):
    def build(out: Path):
        with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
            for name, text in texts.items():
                (Path(tmp) / name).write_text(text, encoding="utf-8")
            _cbuild.compile_shared(cc, [Path(tmp) / s for s in SOURCES], out, include=[tmp],
                                   extra=EXTRA_FLAGS)
    return build


def library(build: bool = True):
    """The driver's ctypes function ``bl_drive``, or None without a C compiler.

    Built into the cache on first use (about 0.5 s), loaded from there afterwards; with
    ``build=False`` only an existing build is loaded.

    A compiler that fails on it (a bug) or a library that does not load gives None, with a
    :class:`CodegenCacheWarning`, once per process: the compiled integrators run instead.
    """
    got = _STATE.get("lib")
    if got is not None:
        return got or None
    from . import _ckernels

    with _LOCK:
        got = _STATE.get("lib")
        if got is not None:
            return got or None
        ident = _ckernels.compiler_identity()
        if ident is None:
            _STATE["lib"] = False
            return None
        cc, text = ident
        texts = _texts()
        name = _name(texts, text)
        path = cache.load_binary(name, folder="integrators")
        if path is None and not build:
            return None
        try:
            if path is None:
                path = cache.store_binary(name, _build(cc, texts), folder="integrators")
            try:
                lib = ctypes.CDLL(str(path))
            except OSError:  # a library that does not load: built again, once
                path.unlink(missing_ok=True)
                path = cache.store_binary(name, _build(cc, texts), folder="integrators")
                lib = ctypes.CDLL(str(path))
        except (CodegenError, OSError) as err:
            # the compiled integrators serve every run instead (slower to start, the same bits)
            warnings.warn(f"the C driver of first runs is not available ({err}); the compiled "
                          "integrators run instead", CodegenCacheWarning, stacklevel=3)
            _STATE["lib"] = False
            return None
        fn = lib.bl_drive
        fn.argtypes = (_P, _P, _P)
        fn.restype = ctypes.c_int
        _STATE["lib"] = fn
        _STATE["keep"] = lib
        return fn


def wanted() -> bool | None:
    """Whether a plain Dormand-Prince run goes to the C driver now: True, False, or None
    (``auto``: only while the compiled integrator is not loaded in this process).

    Raises
    ------
    CodegenError
        On an unknown ``$BONDLEG_DRIVER``.
    """
    want = os.environ.get("BONDLEG_DRIVER", "auto").strip().lower() or "auto"
    if want not in DRIVERS:
        raise CodegenError(f"BONDLEG_DRIVER is {want!r}; use one of {', '.join(DRIVERS)}")
    return None if want == "auto" else want == "c"


def servable(a: list) -> bool:
    """Whether the argument list `a` (:data:`codegen._abi.INTEGRATE_ARGS` order) is a run
    the driver does: Dormand-Prince, one mode without transitions, no section."""
    ix = _abi.INTEGRATE_ARGS.index
    iopt = a[ix("iopt")]
    return (int(iopt[_abi.O_METHOD]) == _abi.METHOD_DOPRI5 and a[ix("trans")].shape[0] == 0
            and a[ix("modes")].shape[0] == 1 and int(iopt[_abi.O_MODE0]) == 0
            and int(iopt[_abi.O_SECTION]) < 0 and int(iopt[_abi.O_STRIDES]) == 0)


_IX = {name: i for i, name in enumerate(_abi.INTEGRATE_ARGS)}
#: the argument slots whose arrays a plan replaces at every call
_I_X0, _I_P, _I_TE, _I_OX, _I_OY, _I_OM, _I_XF = (
    _IX[k] for k in ("x0", "p", "t_eval", "out_x", "out_y", "out_m", "xf"))
_addressof, _from_buffer = ctypes.addressof, ctypes.c_char.from_buffer


def _address(arr) -> int:
    """The data address of a C-contiguous float64/int64 array (0 if it is empty)."""
    try:  # a writeable contiguous buffer: 0.4 us, where ndarray.ctypes.data takes 1.5-2 us
        return _addressof(_from_buffer(arr))
    except (TypeError, ValueError):  # read-only, empty or not contiguous
        if not arr.flags.c_contiguous:
            raise CodegenError("codegen: the C driver got an array that is not C-contiguous "
                               "(a bug; set BONDLEG_DRIVER=numba)") from None
        return arr.ctypes.data if arr.size else 0


class Runner:
    """The driver call of one :class:`codegen._call.CallPlan` (whose argument list `a` keeps
    its options, tables and logs, and gets new ``x0``, ``p``, ``t_eval`` and outputs at
    every call): the addresses and sizes that do not change, found once.

    Raises
    ------
    CodegenError
        If an array is not C-contiguous float64/int64 (a bug of the caller).
    """

    def __init__(self, fn, a: list, plan=None):
        self.fn = fn
        #: the plan whose calls this runs until the compiled integrators are loaded (None:
        #: for good, ``BONDLEG_DRIVER=c``)
        self.plan = plan
        ix = _IX
        kern = a[ix["kern"]]
        self.kern3 = np.array([kern[_abi.K_RHS], kern[_abi.K_OUTPUTS], kern[_abi.K_EVENTS]],
                              dtype=_I64)
        ev = a[ix["ev_cfg"]][0]  # mode 0: (3, n_e) rows
        fixed = {"kern": self.kern3, "ut": a[ix["ut"]], "uv": a[ix["uv"]],
                 "atol": a[ix["atol"]], "ev_term": ev[_abi.EV_TERMINAL],
                 "ev_dir": ev[_abi.EV_DIRECTION], "ev_act": ev[_abi.EV_ACTIVE],
                 "mode_p": a[ix["mode_p"]][0], "elog": a[ix["elog"]], "info": a[ix["info"]],
                 "finfo": a[ix["finfo"]]}
        for name, arr in fixed.items():
            _check(name, arr)
        self.keep = fixed  # the arrays whose addresses are kept
        self.ptr = ptr = (ctypes.c_void_p * 18)()
        for slot, name in ((0, "kern"), (4, "ut"), (5, "uv"), (6, "atol"), (7, "ev_term"),
                           (8, "ev_dir"), (9, "ev_act"), (10, "mode_p"), (14, "elog"),
                           (16, "info"), (17, "finfo")):
            ptr[slot] = _address(fixed[name])
        iopt, fopt = a[ix["iopt"]], a[ix["fopt"]]
        uv = a[ix["uv"]]
        want_y = int(iopt[_abi.O_WANT_Y])
        self.dim = np.array([
            a[ix["x0"]].shape[0], a[ix["p"]].shape[0], 0, a[ix["ut"]].shape[0], uv.shape[1],
            ev.shape[1], a[ix["out_y"]].shape[1] if want_y else 0, a[ix["elog"]].shape[0],
            iopt[_abi.O_MAX_STEPS], want_y, iopt[_abi.O_DENSE], iopt[_abi.O_MODE0],
            a[ix["info"]].shape[0], _abi.I_STATUS, _abi.I_DETAIL, _abi.I_NRHS, _abi.I_NSTEPS,
            _abi.I_NOUT, _abi.I_NEVENTS, _abi.I_NREJECT, _abi.I_MODE, _abi.FI_T, _abi.FI_H],
            dtype=_I64)
        self.opt = np.array([fopt[_abi.F_RTOL], fopt[_abi.F_H_MAX], fopt[_abi.F_H_FIRST]],
                            dtype=_F64)
        self._call = (self.ptr, _address(self.dim), _address(self.opt))
        self.a = a
        self.last = (None, None, None, None, None)

    def __call__(self, *_ignored) -> None:
        """Run the plan's argument list as it is now (the arguments, passed as the compiled
        overload gets them, are that list's entries)."""
        a = self.a
        plan = self.plan
        if plan is not None and "integrate" in _READY:
            # the compiled integrators are loaded now (by another run): from here on the plan
            # takes them, 2-3 us a call faster (the same bits)
            plan.ep = None
            plan.cd = False
            self.plan = None
            _READY["integrate"](*a)
            return
        ptr = self.ptr
        x0 = a[_I_X0]
        p = a[_I_P]
        te = a[_I_TE]
        out_m = a[_I_OM]
        out_y = a[_I_OY]
        last = self.last
        if x0 is not last[0]:  # a caller's repeated x0, p, t_eval: the same arrays
            ptr[1] = _address(x0)
        if p is not last[1]:
            ptr[2] = _address(p)
        if te is not last[2]:
            ptr[3] = _address(te)
            self.dim[2] = te.shape[0]
        if out_m is not last[3]:
            ptr[13] = _address(out_m)
        if out_y is not last[4]:  # without outputs, the plan's own empty (n_t, 0) rows
            ptr[12] = _address(out_y)
        self.last = (x0, p, te, out_m, out_y)  # kept alive while their addresses are
        ptr[11] = _address(a[_I_OX])  # the result's own arrays: new at every call
        ptr[15] = _address(a[_I_XF])
        if self.fn(*self._call) != 0:
            raise MemoryError("codegen: the C driver could not allocate its work space")


def _check(name, arr):
    if not (isinstance(arr, np.ndarray) and arr.flags.c_contiguous
            and arr.dtype in (_F64, _I64)):
        raise CodegenError(f"codegen: the C driver got `{name}` that is not a C-contiguous "
                           "float64/int64 array (a bug; set BONDLEG_DRIVER=numba)")

