"""Errors raised by the sweep package.

Every message names the argument, flag or quantity, what was found, and what to do.
"""

from __future__ import annotations

from bondgraph.errors import BondGraphError

__all__ = ["SweepError"]


class SweepError(BondGraphError, ValueError):
    """A sweep (its design, metrics, executor or store) was asked for something it cannot do."""
