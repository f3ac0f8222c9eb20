"""Every fixed point of a one-dimensional return map on an interval: scan, bracket, polish.

A map with one reduced coordinate ``z`` (the fixed-energy apex map of a runner, ``z = body_y``)
can have several fixed points; for the spring-mass runner a lower one, stable in a band of
angles of attack, an upper unstable one (slope > 1) and, at slow high apexes, a third. Newton
finds one of them, depending on its guess. Here:

1. ``g(z) = P(z) - z`` is evaluated on a grid of ``n`` points of ``(lo, hi)`` (one call of the
   stride function for all grid points of all parameter rows; ``spacing="sqrt"`` crowds the
   points towards ``lo`` as ``lo + (hi - lo) u^2``, where the runner's stable fixed point sits
   just above the touchdown height);
2. every sign change between two successful strides is refined by regula falsi (Illinois), all
   brackets of all rows together, one stride per bracket per round, to ``xtol``;
3. each root is polished by Newton (:func:`gaits.find_fixed_points`), which gives its
   Jacobian and multipliers in the usual form.

A pair of fixed points closer together than the grid spacing shows no sign change: a local
minimum of ``|g|`` between two same-signed neighbours that is small against its neighbours is
reported in ``notes`` ("refine the scan"), as are stretches where the strides fail. Newton from
the default guess is run as well, and ``newton_index`` says which fixed point it found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import GaitError
from .newton import FixedPoint, NewtonOptions, find_fixed_points
from .returnmap import ReturnMap

__all__ = ["FixedPointSet", "fixed_points_1d", "fixed_points_1d_batch"]


@dataclass(frozen=True, repr=False, eq=False)
class FixedPointSet:
    """All fixed points found on an interval for one parameter row.

    Attributes
    ----------
    coordinate : str
    params : ndarray, shape (n_params,)
    grid, gap : ndarray, shape (n,)
        The scan: ``z`` and ``P(z) - z`` (NaN where the stride failed).
    points : tuple of FixedPoint
        Increasing in `coordinate`.
    newton : FixedPoint
        Newton from the guess (default: the map's reference state).
    newton_index : int or None
        Which of `points` Newton found (None: none of them, or it failed).
    notes : tuple of str
    """

    coordinate: str
    params: np.ndarray
    grid: np.ndarray
    gap: np.ndarray
    points: tuple
    newton: FixedPoint
    newton_index: int | None
    notes: tuple

    @property
    def stable(self) -> tuple:
        """The stable fixed points."""
        return tuple(p for p in self.points if p.stable)

    def __repr__(self) -> str:
        lines = [f"FixedPointSet({self.coordinate}: {len(self.points)} fixed points on "
                 f"[{self.grid[0]:.6g}, {self.grid[-1]:.6g}] ({self.grid.size} scan points))"]
        for i, p in enumerate(self.points):
            tag = "  <- Newton from the guess" if i == self.newton_index else ""
            lines.append(f"  [{i}] {p!r}{tag}")
        if self.newton_index is None:
            lines.append(f"  Newton from the guess: {self.newton!r}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _per_row(v, P, what):
    if callable(v):
        v = v(P)
    a = np.broadcast_to(np.asarray(v, dtype=float).reshape(-1) if np.ndim(v) else
                        np.asarray([v], dtype=float), (P.shape[0],)).copy()
    if not np.all(np.isfinite(a)):
        raise GaitError(f"`{what}` must be finite")
    return a


def fixed_points_1d(rmap: ReturnMap, lo, hi, params=None, **kw) -> FixedPointSet:
    """All fixed points of a one-coordinate map on ``(lo, hi)`` at one parameter row.

    See :func:`fixed_points_1d_batch` for the keywords.
    """
    P = rmap.param_rows(params)
    if P.shape[0] != 1:
        raise GaitError("`fixed_points_1d` takes one parameter row; use fixed_points_1d_batch")
    return fixed_points_1d_batch(rmap, lo, hi, P, **kw)[0]


def fixed_points_1d_batch(rmap: ReturnMap, lo, hi, params=None, *, n: int = 64,
                          spacing: str = "linear", guess=None, xtol: float | None = None,
                          options: NewtonOptions | None = None) -> list:
    """All fixed points on ``(lo, hi)`` for every parameter row, scanned and refined together.

    Parameters
    ----------
    rmap : ReturnMap
        With exactly one reduced coordinate.
    lo, hi : float, array_like (B,), or callable P (B, n_params) -> (B,)
        The interval (open: the ends are not evaluated); e.g. ``lambda P: P[:, 1] *
        np.sin(P[:, 4])`` for the runner's touchdown height.
    params : array_like, shape (B, n_params), optional
    n : int
        Scan points per row (at least 3).
    spacing : {"linear", "sqrt"}
        Even in ``z``, or crowded towards `lo`.
    guess : array_like, optional
        Newton's guess for ``newton`` (default: ``rmap.x_ref``).
    xtol : float, optional
        Bracket width at which regula falsi stops, relative to ``max(1, |z|)``; default
        ``1e-3`` of the Newton tolerance.
    options : NewtonOptions, optional
        For the polishing Newton and for ``newton``.
    """
    if rmap.n_reduced != 1:
        raise GaitError(f"`fixed_points_1d` needs a map with one reduced coordinate, this one "
                        f"has {rmap.n_reduced}: {list(rmap.reduced_names)}")
    if int(n) < 3:
        raise GaitError(f"`n` must be at least 3, got {n}")
    if spacing not in ("linear", "sqrt"):
        raise GaitError(f"`spacing` must be 'linear' or 'sqrt', got {spacing!r}")
    n = int(n)
    opt = options if options is not None else NewtonOptions()
    ropt = opt.resolved(rmap)
    xtol = 1e-3 * ropt.xtol if xtol is None else float(xtol)
    P = rmap.param_rows(params)
    B = P.shape[0]
    lo_, hi_ = _per_row(lo, P, "lo"), _per_row(hi, P, "hi")
    if np.any(~(hi_ > lo_)):
        raise GaitError("`hi` must be above `lo` for every parameter row")
    u = (np.arange(n) + 0.5) / n
    if spacing == "sqrt":
        u = u ** 2
    G = lo_[:, None] + (hi_ - lo_)[:, None] * u[None, :]          # (B, n)
    ev = rmap.evaluate(G.reshape(-1, 1), np.repeat(P, n, axis=0))
    gap = np.where(ev.ok, ev.z_next[:, 0] - G.reshape(-1), np.nan).reshape(B, n)
    name = rmap.reduced_names[0]

    # brackets: sign changes between two successful neighbours
    br_row, br_a, br_b, br_ga, br_gb = [], [], [], [], []
    notes = [[] for _ in range(B)]
    roots = [[] for _ in range(B)]
    for r in range(B):
        g = gap[r]
        for i in range(n - 1):
            if not (math.isfinite(g[i]) and math.isfinite(g[i + 1])):
                continue
            if g[i] == 0.0:
                roots[r].append(G[r, i])
            elif g[i] * g[i + 1] < 0.0:
                br_row.append(r)
                br_a.append(G[r, i])
                br_b.append(G[r, i + 1])
                br_ga.append(g[i])
                br_gb.append(g[i + 1])
        noted = False
        for i in range(1, n - 1):
            a, m, b = g[i - 1], g[i], g[i + 1]
            near = (math.isfinite(a) and math.isfinite(m) and math.isfinite(b) and a * m > 0
                    and m * b > 0 and abs(m) <= min(abs(a), abs(b))
                    and abs(m) < max(abs(a), abs(b))
                    and abs(m) < 0.5 * max(abs(a - m), abs(b - m)))
            if near and not noted:
                notes[r].append(f"|P - {name}| has a local minimum {abs(m):.3g} at {name}="
                                f"{G[r, i]:.6g} without a sign change: a pair of fixed points "
                                "may lie between the scan points there (refine the scan)")
            noted = near
        failed = ~np.isfinite(g)
        if failed.any():
            runs, start = [], None
            for i in range(n + 1):
                f = i < n and failed[i]
                if f and start is None:
                    start = i
                elif not f and start is not None:
                    runs.append((start, i - 1))
                    start = None
            first = int(np.flatnonzero(failed)[0])
            why = ev.messages[r * n + first]
            notes[r].append(f"strides failed at {int(failed.sum())} of {n} scan points ("
                            + ", ".join(f"{name} {G[r, a]:.6g}..{G[r, b]:.6g}" for a, b in runs)
                            + f"); the first: {why}")

    # regula falsi (Illinois) on every bracket together
    if br_row:
        a, b = np.array(br_a), np.array(br_b)
        ga, gb = np.array(br_ga), np.array(br_gb)
        rows = np.array(br_row)
        side = np.zeros(a.size, dtype=int)
        live = np.ones(a.size, dtype=bool)
        dropped = np.zeros(a.size, dtype=bool)
        for _ in range(200):
            width = np.abs(b - a) <= xtol * np.maximum(1.0, np.abs(a))
            live &= ~width
            if not live.any():
                break
            k = np.flatnonzero(live)
            c = b[k] - gb[k] * (b[k] - a[k]) / (gb[k] - ga[k])
            bad = ~np.isfinite(c) | (c <= np.minimum(a[k], b[k])) | (c >= np.maximum(a[k], b[k]))
            c = np.where(bad, 0.5 * (a[k] + b[k]), c)
            e = rmap.evaluate(c[:, None], P[rows[k]])
            gc = np.where(e.ok, e.z_next[:, 0] - c, np.nan)
            for q, idx in enumerate(k):
                if not math.isfinite(gc[q]):
                    live[idx] = False
                    dropped[idx] = True
                    notes[rows[idx]].append(f"a stride inside the bracket [{a[idx]:.6g}, "
                                            f"{b[idx]:.6g}] failed: {e.messages[q]}")
                    continue
                if gc[q] == 0.0:
                    a[idx] = b[idx] = c[q]
                    live[idx] = False
                elif gc[q] * ga[idx] > 0:
                    a[idx], ga[idx] = c[q], gc[q]
                    if side[idx] == -1:
                        gb[idx] *= 0.5
                    side[idx] = -1
                else:
                    b[idx], gb[idx] = c[q], gc[q]
                    if side[idx] == 1:
                        ga[idx] *= 0.5
                    side[idx] = 1
        for q in np.flatnonzero(~dropped):
            roots[rows[q]].append(0.5 * (a[q] + b[q]))

    # polish every root by Newton (multipliers), and Newton from the guess, in one batch
    flat_r = [r for r in range(B) for _ in roots[r]]
    flat_z = [z for r in range(B) for z in roots[r]]
    g0 = rmap.guess_rows(guess, B)
    Z = np.concatenate([np.array(flat_z).reshape(-1, 1), g0]) if flat_z else g0
    PP = np.concatenate([P[np.array(flat_r, dtype=int)], P]) if flat_z else P
    fps = find_fixed_points(rmap, Z, PP, options=opt)
    polished, newton = fps[: len(flat_z)], fps[len(flat_z):]
    out = []
    for r in range(B):
        mine = [(z, fp) for rr, z, fp in zip(flat_r, flat_z, polished) if rr == r]
        pts = []
        for z, fp in mine:
            if not fp.ok:
                notes[r].append(f"the root {name}={z:.10g} of the scan did not polish: "
                                f"{fp.message}")
                continue
            if abs(fp.z[0] - z) > 1e-6 * max(1.0, abs(z)):
                notes[r].append(f"Newton from the root {name}={z:.10g} went to "
                                f"{fp.z[0]:.10g}")
            if not any(abs(fp.z[0] - p.z[0]) <= 1e-8 * max(1.0, abs(z)) for p in pts):
                pts.append(fp)
        pts.sort(key=lambda p: p.z[0])
        nw = newton[r]
        idx = None
        if nw.ok:
            for i, p in enumerate(pts):
                if abs(p.z[0] - nw.z[0]) <= 1e-6 * max(1.0, abs(p.z[0])):
                    idx = i
                    break
        out.append(FixedPointSet(name, P[r].copy(), G[r].copy(), gap[r].copy(), tuple(pts), nw,
                                 idx, tuple(notes[r])))
    return out
