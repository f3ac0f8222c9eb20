"""The only module of bondleg that imports numba.

Generated kernel modules and the integrator module import their decorators
from here, so that the rest of :mod:`codegen` (generation, caching, C export)
imports and runs without numba. Every kernel is compiled with
``error_model="numpy"`` (a division by zero gives inf/nan instead of raising
inside jitted code) and ``cache=True`` (the modules are real files in the
kernel cache, so numba's disk cache applies).

Kernels reach the model-independent integrators as C function addresses::

    int kernel(double t, const double *x, const double *u, const double *p, double *out)

(:data:`C_KERNEL_SIG`), made by :func:`kernel_cfunc` and called from compiled
code through :func:`call_kernel`. The address is a runtime argument, never a
constant of the compiled code, so the integrators stay cacheable.
"""

from __future__ import annotations

import contextlib

import numba
import numpy as np
from llvmlite import ir
from numba import carray, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["kernel", "leaf_kernel", "inline_kernel", "parallel_kernel", "prange", "carray",
           "call_kernel", "call_reset", "kernel_cfunc", "reset_cfunc", "stack_array", "cache_path_of", "no_loop_vectorize", "vectorized", "c_rhs_callback", "c_rhs_u_callback",
           "C_KERNEL_SIG", "NUMBA_VERSION", "np", "entry_point", "signature", "cache_files_of",
           "light_final_module"]

NUMBA_VERSION = numba.__version__

_OPTS = dict(cache=True, nogil=True, error_model="numpy")


def kernel(fn):
    """Compile ``fn`` in nopython mode, cached on disk, releasing the GIL."""
    return numba.njit(**_OPTS)(fn)


def leaf_kernel(fn):
    """Like :func:`kernel`, without numba's reference counting (``_nrt=False``).

    For functions that never allocate (the generated ``rhs``/``outputs``/``events``
    and the integrators' helpers): numba otherwise increments and decrements an
    atomic reference count for every array argument of every call, which was
    measured at half the run time of a Dormand-Prince loop on a 4-state model
    (4.2 ms against 1.4 ms). A leaf kernel that tried to allocate would fail to
    compile, so this also enforces "no allocation in the hot path".
    """
    return numba.njit(_nrt=False, **_OPTS)(fn)


def inline_kernel(fn):
    """Like :func:`leaf_kernel`, inlined into its callers at numba IR level (``inline='always'``).

    A numba call passes every array argument as ~7 scalars (meminfo, parent, size,
    itemsize, data, shape, strides); for small helpers in the step loop that costs
    more than their body. Only for small functions called from an NRT-free caller:
    inlined into a reference-counting caller, the array aliases get atomic
    increments, and each inlined site is typed again (compile time).
    """
    return numba.njit(_nrt=False, inline="always", **_OPTS)(fn)


def parallel_kernel(fn):
    """Like :func:`kernel`, with ``parallel=True`` for ``prange`` loops."""
    return numba.njit(parallel=True, **_OPTS)(fn)


_F8P = types.CPointer(types.float64)

#: ``int kernel(double t, const double *x, const double *u, const double *p, double *out)``
C_KERNEL_SIG = types.int32(types.float64, _F8P, _F8P, _F8P, _F8P)
#: ``int reset(long k, double t, const double *x, const double *u, const double *p, double *out)``
C_RESET_SIG = types.int32(types.int64, types.float64, _F8P, _F8P, _F8P, _F8P)
#: ``void rhs(double t, const double *x, const double *p, double *xdot)``
C_RHS_SIG = types.void(types.float64, _F8P, _F8P, _F8P)
#: ``int rhs_u(double t, const double *x, const double *u, const double *p, double *xdot)``
C_RHS_U_SIG = C_KERNEL_SIG


def _f8_array(a) -> bool:
    return isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"


@intrinsic
def call_kernel(typingctx, addr, t, x, u, p, out):
    """``kernel(t, x, u, p, out)`` through the C function address ``addr`` (int64).

    ``x, u, p, out`` are C-contiguous float64 arrays, passed by their data
    pointers; returns the kernel's int status as int64. A null or wrong address
    is undefined behaviour: callers pass only addresses of :func:`kernel_cfunc`
    functions of matching sizes.
    """
    if not (isinstance(addr, types.Integer) and isinstance(t, (types.Float, types.Integer))
            and all(_f8_array(a) for a in (x, u, p, out))):
        return None
    sig = types.int64(types.int64, types.float64, x, u, p, out)

    def codegen(context, builder, signature, args):
        address, tv = args[0], args[1]
        dbl = ir.DoubleType()
        dp = dbl.as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [dbl, dp, dp, dp, dp])
        fptr = builder.inttoptr(address, fnty.as_pointer())
        ptrs = []
        for ty, value in zip(signature.args[2:], args[2:]):
            ary = context.make_array(ty)(context, builder, value)
            ptrs.append(builder.bitcast(ary.data, dp))
        res = builder.call(fptr, [tv, *ptrs])
        return builder.sext(res, ir.IntType(64))

    return sig, codegen


