"""Errors raised by the reduction package.

Every message names the object (element, bond, parameter, argument), what was
found, and what to do about it.
"""

from __future__ import annotations

from sweep.errors import SweepError

__all__ = ["ReductionError"]


class ReductionError(SweepError):
    """A sweep, ranking or graph reduction was asked for something it cannot do."""
