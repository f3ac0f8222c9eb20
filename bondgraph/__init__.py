"""bondgraph: symbolic bond graphs, causality (SCAP) and descriptor-form equations.

Data flow::

    BondGraph (mutable builder) --freeze()--> FrozenGraph
    assign_causality(FrozenGraph)          -> Causality
    derive_equations(FrozenGraph, Causality) -> DerivedSystem   # M(x, p) xdot = F(x, u, p, t)
"""

from .causality import Causality, assign_causality
from .derive import derive, derive_equations
from .elements import GY, MGY, MTF, TF, C, I, One, OneJunction, R, Se, Sf, Zero, ZeroJunction
from .errors import (
    AmbiguousCausality,
    BondGraphError,
    CausalityConflict,
    CausalityError,
    DerivationError,
    ModelError,
    ValidationError,
)
from .graph import BondGraph, FrozenGraph, T, sanitize
from .system import DerivedSystem, StateInfo

__all__ = [
    "BondGraph", "FrozenGraph", "T", "sanitize",
    "Se", "Sf", "C", "I", "R", "TF", "GY", "MTF", "MGY", "Zero", "One", "ZeroJunction", "OneJunction",
    "Causality", "assign_causality", "derive_equations", "derive", "DerivedSystem", "StateInfo",
    "BondGraphError", "ModelError", "ValidationError", "CausalityError", "CausalityConflict",
    "AmbiguousCausality", "DerivationError",
]