@intrinsic
def call_reset(typingctx, addr, k, t, x, u, p, out):
    """``reset(k, t, x, u, p, out)`` through the C function address ``addr`` (int64).

    The reset kernel of a hybrid model (:data:`C_RESET_SIG`): reset number ``k``
    at ``(t, x, u, p)``, the new state and parameters into ``out``. Returns its
    int status as int64; the same rules as :func:`call_kernel`.
    """
    if not (isinstance(addr, types.Integer) and isinstance(k, types.Integer)
            and isinstance(t, (types.Float, types.Integer))
            and all(_f8_array(a) for a in (x, u, p, out))):
        return None
    sig = types.int64(types.int64, types.int64, types.float64, x, u, p, out)

    def codegen(context, builder, signature, args):
        address, kv, tv = args[0], args[1], args[2]
        dbl = ir.DoubleType()
        dp = dbl.as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(64), dbl, dp, dp, dp, dp])
        fptr = builder.inttoptr(address, fnty.as_pointer())
        ptrs = []
        for ty, value in zip(signature.args[3:], args[3:]):
            ary = context.make_array(ty)(context, builder, value)
            ptrs.append(builder.bitcast(ary.data, dp))
        res = builder.call(fptr, [kv, tv, *ptrs])
        return builder.sext(res, ir.IntType(64))

    return sig, codegen


@intrinsic
def stack_array(typingctx, size):
    """A float64 array of `size` (a constant int) entries on the calling function's stack.

    For scratch space in kernels compiled without numba's reference counting (the
    looped solve of a large mass matrix): no allocation, no deallocation, the memory
    lives until the function returns. The entries start undefined.
    """
    if not isinstance(size, types.IntegerLiteral) or size.literal_value < 1:
        return None
    n = size.literal_value
    arr = types.Array(types.float64, 1, "C")

    def codegen(context, builder, signature, args):
        data = cgutils.alloca_once(builder, ir.DoubleType(), size=n)
        ary = context.make_array(arr)(context, builder)
        intp = context.get_value_type(types.intp)
        context.populate_array(ary, data=data, shape=[ir.Constant(intp, n)],
                               strides=[ir.Constant(intp, 8)], itemsize=ir.Constant(intp, 8),
                               meminfo=None)
        return ary._getvalue()

    return arr(size), codegen


def kernel_cfunc(fn):
    """Compile ``fn`` (a module-level Python function) as a cached C kernel of :data:`C_KERNEL_SIG`."""
    return numba.cfunc(C_KERNEL_SIG, nopython=True, cache=True, error_model="numpy")(fn)


@contextlib.contextmanager
def no_loop_vectorize():
    """Compile without LLVM's loop vectorizer (for the integrators, whose loops run over n).

    The integrators loop over the state vector, whose length is a runtime value
    (a few to a few tens). Vectorised, each such loop gets runtime alias checks
    between its arrays and a scalar remainder; on the double pendulum (n = 4)
    that made a whole simulation 1.5-1.8x slower than with the loops left scalar.
    """
    old = numba.config.LOOP_VECTORIZE
    numba.config.LOOP_VECTORIZE = 0
    try:
        yield
    finally:
        numba.config.LOOP_VECTORIZE = old


#: (module name, function name) pairs whose libraries skip numba's whole-module passes
_LIGHT: set = set()
#: (module name, function name) pairs whose libraries are optimised with LLVM's loop
#: vectorizer on, inside :func:`no_loop_vectorize`
_VECTORIZE: set = set()


@contextlib.contextmanager
def light_final_module(module_name: str, names):
    """While active, the functions `names` of module `module_name` skip numba's final
    whole-module optimisation (their own code is still optimised function by function).

    numba links every callee's optimised code into each caller's library and runs LLVM's
    whole pipeline over all of it again, at every level of a call tree. For a helper whose
    own machine code never runs (only its code linked into a caller that is optimised whole)
    and for a thin loop around a big callee (``integrate_batch`` around the integrators'
    ``drive``) that pass is wasted: measured 2.3 s (``integrate_batch``) and 1.5 s (the
    integrators' helpers) of a 33 s compile. The results are the same bits (nothing here
    licenses other floating-point arithmetic). A no-op on a numba whose code library has
    another layout (yields False then).
    """
    pairs = {(module_name, n) for n in names}
    ok = _patch_final_module()
    if ok:
        _LIGHT.update(pairs)
    try:
        yield ok
    finally:
        _LIGHT.difference_update(pairs)


