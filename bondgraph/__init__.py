"""bondgraph: symbolic bond graphs, causality (SCAP) and descriptor-form equations.

Data flow::

    BondGraph (mutable builder) --freeze()--> FrozenGraph
    assign_causality(FrozenGraph)          -> Causality
    derive_equations(FrozenGraph, Causality) -> DerivedSystem   # M(x, p) xdot = F(x, u, p, t)

The names are imported on first use, so ``bondgraph.errors`` and ``bondgraph.model``
(a model's description) load without sympy.
"""

from __future__ import annotations

import importlib
import sys
import types

_WHERE = {
    "Causality": "causality", "assign_causality": "causality",
    "derive": "derive", "derive_equations": "derive",
    **{n: "elements" for n in ("GY", "MGY", "MTF", "TF", "C", "I", "One", "OneJunction", "R",
                               "Se", "Sf", "Zero", "ZeroJunction")},
    **{n: "errors" for n in ("AmbiguousCausality", "BondGraphError", "CausalityConflict",
                             "CausalityError", "DerivationError", "ModelError",
                             "ValidationError")},
    **{n: "graph" for n in ("BondGraph", "FrozenGraph", "T", "sanitize")},
    "DerivedSystem": "system", "StateInfo": "system",
    **{n: "model" for n in ("ModelSpec", "ParameterSet", "Phase", "PhaseSequence", "Transition",
                            "EventDef", "Bound", "Hybrid", "Mode", "Guard", "LinearReset")},
}

__all__ = [
    "BondGraph", "FrozenGraph", "T", "sanitize",
    "Se", "Sf", "C", "I", "R", "TF", "GY", "MTF", "MGY", "Zero", "One", "ZeroJunction", "OneJunction",
    "Causality", "assign_causality", "derive_equations", "derive", "DerivedSystem", "StateInfo",
    "BondGraphError", "ModelError", "ValidationError", "CausalityError", "CausalityConflict",
    "AmbiguousCausality", "DerivationError",
    "ModelSpec", "ParameterSet", "Phase", "PhaseSequence", "Transition", "EventDef", "Bound",
    "Hybrid", "Mode", "Guard", "LinearReset",
]


def __getattr__(name):
    # names are imported on first use (PEP 562), so that `bondgraph.errors` (used by
    # codegen on the sympy-free path of a cached model) does not import sympy
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'bondgraph' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """Keeps the function ``derive`` as ``bondgraph.derive`` when the submodule of that name loads.

    (Python's import system sets a package attribute to every submodule it loads.)
    """

    def __setattr__(self, name, value):
        if name == "derive" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
