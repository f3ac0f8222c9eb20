"""Floquet multipliers of a fixed point: the eigenvalues of the return map's Jacobian ``DP``.

A periodic orbit is asymptotically stable when every *non-trivial* multiplier lies inside the
unit circle. Trivial multipliers belong to directions the map cannot change:

- a quantity the stride conserves but the map does not hold (the energy of a lossless runner
  in the full apex map ``(body_y, body_vx)``) gives a multiplier 1. Its gradient ``grad c`` is a
  left eigenvector (``c(P(z)) = c(z)`` so ``grad c . DP = grad c``): the multiplier whose left
  eigenvector is best aligned with ``grad c`` is named after the quantity, provided it is
  within ``trivial_tol`` of 1 (otherwise a note says the quantity does not look conserved);
- the section's own coordinate and cyclic coordinates are removed before the map is formed,
  held quantities likewise, so they have no multiplier.

``stable`` means ``max |mu| < 1 - margin`` over the non-trivial multipliers. The default margin
:data:`DEFAULT_MARGIN` = 1e-6 is the accuracy of multipliers from central differences of strides
accurate to 1e-12 (measured on the SLIP reference); a multiplier closer to the unit circle than
that cannot be classified, and is called unstable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["Floquet", "floquet", "DEFAULT_MARGIN", "format_multiplier"]

#: stable means every non-trivial multiplier has modulus below 1 - DEFAULT_MARGIN
DEFAULT_MARGIN = 1e-6


def format_multiplier(mu: complex, digits: int = 10) -> str:
    """``"0.4414"`` for a real multiplier, ``"0.31-0.2j"`` for a complex one."""
    mu = complex(mu)
    if abs(mu.imag) <= 1e-12 * max(1.0, abs(mu)):
        return f"{mu.real:.{digits}g}"
    return f"{mu.real:.{digits}g}{mu.imag:+.{digits}g}j"


@dataclass(frozen=True, repr=False, eq=False)
class Floquet:
    """The multipliers of one fixed point.

    Attributes
    ----------
    multipliers : ndarray of complex, shape (n_reduced,)
        Sorted by decreasing modulus.
    labels : tuple of str
        ``""`` for a non-trivial multiplier, else the conserved quantity it belongs to.
    max_multiplier : float
        The largest modulus among the non-trivial multipliers (NaN if there are none).
    stable : bool
    margin : float
    notes : tuple of str
    """

    multipliers: np.ndarray
    labels: tuple
    max_multiplier: float
    stable: bool
    margin: float = DEFAULT_MARGIN
    notes: tuple = ()

    @property
    def nontrivial(self) -> np.ndarray:
        return np.array([m for m, lab in zip(self.multipliers, self.labels) if not lab])

    @property
    def trivial(self) -> dict:
        """Conserved quantity -> its multiplier (close to 1)."""
        return {lab: m for m, lab in zip(self.multipliers, self.labels) if lab}

    def describe(self, digits: int = 6) -> str:
        parts = []
        for m, lab in zip(self.multipliers, self.labels):
            s = format_multiplier(m, digits)
            parts.append(f"{s} (trivial: {lab})" if lab else s)
        return ", ".join(parts)

    def __repr__(self) -> str:
        verdict = "stable" if self.stable else "unstable"
        return (f"Floquet([{self.describe()}], max |mu| = {self.max_multiplier:.6g}, "
                f"{verdict})")


def floquet(J, *, conserved: Mapping | None = None, margin: float = DEFAULT_MARGIN,
            trivial_tol: float = 1e-4) -> Floquet:
    """The Floquet multipliers of the Jacobian `J`, the trivial ones named.

    Parameters
    ----------
    J : array_like, shape (n, n)
        ``DP`` at the fixed point.
    conserved : mapping str -> array_like, shape (n,), optional
        The gradient (in the map's coordinates) of every conserved quantity that is not held.
    margin : float
        ``stable`` needs every non-trivial ``|mu| < 1 - margin``.
    trivial_tol : float
        How close to 1 a conserved quantity's multiplier must be to be called trivial.
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[0]
    if not np.all(np.isfinite(J)):
        return Floquet(np.full(n, np.nan + 0j), ("",) * n, float("nan"), False, margin,
                       ("the Jacobian is not finite",))
    # eigenvectors of J^T are the left eigenvectors of J
    mu, U = np.linalg.eig(J.T)
    order = np.lexsort((-mu.real, -np.abs(mu)))
    mu, U = mu[order], U[:, order]
    labels = [""] * n
    notes = []
    for name, g in (conserved or {}).items():
        g = np.asarray(g, dtype=float).reshape(-1)
        gn = np.linalg.norm(g)
        if not (gn > 0 and np.isfinite(gn)):
            notes.append(f"conserved `{name}` does not change with the map's coordinates: no "
                         "multiplier named after it")
            continue
        score = np.abs(U.T @ g) / (np.linalg.norm(U, axis=0) * gn)
        score[[i for i in range(n) if labels[i]]] = -1.0
        i = int(np.argmax(score))
        if abs(mu[i] - 1.0) <= trivial_tol:
            labels[i] = name
        else:
            notes.append(f"conserved `{name}`: the multiplier along its gradient is "
                         f"{format_multiplier(mu[i], 8)}, not 1 (off by {abs(mu[i] - 1):.2g} > "
                         f"{trivial_tol:g}); the stride does not conserve it to that accuracy, "
                         "so no multiplier is called trivial")
    nontriv = np.array([abs(m) for m, lab in zip(mu, labels) if not lab])
    if nontriv.size:
        mx = float(nontriv.max())
        stable = bool(mx < 1.0 - margin)
    else:
        mx, stable = float("nan"), False
        notes.append("every multiplier is trivial")
    return Floquet(mu, tuple(labels), mx, stable, float(margin), tuple(notes))
