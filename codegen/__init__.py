"""Compile derived bond-graph systems to numba kernels, integrators and C.

Equation form::

    M(x, p) xdot = F(x, u, p, t)       (kinematic rows of M are unit vectors)
    y = g(x, xdot, u, p, t)            (outputs; xdot is solved first)

Public API
----------
compile_model(system, events=None) -> CompiledModel
load_cached(key) -> CompiledModel or None      (no sympy: a model by its cache key)
CompiledModel.simulate / simulate_batch / rhs / outputs / params / default_params
export_c(system, outdir, name=None, events=None, with_integrator=False) -> dict of paths
export_fmu(system, outdir, events=None, name=None) -> FmuExport (FMI 2.0, ME and CS)
get_or_derive(key, derive_fn) -> DerivedSystem
warmup() -> compile the model-independent integrators ahead of time
compile_hybrid(model, hybrid, system) -> CompiledHybrid   (modes, guards, resets; strides)
CompiledModel.strides / prepare_run / kernel_addresses; Status (codegen.status)

Names are imported on first use (PEP 562): ``import codegen`` imports neither
sympy nor numba, and loading a cached model (:func:`load_cached`) imports numba
but not sympy. Only :mod:`codegen._jit` imports numba.
"""

from __future__ import annotations

import importlib

__all__ = ["compile_model", "load_cached", "CompiledModel", "SimulationResult", "BatchResult",
           "EventSpec", "export_c", "export_fmu", "FmuExport", "get_or_derive", "warmup",
           "CodegenError", "CodegenCacheWarning", "MESSAGES", "METHODS", "Status",
           "compile_hybrid", "CompiledHybrid", "StridesResult", "TransitionRecord"]

_WHERE = {
    "compile_model": "model", "load_cached": "model", "CompiledModel": "model",
    "SimulationResult": "model", "BatchResult": "model", "MESSAGES": "model",
    "METHODS": "model", "EventSpec": "_spec", "export_c": "c_export",
    "export_fmu": "fmu", "FmuExport": "fmu",
    "get_or_derive": "cache", "warmup": "warmup", "CodegenError": "errors",
    "CodegenCacheWarning": "errors", "Status": "status", "compile_hybrid": "hybrid",
    "CompiledHybrid": "hybrid", "StridesResult": "results", "TransitionRecord": "results",
}


def __getattr__(name):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'codegen' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
