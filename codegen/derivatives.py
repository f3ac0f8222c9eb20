"""Compiled derivatives of a model: Jacobians of the rates, outputs and events; sensitivities.

:func:`compile_derivatives` generates, from the symbolic system a
:class:`~codegen.CompiledModel` was compiled from, a module of derivative
kernels (:mod:`codegen._jacobian` plans them: ``M dxdot/dz = dF/dz - (dM/dz)
xdot`` solved with the rhs kernel's own factorisation), cached like the model
(content-hashed by the model's key, the kernels asked for and the generator
version, checksummed, loaded without sympy by :func:`load_derivatives`), built
in C by the system compiler or as numba cfuncs (:mod:`codegen._ckernels`).

Kernels (:data:`codegen._jacobian.KINDS`; ``W = n + n_u + n_p``, columns ``x, u, p``):

=========  ===========================  ================================================
kind       out (row major)              used by
=========  ===========================  ================================================
jac        n x n: dxdot/dx              Radau IIA and Rosenbrock (the ``K_JAC`` slot)
jac_all    n x W                        linearisation, fits
jac_xu     n x (n + n_u): [A | B]       the C export and the FMU (directional derivatives)
jac_out    n_y x W (selected outputs)   linearisation (C, D), output sensitivities
jac_ev     n_e x W (every event)        saltation matrices of hybrid runs
sens       n (1 + k)                    forward sensitivities of k parameters
=========  ===========================  ================================================

Examples
--------
>>> from codegen import compile_model                       # doctest: +SKIP
>>> from codegen.derivatives import compile_derivatives     # doctest: +SKIP
>>> cm = compile_model(system)                               # doctest: +SKIP
>>> d = compile_derivatives(system, cm, ("jac", "jac_all"))  # doctest: +SKIP
>>> A = d.jacobian(0.0, x)                                    # (n, n) = dxdot/dx
"""

from __future__ import annotations

import hashlib
import json
import pprint

import numpy as np

from . import _abi, cache, integrators
from .errors import CodegenError

__all__ = ["compile_derivatives", "load_derivatives", "derivative_key", "CompiledDerivatives",
           "DERIVATIVE_VERSION", "state_input_jacobian_c"]

#: Bump when the text of generated derivative kernels changes (part of their cache key).
DERIVATIVE_VERSION = "1.7"
#: The kernels the integrators call per step or per stage (built at -O1 up to
#: :data:`codegen._ckernels.LARGE_DERIV_C_CHARS`; the others, called once per point asked
#: for, as an outputs library: -O0 above :data:`codegen._ckernels.LARGE_OUTPUTS_C_CHARS`).
HOT = ("jac", "sens", "var")


def _selection(kinds, outputs, sens_params, model):
    from ._jacobian import KINDS

    kinds = tuple(dict.fromkeys(kinds))
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise CodegenError(f"unknown derivative kernel {bad[0] if bad else '(none)'!r}; "
                           f"kinds: {', '.join(KINDS)}")
    kinds = tuple(k for k in KINDS if k in kinds)
    if outputs is None:
        outs = tuple(range(model.n_outputs))
    else:
        outs = []
        for o in outputs:
            i = model.output_names.index(o) if isinstance(o, str) and o in model.output_names \
                else o
            if not isinstance(i, (int, np.integer)) or not 0 <= int(i) < model.n_outputs:
                raise CodegenError(f"`outputs`: {o!r} is not an output of {model.name!r}")
            outs.append(int(i))
        outs = tuple(outs)
    sens = []
    for q in sens_params:
        i = model.param_index.get(q, q) if isinstance(q, str) else q
        if not isinstance(i, (int, np.integer)) or not 0 <= int(i) < model.n_params:
            raise CodegenError(f"`sens_params`: {q!r} is not a parameter of {model.name!r}; "
                               f"parameters: {', '.join(model.param_names)}")
        sens.append(int(i))
    if len(set(sens)) != len(sens):
        raise CodegenError("`sens_params`: a parameter is given twice")
    if "sens" in kinds and not sens:
        raise CodegenError("the `sens` kernel needs at least one parameter (`sens_params`)")
    if "sens" in kinds and "var" in kinds:
        raise CodegenError("`sens` and `var` take different `sens_params`; compile them apart")
    if "jac_out" not in kinds:
        outs = ()
    if "sens" not in kinds and "var" not in kinds:
        sens = []
    return kinds, outs, tuple(sens)


