"""Compile derived bond-graph systems to numba kernels, integrators and C.

Equation form::

    M(x, p) xdot = F(x, u, p, t)       (kinematic rows of M are unit vectors)
    y = g(x, xdot, u, p, t)            (outputs; xdot is solved first)

Public API
----------
compile_model(system, events=None) -> CompiledModel
CompiledModel.simulate / simulate_batch / rhs / outputs / params / default_params
export_c(system, outdir, name=None) -> dict of paths
cache.get_or_derive(key, derive_fn) -> DerivedSystem

Only :mod:`codegen._jit` imports numba; importing this package does not.
"""

from .errors import CodegenCacheWarning, CodegenError
from .generate import EventSpec

__all__ = ["compile_model", "CompiledModel", "SimulationResult", "BatchResult", "EventSpec",
           "export_c", "CodegenError", "CodegenCacheWarning", "MESSAGES", "get_or_derive"]


def __getattr__(name):
    # lazy: importing codegen must not import numpy-heavy or numba-heavy modules
    if name in ("compile_model", "CompiledModel", "SimulationResult", "BatchResult", "MESSAGES"):
        from . import model

        return getattr(model, name)
    if name == "export_c":
        from .export_c import export_c

        return export_c
    if name == "get_or_derive":
        from .cache import get_or_derive

        return get_or_derive
    raise AttributeError(f"module 'codegen' has no attribute {name!r}")
