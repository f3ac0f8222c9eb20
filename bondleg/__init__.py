"""bondleg: the command line, the model runtime and the paper's study, on top of the packages
bondgraph (the bond graphs and their equations), codegen (compiled kernels, integrators, C and
FMU export), leg_models (the paper's modules, the Linkage Leg, mechanisms and model files) and
reduction (the two-step simplification and the sweeps).

``from bondleg import load_model`` gives any model (a built-in name, a model file, an equations
file or a Python builder) ready to simulate; the names are imported on first use.
"""

from __future__ import annotations

import importlib

__all__ = ["load_model", "Model", "Run"]

_WHERE = {"load_model": "runtime", "Model": "runtime", "Run": "runtime"}


def __getattr__(name):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'bondleg' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value
    return value
