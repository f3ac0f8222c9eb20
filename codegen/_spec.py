"""Light data types of codegen (no sympy or numba import)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EventSpec"]


@dataclass(frozen=True)
class EventSpec:
    """An event function ``g(x, u, p, t) = 0`` given at compile time.

    Parameters
    ----------
    name : str
    expr : sympy.Expr or str
        In the system's state, input, parameter and output names, rates and ``t``.
    terminal : bool
        Default: stop the integration at the first root.
    direction : int
        Default: -1 (falling zero crossings only), +1 (rising), 0 (both).
    """

    name: str
    expr: object
    terminal: bool = False
    direction: int = 0
