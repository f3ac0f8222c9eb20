"""The error hierarchy of bondleg.

Every message names the object (element, bond, port, parameter or file field),
what is wrong, what was found, and what to do about it::

    BondGraphError
    ├── ModelError (also ValueError)      invalid graph or input
    │   └── ValidationError               several problems, one per line
    ├── CausalityError
    │   ├── CausalityConflict             a junction or element over-determined
    │   └── AmbiguousCausality
    └── DerivationError                   the causal equations cannot be formed
"""

from __future__ import annotations

__all__ = [
    "BondGraphError",
    "ModelError",
    "ValidationError",
    "CausalityError",
    "CausalityConflict",
    "AmbiguousCausality",
    "DerivationError",
]


class BondGraphError(Exception):
    """Root of every error bondleg raises on purpose."""


class ModelError(BondGraphError, ValueError):
    """The model (graph, parameter, port, file field) is invalid."""


class ValidationError(ModelError):
    """Several problems found at once by ``validate()``; ``problems`` lists them."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in the bond graph:"
        super().__init__("\n".join([head] + [f"  - {p}" for p in self.problems]))


class CausalityError(BondGraphError):
    """Causality cannot be assigned as asked."""


class CausalityConflict(CausalityError):
    """A junction or element would be over-determined (two bonds impose the same variable)."""


class AmbiguousCausality(CausalityError):
    """Causality is not determined and no rule chooses it."""


class DerivationError(BondGraphError):
    """The causal equations cannot be derived (e.g. a nonlinear algebraic loop)."""