def derivative_key(model_key: str, kinds, outputs, sens_params) -> str:
    """The cache key of a derivative module (64 hex digits)."""
    payload = {"model": model_key, "what": "derivatives", "version": DERIVATIVE_VERSION,
               "kinds": list(kinds), "outputs": list(outputs), "sens": list(sens_params)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def load_derivatives(model, kinds=("jac",), *, outputs=None, sens_params=()):
    """The compiled derivatives of `model` from the kernel cache, or None (no sympy)."""
    kinds, outs, sens = _selection(kinds, outputs, sens_params, model)
    key = derivative_key(model.key, kinds, outs, sens)
    got = cache.load_existing(key)
    if got is None:
        return None
    return CompiledDerivatives(model, got[0], key, got[1])


def compile_derivatives(system, model, kinds=("jac",), *, events=None, outputs=None,
                        sens_params=()) -> "CompiledDerivatives":
    """The derivative kernels `kinds` of `model` (generated from `system`, or from the cache).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
        The system `model` was compiled from (checked by the model's key).
    model : CompiledModel
    kinds : iterable of str
        Among ``jac``, ``jac_all``, ``jac_out``, ``jac_ev``, ``sens``.
    events : dict or list of EventSpec, optional
        The events `model` was compiled with (as :func:`codegen.compile_model` took them).
    outputs : sequence of str or int, optional
        The outputs of ``jac_out`` (default: all).
    sens_params : sequence of str or int
        The parameters of ``sens``.

    Raises
    ------
    CodegenError
        If `system` and `events` are not what `model` was compiled from, or an
        expression has no derivative rule.
    """
    kinds, outs, sens = _selection(kinds, outputs, sens_params, model)
    key = derivative_key(model.key, kinds, outs, sens)
    got = cache.load_existing(key)
    if got is not None:
        return CompiledDerivatives(model, got[0], key, got[1])
    from .generate import model_key, normalize_events

    evs = normalize_events(system, events)
    if model_key(system, evs) != model.key:
        raise CodegenError(
            f"compile_derivatives: the system and events given are not those model "
            f"{model.name!r} was compiled from (its key differs); pass the same system and "
            "events as to compile_model")
    mod, _hit, body = cache.load_module(
        key, lambda: generate_derivatives(system, evs, kinds, outs, sens, key, model.key))
    return CompiledDerivatives(model, mod, key, body)


def generate_derivatives(system, events, kinds, outputs, sens_params, key, model_key) -> str:
    """Source text of a derivative module (see the module docstring)."""
    import sympy as sp

    from ._jacobian import plan_derivatives
    from ._jacobian_print import c_function, deriv_body, py_function
    from ._printers import c_comment, dyn_rows_table
    from ._versions import GENERATOR_VERSION
    from .generate import plan_all

    plan = plan_all(system, events)
    R = plan["renamed"]
    evs = [sp.sympify(e.expr, strict=True).xreplace(R.subs) for e in events]
    dplan = plan_derivatives(plan, evs, kinds, outputs=outputs, sens_params=sens_params)
    names = dplan["names"]
    n, nu, np_ = system.n_states, system.n_inputs, system.n_params
    W = dplan["width"]
    k = len(sens_params)
    sizes = {"jac": n * n, "jac_all": n * W, "jac_xu": n * (n + nu), "jac_out": len(outputs) * W,
             "jac_ev": len(events) * W, "sens": n * (1 + k), "var": n * (1 + n)}
    nx = {kind: (n * (1 + k) if kind == "sens" else n * (1 + n) if kind == "var" else n)
          for kind in kinds}
    npx = {kind: (np_ + k * n if kind == "var" else np_ + 1 if kind == "sens" else np_)
           for kind in kinds}
    spec = {"model": system.name, "model_key": model_key, "key": key,
            "version": DERIVATIVE_VERSION, "generator": GENERATOR_VERSION, "kinds": list(kinds),
            "outputs": list(outputs), "sens_params": list(sens_params), "width": W,
            "sizes": {kd: sizes[kd] for kd in kinds}, "n_x": nx, "n_p": npx}
    what = {"jac": "dxdot/dx (n x n, row major)",
            "jac_all": "dxdot/d[x, u, p] (n x W, row major)",
            "jac_xu": "dxdot/d[x, u] (n x (n + n_u), row major: [A | B])",
            "jac_out": "d(selected outputs)/d[x, u, p] (n_y x W)",
            "jac_ev": "d(events)/d[x, u, p] (n_e x W)",
            "sens": "[xdot, J_x S~ + J_p s]: forward sensitivities (p[n_p]: scaled or not)",
            "var": "[xdot, J_x Phi + J_p Pi]: the variational system of the state"}
    c_head = (f"/* bondleg {GENERATOR_VERSION}: derivative kernels of {c_comment(system.name)} "
              "(generated, do not edit) */\n#include <math.h>\n\n"
              + dyn_rows_table(plan, plan["dyn"], "c"))
    c_sources = {}
    py_parts = []
    for kind in kinds:
        kp = dplan[kind]
        c_sources[kind] = c_head + c_function(
            f"bl_{kind}", what[kind], deriv_body(kp, names, nx[kind], nu, npx[kind], "c"))
        doc = f"{what[kind]} of {system.name!r}; returns 0 or 1 + the singular state's index"
        py_parts.append(py_function(f"{kind}_c", doc,
                                    (nx[kind], max(nu, 1), max(npx[kind], 1),
                                     max(sizes[kind], 1)),
                                    deriv_body(kp, names, nx[kind], nu, npx[kind], "py")))
    head = (f"Derivative kernels of {system.name!r} (bondleg {GENERATOR_VERSION}, derivatives "
            f"{DERIVATIVE_VERSION}). Do not edit.\n\nkinds: {', '.join(kinds)}\n")
    parts = [repr(head), "import math", "", "import numpy as np", "",
             "from codegen._jit import carray, stack_array", "",
             f"SPEC = {pprint.pformat(spec, width=100, sort_dicts=False)}",
             dyn_rows_table(plan, plan["dyn"], "py"),
             f"C_SOURCES = {c_sources!r}", "", ""]
    parts.extend(py_parts)
    return "\n".join(parts)


def state_input_jacobian_c(system, events, prefix: str, plan=None) -> tuple:
    """C text of ``int <prefix>_jacobian(t, x, u, p, out)``: ``dxdot/d[x, u]``, ``n x (n +
    n_u)`` row major (``[A | B]``), for the C export and the FMU; and its structural
    non-zeros (a set of ``(row, column)``).

    `plan` is :func:`codegen.generate.plan_all`'s for `system` and `events` (made if not
    given). The text uses the ``bl_dyn_rows`` table of the model's own source (the same
    plan writes it there), so it belongs in the same file.
    """
    import sympy as sp

    from ._jacobian import plan_derivatives
    from ._jacobian_print import c_function, deriv_body
    from .generate import plan_all

    if plan is None:
        plan = plan_all(system, events)
    R = plan["renamed"]
    evs = [sp.sympify(e.expr, strict=True).xreplace(R.subs) for e in events]
    dplan = plan_derivatives(plan, evs, ("jac_xu",), outputs=(), sens_params=())
    n, nu, np_ = system.n_states, system.n_inputs, system.n_params
    kp = dplan["jac_xu"]
    body = deriv_body(kp, dplan["names"], n, nu, np_, "c")
    text = c_function(f"{prefix}_jacobian", "dxdot/d[x, u]: n x (n + n_u), row major ([A | B]);"
                      " returns 0 or 1 + the singular state's index", body)
    width = n + nu
    nonzero = set()
    for st in kp.statements:
        if st[0] == "out" and not (getattr(st[2], "is_Number", False) and st[2] == 0):
            nonzero.add(divmod(int(st[1]), width))
    return text, nonzero


class CompiledDerivatives:
    """The derivative kernels of one model, their C addresses and evaluation at points.

    Attributes
    ----------
    model : CompiledModel
    kinds : tuple of str
    outputs : tuple of int
        The outputs ``jac_out`` differentiates (indices into ``model.output_names``).
    sens_params : tuple of int
        The parameters of ``sens``.
    width : int
        ``n + n_u + n_p``, the columns of ``jac_all``, ``jac_out`` and ``jac_ev``.
    """

    def __init__(self, model, module, key, source):
        self.model = model
        self._mod = module
        self.key = key
        self.source = source
        spec = module.SPEC
        if spec["model_key"] != model.key:
            raise CodegenError(f"derivative module {key[:12]} belongs to another model")
        self.spec = spec
        self.kinds = tuple(spec["kinds"])
        self.outputs = tuple(spec["outputs"])
        self.sens_params = tuple(spec["sens_params"])
        self.width = int(spec["width"])
        self._addr = {}
        self._keep = []  # the C library or numba cfuncs behind the addresses

    def __reduce__(self):
        return (_restore, (self.model, self.key, self.source))

    def __repr__(self) -> str:
        return (f"CompiledDerivatives({self.model.name!r}, kinds={list(self.kinds)}, "
                f"outputs={len(self.outputs)}, sens_params={list(self.sens_params)})")

    def address(self, kind: str) -> int:
        """The C address of kernel `kind` (built on first use, each kernel on its own: a
        C library per kernel, at the level of :data:`HOT` or cold kernels)."""
        if kind not in self.kinds:
            raise CodegenError(f"these derivatives hold {', '.join(self.kinds)}, not {kind!r}")
        got = self._addr.get(kind)
        if got is not None:
            return got
        from . import _ckernels

        backend = self.model.backend or _ckernels.backend()
        if backend == "c":
            large = _ckernels.LARGE_DERIV_C_CHARS if kind in HOT else \
                _ckernels.LARGE_OUTPUTS_C_CHARS
            lib, (addr,) = _ckernels.load_kernels(
                self._mod.C_SOURCES[kind], f"the derivatives ({kind}) of {self.model.name!r}",
                (kind,), large=large)
            self._keep.append(lib)
        else:
            from . import _jit

            py = getattr(self._mod, f"{kind}_c")
            cf = cache.guard_numba(lambda: _jit.kernel_cfunc(py), cache.module_path(self.key),
                                   f"derivative kernel `{kind}` of {self.model.name!r}", py)
            self._keep.append(cf)
            addr = cf.address
        self._addr[kind] = addr
        return addr

    # -- evaluation at points -------------------------------------------------------------
    def evaluate(self, kind, t, x, p=None, u=None) -> np.ndarray:
        """The raw output of kernel `kind` at ``(t, x)``: shape ``(size,)``, or ``(k, size)``
        for ``x`` of shape ``(k, n_x)``.

        Raises
        ------
        CodegenError
            Where ``M`` is singular or a closed chain at a singular configuration.
        """
        m = self.model
        pv = self._p_of(kind, p)
        nx = int(self.spec["n_x"][kind])
        X = np.asarray(x, dtype=np.float64)
        single = X.ndim == 1
        X2 = np.ascontiguousarray(np.atleast_2d(X))
        if X2.ndim != 2 or X2.shape[1] != nx:
            raise CodegenError(f"`x` has {X2.shape[-1]} entries; kernel {kind!r} of "
                               f"{m.name!r} takes {nx}")
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.float64), X2.shape[:1]))
        ut, uv = m._u_table(u)
        size = max(int(self.spec["sizes"][kind]), 1)
        out = np.zeros((X2.shape[0], size))
        status = np.zeros(X2.shape[0], dtype=np.int64)
        kern = m._kern_for(False, False).copy()
        kern[_abi.K_RHS] = self.address(kind)
        args = (kern, T, X2, ut, uv, pv, out, status)
        (integrators.READY.get("rhs_many") or integrators.entry("rhs_many", args))(*args)
        m._raise_kernel(status, T)
        out = out[:, :int(self.spec["sizes"][kind])]
        return out[0] if single else out

    def scales(self, pv) -> np.ndarray:
        """The scales ``s`` of the ``sens`` columns at the parameters `pv` (n_p,): ``|p_j|``,
        or 1 where ``p_j = 0``."""
        q = pv[list(self.sens_params)]
        return np.where(q != 0.0, np.abs(q), 1.0)

    def _p_of(self, kind, p):
        """The parameter vector kernel `kind` reads: the model's, then ``sens``' flag (1:
        the columns scaled by :meth:`scales`) or ``var``'s ``Pi = dp/dx0`` (zero: no
        parameter set from x0)."""
        pv = self.model._p(p)
        extra = int(self.spec["n_p"][kind]) - pv.shape[0]
        if extra <= 0:
            return pv
        tail = np.ones(extra) if kind == "sens" else np.zeros(extra)
        return np.concatenate([pv, tail])

    def jacobian(self, t, x, p=None, u=None) -> np.ndarray:
        """``dxdot/dx`` at ``(t, x)``: (n, n), or (k, n, n) for k points."""
        n = self.model.n_states
        kind = "jac" if "jac" in self.kinds else "jac_all"
        J = self.evaluate(kind, t, x, p, u)
        if kind == "jac":
            return J.reshape(J.shape[:-1] + (n, n))
        return J.reshape(J.shape[:-1] + (n, self.width))[..., :n]

    def _split(self, J, rows):
        n, nu = self.model.n_states, self.model.n_inputs
        J = J.reshape(J.shape[:-1] + (rows, self.width))
        return J[..., :n], J[..., n:n + nu], J[..., n + nu:]

    def rates(self, t, x, p=None, u=None):
        """``(dxdot/dx, dxdot/du, dxdot/dp)`` at ``(t, x)`` (shapes (n, n), (n, n_u), (n, n_p))."""
        return self._split(self.evaluate("jac_all", t, x, p, u), self.model.n_states)

    def outputs_jacobian(self, t, x, p=None, u=None):
        """``(dy/dx, dy/du, dy/dp)`` of the selected outputs (total: through xdot)."""
        return self._split(self.evaluate("jac_out", t, x, p, u), len(self.outputs))

    def events_jacobian(self, t, x, p=None, u=None):
        """``(dg/dx, dg/du, dg/dp)`` of every compiled event function (total)."""
        return self._split(self.evaluate("jac_ev", t, x, p, u), len(self.model._all_events))


def _restore(model, key, source):
    mod = cache.load_source(key, source)
    return CompiledDerivatives(model, mod, key, source)
