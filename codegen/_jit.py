"""The only module of bondleg that imports numba.

Generated kernel modules import their decorators from here, so that the rest
of :mod:`codegen` (generation, caching, C export) imports and runs without
numba. Every kernel is compiled with ``error_model="numpy"`` (a division by
zero gives inf/nan instead of raising inside jitted code) and ``cache=True``
(the generated modules are real files, so numba's disk cache applies).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import carray, prange, types

__all__ = ["kernel", "leaf_kernel", "inline_kernel", "parallel_kernel", "prange", "carray",
           "c_rhs_callback", "c_rhs_u_callback", "NUMBA_VERSION", "np"]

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

#: ``void rhs(double t, const double *x, const double *p, double *xdot)``
C_RHS_SIG = types.void(types.float64, _F8P, _F8P, _F8P)
#: ``int rhs_u(double t, const double *x, const double *u, const double *p, double *xdot)``
C_RHS_U_SIG = types.int32(types.float64, _F8P, _F8P, _F8P, _F8P)


def c_rhs_callback(fn):
    """Compile ``fn`` as a C callback with the signature :data:`C_RHS_SIG`."""
    return numba.cfunc(C_RHS_SIG, nopython=True, error_model="numpy")(fn)


def c_rhs_u_callback(fn):
    """Compile ``fn`` as a C callback with the signature :data:`C_RHS_U_SIG`."""
    return numba.cfunc(C_RHS_U_SIG, nopython=True, error_model="numpy")(fn)
