"""gaits: periodic gaits of batched stride functions, their stability and its maps.

Generic over any batched stride function ``stride(X, P) -> (X_next, period, status)`` that
takes full states on a Poincare section to the next crossing (see :mod:`gaits.returnmap`)::

    ReturnMap(stride, state_names, x_ref, section=..., ignore=..., hold=Hold(...))
    find_fixed_point(rmap, guess, params)            -> FixedPoint     (damped Newton)
    find_fixed_points(rmap, guesses, params)         -> [FixedPoint]   (a batch in lockstep)
    floquet(J, conserved=...)                        -> Floquet        (multipliers, stable)
    continuation(rmap, "alpha", values)              -> Continuation   (saddle-nodes, flips)
    fixed_points_1d(rmap, lo, hi)                    -> FixedPointSet  (all of a 1-D map)
    stability_map(rmap, ("k", ks), ("alpha", als))   -> StabilityMap   (chunks on a map callable)
    write_table(path, result)                                          (CSV, one row per point)
    plot_stability_map(smap, path)                                     (figure, matplotlib)

Names are imported on first use; nothing runs at import time. The package imports numpy (and
matplotlib only to draw); it knows nothing of how strides are computed.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "GaitError": "errors", "OK": "errors", "NO_CONVERGENCE": "errors",
    "STRIDE_FAILED": "errors", "SINGULAR": "errors", "LEFT_DOMAIN": "errors",
    "NOT_PERIODIC": "errors",
    "STATUS_NAMES": "errors",
    "Hold": "returnmap", "ReturnMap": "returnmap", "Evaluation": "jacobians",
    "JacobianEvaluation": "jacobians",
    "Floquet": "multipliers", "floquet": "multipliers", "DEFAULT_MARGIN": "multipliers",
    "format_multiplier": "multipliers",
    "NewtonOptions": "newton", "FixedPoint": "newton", "find_fixed_point": "newton",
    "find_fixed_points": "newton",
    "Continuation": "branch", "Bifurcation": "branch",
    "continuation": "branch",
    "FixedPointSet": "scan", "fixed_points_1d": "scan",
    "StabilityMap": "grid", "stability_map": "grid",
    "solve_chunk": "grid", "serial_map": "grid",
    "table_rows": "table", "write_table": "table", "table_columns": "table",
    "plot_stability_map": "plot",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'gaits' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