@contextlib.contextmanager
def vectorized(module_name: str, names):
    """While active, the functions `names` of module `module_name` are optimised with LLVM's
    loop vectorizer on, even inside :func:`no_loop_vectorize`.

    For a loop over the state vector that runs often enough to pay for the vectorizer's
    run-time alias checks and scalar remainder: the interpolant's rows (13 states, 629
    rows a run on the Linkage Leg's 1 ms grid). The vectorised code is linked into the
    callers and stays vectorised there. The same bits: without fast-math flags LLVM only
    packs the same multiplications and additions, in the same order. Yields False on a
    numba whose code library has another layout (the functions stay scalar then).
    """
    pairs = {(module_name, n) for n in names}
    ok = _patch_final_module()
    if ok:
        _VECTORIZE.update(pairs)
    try:
        yield ok
    finally:
        _VECTORIZE.difference_update(pairs)


def _patch_final_module() -> bool:
    try:
        from numba.core.codegen import CPUCodeLibrary

        orig = CPUCodeLibrary._optimize_final_module
    except (ImportError, AttributeError):
        return False
    if getattr(orig, "_bondleg_light", False):
        return True

    def _optimize_final_module(self):
        if _LIGHT and any(n == self.name and _defines(self, m) for m, n in _LIGHT):
            return None
        if _VECTORIZE and any(n == self.name and _defines(self, m) for m, n in _VECTORIZE):
            old = numba.config.LOOP_VECTORIZE
            numba.config.LOOP_VECTORIZE = 1
            try:
                return orig(self)
            finally:
                numba.config.LOOP_VECTORIZE = old
        return orig(self)

    _optimize_final_module._bondleg_light = True
    CPUCodeLibrary._optimize_final_module = _optimize_final_module
    return True


def _defines(library, module_name: str) -> bool:
    """Whether `library` holds a function of the Python module `module_name` (its mangled
    name contains the module's)."""
    try:
        return any(module_name in fn.name for fn in library._final_module.functions
                   if not fn.is_declaration)
    except AttributeError:
        return False


def cache_path_of(py_func):
    """The directory where numba caches ``py_func`` (None if it cannot be located)."""
    try:
        from numba.core.caching import FunctionCache

        return FunctionCache(py_func)._cache_path
    except Exception:  # noqa: BLE001 - an uncacheable function or another numba layout
        return None


_SIG_DTYPES = {"i": types.int64, "f": types.float64, "c": types.complex128, "r": types.float64}


def signature(codes: str) -> tuple:
    """numba argument types from a compact spelling, one code per argument.

    ``i``, ``f``: an int64 or float64 scalar; ``I<k>``, ``F<k>``, ``C<k>``: a C-contiguous,
    writeable array of ``k`` dimensions of int64, float64 or complex128 (what the
    integrators pass their helpers); ``R<k>``: a read-only float64 one. E.g.
    ``signature("I1 f F2")``.
    """
    out = []
    for code in codes.split():
        dtype = _SIG_DTYPES[code[0].lower()]
        out.append(dtype if len(code) == 1 else
                   types.Array(dtype, int(code[1:]), "C", readonly=code[0] == "R"))
    return tuple(out)


def cache_files_of(dispatcher) -> tuple:
    """``(index file, [data files])`` of numba's disk cache of ``dispatcher`` (paths that may
    not exist yet), or ``(None, [])`` for another numba layout."""
    from pathlib import Path

    try:
        index = Path(dispatcher._cache._cache_file._index_path)
    except AttributeError:
        return None, []
    return index, sorted(index.parent.glob(f"{index.stem}.*.nbc"))


def entry_point(dispatcher, args):
    """The compiled overload of `dispatcher` for the numba types of `args`, callable directly.

    Calling it skips the dispatcher's type resolution (``typeof`` of every argument and
    the signature lookup: measured 0.5 us of a 4.3 us driver call with 22 array
    arguments). The caller must pass arguments of exactly these types afterwards (the
    overload unboxes them as typed, it does not check); a call plan does so only for
    arguments it has checked to be plain arrays (C-contiguous, aligned, writeable float64
    or its own buffers). Returns None when `dispatcher` has no overload for them yet.
    """
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        cres = dispatcher.overloads.get(sig)
    except Exception:  # noqa: BLE001 - not a numba dispatcher, or an argument numba cannot type
        return None
    return None if cres is None else cres.entry_point


def reset_cfunc(fn):
    """Compile ``fn`` as a cached C reset kernel of :data:`C_RESET_SIG`."""
    return numba.cfunc(C_RESET_SIG, nopython=True, cache=True, error_model="numpy")(fn)


def c_rhs_callback(fn):
    """Compile ``fn`` as a C callback with the signature :data:`C_RHS_SIG`."""
    return numba.cfunc(C_RHS_SIG, nopython=True, cache=True, error_model="numpy")(fn)


def c_rhs_u_callback(fn):
    """Compile ``fn`` as a C callback with the signature :data:`C_RHS_U_SIG`."""
    return kernel_cfunc(fn)
