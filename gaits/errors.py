"""Errors and per-point status codes of the gait analysis.

Bad input (a state name that does not exist, a stride function that returns the wrong
shapes, a parameter grid that is empty) raises :class:`GaitError`, a
``bondgraph.errors.BondGraphError`` and ``ValueError`` whose message names the argument and what
to do. A numerical failure at one parameter point is never raised: it is that point's status,
with a message, and a continuation or a stability map goes on past it.

Status codes (the ``status`` column of the tables)::

    0  OK              the fixed point converged
    1  NO_CONVERGENCE  Newton did not converge (iterations spent, or no step reduced the residual)
    2  STRIDE_FAILED   a stride failed (the stride function's own status and message are quoted)
    3  SINGULAR        I - DP is singular: a multiplier is 1 (a fold, or a conserved quantity
                       neither held nor declared conserved)
    4  LEFT_DOMAIN     an iterate left the domain (a coordinate's bounds, or a held quantity that
                       no value of its coordinate reaches)
    5  NOT_PERIODIC    a fixed point of the reduced map whose full state does not come back: a
                       held or section coordinate returns elsewhere (e.g. the forward speed comes
                       back reversed, the other root of the held energy), so it is no gait
"""

from __future__ import annotations

from bondgraph.errors import BondGraphError

__all__ = ["GaitError", "OK", "NO_CONVERGENCE", "STRIDE_FAILED", "SINGULAR", "LEFT_DOMAIN",
           "NOT_PERIODIC", "STATUS_NAMES"]

OK = 0
NO_CONVERGENCE = 1
STRIDE_FAILED = 2
SINGULAR = 3
LEFT_DOMAIN = 4
NOT_PERIODIC = 5

#: status code -> short name
STATUS_NAMES = {OK: "ok", NO_CONVERGENCE: "no convergence", STRIDE_FAILED: "stride failed",
                SINGULAR: "singular Jacobian", LEFT_DOMAIN: "left the domain",
                NOT_PERIODIC: "not periodic"}


class GaitError(BondGraphError, ValueError):
    """The gait analysis was asked for something it cannot do (bad names, shapes or options)."""
