"""Compile derived bond-graph systems to numba kernels, integrators and C.

Equation form::

    M(x, p) xdot = F(x, u, p, t)       (kinematic rows of M are unit vectors)
    y = g(x, xdot, u, p, t)            (outputs; xdot is solved first)

Public API
----------
compile_model(system, events=None) -> CompiledModel
CompiledModel.simulate / simulate_batch / rhs / outputs / params / default_params
export_c(system, outdir, name=None) -> dict of paths
get_or_derive(key, derive_fn) -> DerivedSystem

Only :mod:`codegen._jit` imports numba, and only when a model is loaded:
importing this package does not import numba.
"""

from .c_export import export_c
from .cache import get_or_derive
from .errors import CodegenCacheWarning, CodegenError
from .generate import EventSpec
from .model import MESSAGES, BatchResult, CompiledModel, SimulationResult, compile_model, load_cached

__all__ = ["compile_model", "CompiledModel", "SimulationResult", "BatchResult", "EventSpec",
           "export_c", "get_or_derive", "CodegenError", "CodegenCacheWarning", "MESSAGES",
           "load_cached"]
