"""Natural-parameter continuation of a fixed point, with its bifurcations located and named.

Along increasing (or decreasing) values of one parameter, each fixed point is found by Newton
from the previous one. Between two neighbouring values:

- **the branch ends** (one side converged, the other did not): the parameter is bisected,
  Newton always starting from the nearest converged point, down to ``refine_tol``. If the
  multiplier nearest +1 at the last converged point is within ``fold_tol`` of 1, the event is a
  **saddle-node** (two fixed points merge and vanish: the Jacobian ``I - DP`` becomes singular);
  otherwise it is reported as ``"lost"`` with the failure's own reason (a stride that fails, the
  domain left);
- **a real multiplier passes -1**: a **period doubling** (flip);
- **a real multiplier passes +1** between two converged points: ``"fold"`` (Newton jumped to
  the other branch across a saddle-node, or a transcritical or pitchfork point);
- **a complex pair leaves or enters the unit circle**: ``"neimark-sacker"``.

Crossings are located by regula falsi (Illinois) on the critical multiplier, ``mu + 1``,
``mu - 1`` or ``|mu| - 1``, with Newton from the nearest converged point at each trial value,
down to ``refine_tol`` in the parameter. Nothing is hidden: every failed point keeps its
status and message, and a branch that is lost is reseeded from the initial guess at the next
value (that point may lie on another branch; the event says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import GaitError
from .multipliers import format_multiplier
from .newton import FixedPoint, NewtonOptions, find_fixed_point
from .returnmap import ReturnMap

__all__ = ["Bifurcation", "Continuation", "continuation", "multiplier_counts"]

_IMAG = 1e-9


def multiplier_counts(fp: FixedPoint) -> tuple:
    """``(n real < -1, n real > 1, n complex outside)`` among the non-trivial multipliers."""
    if not fp.ok or fp.floquet is None:
        return (0, 0, 0)
    neg = pos = cpx = 0
    for m, lab in zip(fp.floquet.multipliers, fp.floquet.labels):
        if lab:
            continue
        if abs(m.imag) <= _IMAG * max(1.0, abs(m)):
            neg += m.real < -1.0
            pos += m.real > 1.0
        else:
            cpx += abs(m) > 1.0
    return (int(neg), int(pos), int(cpx))


def _critical(fp: FixedPoint, kind: str) -> float:
    """The signed distance of the critical multiplier from its crossing."""
    best = math.inf
    for m, lab in zip(fp.floquet.multipliers, fp.floquet.labels):
        if lab:
            continue
        real = abs(m.imag) <= _IMAG * max(1.0, abs(m))
        if kind == "period-doubling" and real:
            v = m.real + 1.0
        elif kind == "fold" and real:
            v = m.real - 1.0
        elif kind == "neimark-sacker" and not real:
            v = abs(m) - 1.0
        else:
            continue
        if abs(v) < abs(best):
            best = v
    return best


def _nearest_plus_one(fp: FixedPoint) -> complex:
    ms = [m for m, lab in zip(fp.floquet.multipliers, fp.floquet.labels) if not lab]
    return min(ms, key=lambda m: abs(m - 1.0)) if ms else complex("nan")


@dataclass(frozen=True, repr=False, eq=False)
class Bifurcation:
    """A bifurcation (or the end of a branch) located between two parameter values.

    Attributes
    ----------
    kind : str
        ``"saddle-node"``, ``"period-doubling"``, ``"fold"``, ``"neimark-sacker"`` or
        ``"lost"`` (module docstring).
    param : str
    value : float
        The estimate: the middle of the final bracket.
    bracket : (float, float)
        ``(converged or before, failed or after)`` values, ``|b - a| <= refine_tol`` when refined.
    multiplier : complex
        The critical multiplier at the converged point nearest the event.
    point : FixedPoint
        That converged point.
    message : str
    """

    kind: str
    param: str
    value: float
    bracket: tuple
    multiplier: complex
    point: FixedPoint
    message: str

    def __repr__(self) -> str:
        a, b = self.bracket
        return (f"Bifurcation({self.kind} at {self.param}={self.value:.10g} "
                f"[{a:.10g}, {b:.10g}], multiplier {format_multiplier(self.multiplier, 8)}: "
                f"{self.message})")


@dataclass(frozen=True, repr=False, eq=False)
class Continuation:
    """A fixed point followed along one parameter.

    Attributes
    ----------
    param : str
    values : ndarray, shape (N,)
    points : tuple of FixedPoint
        One per value (with its status where it failed).
    events : tuple of Bifurcation
    reseeded : tuple of bool
        The point was found from the initial guess because Newton from the previous (converged)
        point failed: the branch was lost, and this point may lie on another one.
    """

    param: str
    values: np.ndarray
    points: tuple
    events: tuple
    reseeded: tuple

    def stable_ranges(self) -> list:
        """``[(lo, hi), ...]``: the parameter ranges where the continued fixed point is stable.

        An end inside the grid is the refined event between the two grid values where the
        stability changes (a saddle-node, a crossing of -1); where there is none, the last
        stable grid value. An end at the grid's border is that value.
        """
        vals = list(self.values)
        stab = [p.stable for p in self.points]
        out = []
        i = 0
        while i < len(vals):
            if not stab[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(vals) and stab[j + 1]:
                j += 1
            lo = vals[i] if i == 0 else self._edge(vals[i - 1], vals[i], vals[i])
            hi = vals[j] if j == len(vals) - 1 else self._edge(vals[j], vals[j + 1], vals[j])
            out.append((min(lo, hi), max(lo, hi)))
            i = j + 1
        return out

    def _edge(self, a, b, default):
        # the event between the two grid values (a grid value sitting on the bifurcation
        # itself may put the event just outside: a tolerance of 1e-9 of the interval)
        w = 1e-9 * abs(b - a)
        lo, hi = min(a, b) - w, max(a, b) + w
        for e in self.events:
            if lo <= e.value <= hi:
                return e.value
        return default

    def __repr__(self) -> str:
        n_ok = sum(p.ok for p in self.points)
        n_st = sum(p.stable for p in self.points)
        lines = [f"Continuation({self.param}: {len(self.points)} values "
                 f"{self.values[0]:.6g}..{self.values[-1]:.6g}, {n_ok} converged, {n_st} stable, "
                 f"{len(self.events)} events)"]
        lines += [f"  {e!r}" for e in self.events]
        return "\n".join(lines)


def _solve(rmap, P0, j, v, guess, opt):
    p = P0.copy()
    p[j] = v
    return find_fixed_point(rmap, guess, p, options=opt)


def _refine_end(rmap, P0, j, v_ok, fp_ok, v_bad, opt, tol):
    """Bisect between a converged value and a failed one (Newton from the nearest converged)."""
    last_fail = None
    while abs(v_bad - v_ok) > tol:
        mid = 0.5 * (v_ok + v_bad)
        fp = _solve(rmap, P0, j, mid, fp_ok.z, opt)
        if fp.ok:
            v_ok, fp_ok = mid, fp
        else:
            v_bad, last_fail = mid, fp
    return v_ok, fp_ok, v_bad, last_fail


def _refine_crossing(rmap, P0, j, kind, va, fa, vb, fb, opt, tol):
    """Regula falsi (Illinois) on the critical multiplier between two converged points."""
    ga, gb = _critical(fa, kind), _critical(fb, kind)
    side = 0
    for _ in range(200):
        if abs(vb - va) <= tol or not (math.isfinite(ga) and math.isfinite(gb)):
            break
        if ga * gb < 0 and ga != gb:
            v = vb - gb * (vb - va) / (gb - ga)
            # keep the trial point off the bracket's ends (a stalled side is bisected)
            lo, hi = min(va, vb), max(va, vb)
            w = hi - lo
            v = min(max(v, lo + 0.01 * w), hi - 0.01 * w)
        else:
            v = 0.5 * (va + vb)
        near = fa if abs(v - va) <= abs(v - vb) else fb
        fp = _solve(rmap, P0, j, v, near.z, opt)
        if not fp.ok:
            break
        g = _critical(fp, kind)
        if g * ga > 0:
            va, fa, ga = v, fp, g
            if side == -1:
                gb *= 0.5
            side = -1
        else:
            vb, fb, gb = v, fp, g
            if side == 1:
                ga *= 0.5
            side = 1
        if abs(vb - va) <= tol:
            break
    return va, fa, vb, fb


def continuation(rmap: ReturnMap, param: str, values, *, guess=None, params=None,
                 refine: bool = True, refine_tol: float | None = None, fold_tol: float = 0.1,
                 options: NewtonOptions | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Continuation:
    """Follow a fixed point of `rmap` along `param` over `values` and locate its bifurcations.

    Parameters
    ----------
    rmap : ReturnMap
    param : str
        One of ``rmap.param_names``.
    values : array_like, shape (N,)
        Strictly increasing or strictly decreasing.
    guess : array_like, optional
        The guess at the first value (and for reseeding); default ``rmap.x_ref``.
    params : array_like, shape (n_params,), optional
        The other parameters; default ``rmap.params``.
    refine : bool
        Locate every event to `refine_tol` (else the event's bracket is the grid interval).
    refine_tol : float, optional
        Default ``1e-4`` of the smallest grid spacing.
    fold_tol : float
        A branch end is a saddle-node when a multiplier is within this of +1 there.
    options : NewtonOptions, optional
    progress : callable (done, total), optional
        Called after each grid value.

    Returns
    -------
    Continuation
    """
    j = rmap.param_index(param)
    vals = np.asarray(values, dtype=float).reshape(-1)
    if vals.size < 1 or not np.all(np.isfinite(vals)):
        raise GaitError(f"`values` of `{param}` must be finite and not empty")
    d = np.diff(vals)
    if vals.size > 1 and not (np.all(d > 0) or np.all(d < 0)):
        raise GaitError(f"`values` of `{param}` must be strictly increasing or decreasing")
    tol = (float(refine_tol) if refine_tol is not None
           else (1e-4 * float(np.min(np.abs(d))) if vals.size > 1 else 0.0))
    P0 = rmap.param_rows(params)[0].copy()
    opt = options if options is not None else NewtonOptions()
    g0 = rmap.guess_rows(guess)[0]
    points, reseeded = [], []
    for k, v in enumerate(vals):
        prev = points[-1] if points else None
        if prev is not None and prev.ok:
            fp = _solve(rmap, P0, j, v, prev.z, opt)
            again = False
            if not fp.ok and not np.allclose(prev.z, g0):
                retry = _solve(rmap, P0, j, v, g0, opt)
                if retry.ok:
                    fp, again = retry, True
        else:
            fp, again = _solve(rmap, P0, j, v, g0, opt), False
        points.append(fp)
        reseeded.append(bool(again and fp.ok))
        if progress is not None:
            progress(k + 1, vals.size)

    events = []
    for k in range(vals.size - 1):
        a, b = points[k], points[k + 1]
        va, vb = float(vals[k]), float(vals[k + 1])
        if a.ok != b.ok or (a.ok and b.ok and reseeded[k + 1]):
            if a.ok and b.ok:  # the branch was lost and found again elsewhere from the guess
                fail = _solve(rmap, P0, j, vb, a.z, opt)
                v_ok, f_ok, v_bad, last = (va, a, vb, fail)
            elif a.ok:
                v_ok, f_ok, v_bad, last = va, a, vb, b
            else:
                v_ok, f_ok, v_bad, last = vb, b, va, a
            if refine:
                v_ok, f_ok, v_bad, lf = _refine_end(rmap, P0, j, v_ok, f_ok, v_bad, opt, tol)
                last = lf or last
            mu = _nearest_plus_one(f_ok)
            why = last.message if last is not None else ""
            if abs(mu - 1.0) <= fold_tol:
                kind = "saddle-node"
                msg = (f"the fixed point {_coords(f_ok)} ends with a multiplier "
                       f"{format_multiplier(mu, 6)} near +1; beyond: {why}")
            else:
                kind = "lost"
                msg = (f"the branch ends at {_coords(f_ok)} (nearest multiplier to +1: "
                       f"{format_multiplier(mu, 6)}); beyond: {why}")
            if reseeded[k + 1] and b.ok:
                msg += f"; reseeded from the guess at {param}={vb:.6g}: {_coords(b)}"
            events.append(Bifurcation(kind, param, 0.5 * (v_ok + v_bad), (v_ok, v_bad), mu,
                                      f_ok, msg))
            continue
        if not (a.ok and b.ok):
            continue
        ca, cb = multiplier_counts(a), multiplier_counts(b)
        for idx, kind in enumerate(("period-doubling", "fold", "neimark-sacker")):
            if ca[idx] == cb[idx]:
                continue
            xa, fa, xb, fb = va, a, vb, b
            if refine:
                xa, fa, xb, fb = _refine_crossing(rmap, P0, j, kind, va, a, vb, b, opt, tol)
            near = fa if abs(_critical(fa, kind)) <= abs(_critical(fb, kind)) else fb
            mu = _crit_mu(near, kind)
            side = "leaves" if ca[idx] < cb[idx] else "enters"
            what = {"period-doubling": "a real multiplier passes -1",
                    "fold": "a real multiplier passes +1",
                    "neimark-sacker": "a complex pair crosses the unit circle"}[kind]
            events.append(Bifurcation(kind, param, 0.5 * (xa + xb), (xa, xb), mu, near,
                                      f"{what} (the multiplier {side} the unit circle as "
                                      f"{param} goes from {va:.6g} to {vb:.6g}) at "
                                      f"{_coords(near)}"))
    return Continuation(param, vals, tuple(points), tuple(events), tuple(reseeded))


def _crit_mu(fp, kind):
    target = {"period-doubling": -1.0, "fold": 1.0}.get(kind)
    ms = [m for m, lab in zip(fp.floquet.multipliers, fp.floquet.labels) if not lab]
    if target is None:
        cx = [m for m in ms if abs(m.imag) > _IMAG * max(1.0, abs(m))]
        return min(cx, key=lambda m: abs(abs(m) - 1.0)) if cx else complex("nan")
    return min(ms, key=lambda m: abs(m - target)) if ms else complex("nan")


def _coords(fp: FixedPoint) -> str:
    return ", ".join(f"{n}={fp.state[fp.state_names.index(n)]:.8g}" for n in fp.reduced_names)
