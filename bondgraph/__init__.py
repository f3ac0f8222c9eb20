"""bondgraph: symbolic bond graphs, causality (SCAP) and descriptor-form equations.

Data flow::

    BondGraph (mutable builder) --freeze()--> FrozenGraph
    assign_causality(FrozenGraph)          -> Causality
    derive_equations(FrozenGraph, Causality) -> DerivedSystem   # M(x, p) xdot = F(x, u, p, t)

The names below are imported on first use, so ``import bondgraph.errors`` or
``import bondgraph.model`` does not import sympy.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "Causality": "causality", "assign_causality": "causality",
    "derive": "derive", "derive_equations": "derive",
    "GY": "elements", "MGY": "elements", "MTF": "elements", "TF": "elements", "C": "elements",
    "I": "elements", "One": "elements", "OneJunction": "elements", "R": "elements",
    "Se": "elements", "Sf": "elements", "Zero": "elements", "ZeroJunction": "elements",
    "AmbiguousCausality": "errors", "BondGraphError": "errors", "CausalityConflict": "errors",
    "CausalityError": "errors", "DerivationError": "errors", "ModelError": "errors",
    "ValidationError": "errors",
    "BondGraph": "graph", "FrozenGraph": "graph", "T": "graph", "sanitize": "graph",
    "DerivedSystem": "system", "StateInfo": "system",
    "ModelSpec": "model", "ParameterSet": "model", "Phase": "model", "PhaseSequence": "model",
    "Transition": "model", "EventDef": "model", "Bound": "model",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'bondgraph' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
