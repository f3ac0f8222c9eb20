"""Independent reference of the spring-mass runner (SLIP): ``scipy.integrate.solve_ivp`` with events.

This module shares nothing with the project (it imports only the standard library, numpy and
scipy; a test checks this with ``ast`` and by running it with the project's packages blocked).
It is the yardstick for the gait analysis in ``gaits/`` and for the compiled ``slip-runner``.

Model
-----
A point mass ``m`` on a massless spring leg (rest length ``l0``, stiffness ``k``), gravity ``g``
along ``-y``, the ground at ``y = 0``, the angle of attack ``alpha`` measured from the
horizontal with the leg ahead of the body (in ``+x``). The state is
``(body_x, body_y, body_vx, body_vy)``.

- **Flight** is ballistic: ``x'' = 0``, ``y'' = -g``; the leg is held at ``alpha``.
- **Touchdown** when ``y = l0 sin(alpha)`` while falling; the foot is put at
  ``x_f = x + l0 cos(alpha)`` on the ground and stays there.
- **Stance**: with ``r = (x - x_f, y)``, ``L = |r|``::

      m x'' = k (l0 - L) (x - x_f) / L,        m y'' = k (l0 - L) y / L - m g

- **Lift-off** when ``L = l0`` while the leg lengthens.
- **Apex** (the Poincare section) when ``y'`` crosses zero downward in flight.

One stride runs from a state (normally an apex) through descent, stance and ascent to the next
apex. The energy ``E = m g y + m (vx^2 + vy^2) / 2 + k (l0 - L)^2 / 2`` (spring term in stance
only) is conserved.

Fixed-energy apex map (Seyfarth et al. 2002)
--------------------------------------------
At an apex ``vy = 0``; with ``E`` held fixed, ``vx = sqrt(2 (E/m - g y))`` follows from the apex
height ``y``, and the map is the scalar ``y -> P(y)``. (Only the forward root is taken: a
fixed point of ``P`` whose stance throws the body back, ``vx`` returning negative, is listed with
``forward = False``; it is no periodic run.) Its fixed points are found here by a scan
of ``P(y) - y`` and ``brentq``; its slope by Richardson-extrapolated central differences. The
stable band of ``alpha`` ends where the two fixed points merge (the minimum of ``P(y) - y`` over
``y`` reaches zero: a saddle-node) and where the slope at the lower fixed point passes ``-1``
(period doubling); both edges are found by ``brentq`` on ``alpha``.

Status codes of :func:`stride`: 0 ok, 1 the start is at or below the touchdown height (the leg
would begin in the ground), 2 the body fell in stance (``y`` reached ``1e-3 l0``), 3 no apex after
lift-off (the body leaves the ground falling), 4 a phase did not end within its time limit,
5 the integrator failed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

__all__ = [
    "M", "L0", "K", "G", "Y_APEX", "VX_APEX", "RTOL", "ATOL", "STATE_NAMES", "PARAM_NAMES",
    "MESSAGES", "Stride", "params", "stride", "stride_batch", "energy", "energy_batch",
    "apex_speed", "apex_map", "fixed_points", "slope", "FixedPoint", "fold_alpha",
    "period_doubling_alpha", "stable_band", "default_energy",
]

M, L0, K, G = 80.0, 1.0, 20000.0, 9.81
#: the default apex state (Seyfarth et al.'s 5 m/s case at 1 m); it defines the held energy
Y_APEX, VX_APEX = 1.0, 5.0
RTOL, ATOL = 1e-12, 1e-12
STATE_NAMES = ("body_x", "body_y", "body_vx", "body_vy")
#: column order of the parameter rows of :func:`stride_batch`
PARAM_NAMES = ("m", "l0", "k", "g", "alpha")
MESSAGES = {
    1: "the start is at or below the touchdown height l0 sin(alpha)",
    2: "the body fell in stance",
    3: "no apex after lift-off: the body leaves the ground falling",
    4: "a phase did not end within its time limit",
    5: "the integrator failed",
}
_T_MAX = 10.0  # s, per phase


def params(k: float = K, alpha: float = 1.2, *, m: float = M, l0: float = L0,
           g: float = G) -> np.ndarray:
    """A parameter row in :data:`PARAM_NAMES` order."""
    return np.array([m, l0, k, g, alpha], dtype=float)


@dataclass(frozen=True)
class Stride:
    """One stride: the state at the next apex, the time it took and the phase durations."""

    state: np.ndarray          # (4,) at the next apex (or where the stride stopped)
    period: float
    status: int
    t_descent: float = math.nan
    t_stance: float = math.nan
    t_ascent: float = math.nan
    foot_x: float = math.nan


def _flight(t, s, g):
    return [s[2], s[3], 0.0, -g]


def _stance(t, s, m, l0, k, g, xf):
    dx, y = s[0] - xf, s[1]
    L = math.hypot(dx, y)
    f = k * (l0 - L) / (m * L)
    return [s[2], s[3], f * dx, f * y - g]


def _ivp(fun, s0, args, events, rtol, atol):
    return solve_ivp(fun, (0.0, _T_MAX), s0, method="DOP853", args=args, events=events,
                     rtol=rtol, atol=atol)


def stride(state, p, *, rtol: float = RTOL, atol: float = ATOL) -> Stride:
    """Integrate from `state` through descent, stance and ascent to the next apex.

    Parameters
    ----------
    state : array_like, shape (4,)
        ``(body_x, body_y, body_vx, body_vy)``; normally an apex (``body_vy = 0``).
    p : array_like, shape (5,)
        ``(m, l0, k, g, alpha)``.
    """
    m, l0, k, g, alpha = (float(v) for v in p)
    s0 = np.asarray(state, dtype=float)
    y_td = l0 * math.sin(alpha)
    if s0[1] <= y_td:
        return Stride(s0.copy(), math.nan, 1)

    def touchdown(t, s, g):
        return s[1] - y_td
    touchdown.terminal, touchdown.direction = True, -1
    d = _ivp(_flight, s0, (g,), [touchdown], rtol, atol)
    if d.status < 0:
        return Stride(d.y[:, -1], math.nan, 5)
    if not d.t_events[0].size:
        return Stride(d.y[:, -1], math.nan, 4)
    t1, s1 = float(d.t_events[0][0]), d.y_events[0][0].copy()
    s1[1] = y_td  # on the event surface exactly
    xf = s1[0] + l0 * math.cos(alpha)

    def liftoff(t, s, m, l0, k, g, xf):
        return math.hypot(s[0] - xf, s[1]) - l0
    liftoff.terminal, liftoff.direction = True, 1

    def fell(t, s, m, l0, k, g, xf):
        return s[1] - 1e-3 * l0
    fell.terminal, fell.direction = True, -1
    st = _ivp(_stance, s1, (m, l0, k, g, xf), [liftoff, fell], rtol, atol)
    if st.status < 0:
        return Stride(st.y[:, -1], math.nan, 5, t1, foot_x=xf)
    if st.t_events[1].size:
        return Stride(st.y_events[1][0], math.nan, 2, t1, foot_x=xf)
    if not st.t_events[0].size:
        return Stride(st.y[:, -1], math.nan, 4, t1, foot_x=xf)
    t2, s2 = float(st.t_events[0][0]), st.y_events[0][0].copy()
    if s2[3] <= 0.0:
        return Stride(s2, math.nan, 3, t1, t2, foot_x=xf)

    def apex(t, s, g):
        return s[3]
    apex.terminal, apex.direction = True, -1
    a = _ivp(_flight, s2, (g,), [apex], rtol, atol)
    if a.status < 0:
        return Stride(a.y[:, -1], math.nan, 5, t1, t2, foot_x=xf)
    if not a.t_events[0].size:
        return Stride(a.y[:, -1], math.nan, 4, t1, t2, foot_x=xf)
    t3, s3 = float(a.t_events[0][0]), a.y_events[0][0].copy()
    s3[3] = 0.0  # on the section exactly
    return Stride(s3, t1 + t2 + t3, 0, t1, t2, t3, xf)


def stride_batch(X, P, *, rtol: float = RTOL, atol: float = ATOL):
    """:func:`stride` row by row: the batched stride function ``(X, P) -> (X_next, period, status)``.

    Parameters
    ----------
    X : ndarray, shape (B, 4)
    P : ndarray, shape (B, 5)
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    P = np.atleast_2d(np.asarray(P, dtype=float))
    if P.shape[0] == 1 and X.shape[0] > 1:
        P = np.repeat(P, X.shape[0], axis=0)
    out = np.full_like(X, np.nan)
    period = np.full(X.shape[0], np.nan)
    status = np.zeros(X.shape[0], dtype=np.int64)
    for i in range(X.shape[0]):
        r = stride(X[i], P[i], rtol=rtol, atol=atol)
        out[i], period[i], status[i] = r.state, r.period, r.status
    return out, period, status


def energy(state, p) -> float:
    """``m g y + m (vx^2 + vy^2) / 2`` (a flight state: the spring is relaxed)."""
    m, g = float(p[0]), float(p[3])
    return m * g * state[1] + 0.5 * m * (state[2] ** 2 + state[3] ** 2)


def energy_batch(X, P):
    """:func:`energy` of every row: ``(B, 4), (B, 5) -> (B,)``."""
    X, P = np.atleast_2d(X), np.atleast_2d(P)
    return P[:, 0] * P[:, 3] * X[:, 1] + 0.5 * P[:, 0] * (X[:, 2] ** 2 + X[:, 3] ** 2)


def default_energy(p) -> float:
    """The energy of the default apex ``body_y = 1.0, body_vx = 5.0`` (1784.8 J at m = 80 kg)."""
    return energy((0.0, Y_APEX, VX_APEX, 0.0), p)


def apex_speed(y: float, E: float, p) -> float:
    """``vx = sqrt(2 (E/m - g y))``: the forward speed of an apex at height `y` with energy `E`."""
    m, g = float(p[0]), float(p[3])
    return math.sqrt(2.0 * (E / m - g * y))


def apex_map(y: float, p, E: float | None = None, *, rtol: float = RTOL) -> tuple[float, int]:
    """The fixed-energy apex map ``y -> P(y)``: the next apex height, and the stride's status."""
    E = default_energy(p) if E is None else E
    m, g = float(p[0]), float(p[3])
    if y >= E / (m * g):
        return math.nan, 1
    r = stride((0.0, y, apex_speed(y, E, p), 0.0), p, rtol=rtol)
    return (float(r.state[1]) if r.status == 0 else math.nan), r.status


def slope(y: float, p, E: float | None = None, *, h: float = 2e-4) -> float:
    """``P'(y)`` by Richardson-extrapolated central differences (error O(h^4) + noise / h)."""
    def d(hh):
        return (apex_map(y + hh, p, E)[0] - apex_map(y - hh, p, E)[0]) / (2.0 * hh)
    return (4.0 * d(h / 2.0) - d(h)) / 3.0


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point of the fixed-energy apex map: ``y = P(y)``, its slope and the full orbit."""

    y: float
    vx: float
    multiplier: float
    period: float
    stride_length: float
    forward: bool = True   # the next apex moves forward too (else: thrown back, no gait)


def _domain(p, E):
    m, l0, g, alpha = float(p[0]), float(p[1]), float(p[3]), float(p[4])
    return l0 * math.sin(alpha), E / (m * g)


def fixed_points(p, E: float | None = None, *, n: int = 48, xtol: float = 1e-14) -> list:
    """Every fixed point of the fixed-energy map on its domain, lowest first.

    The domain is ``l0 sin(alpha) < y < E / (m g)``; it is scanned at `n` heights, spaced evenly
    in ``sqrt(y - l0 sin(alpha))`` (the stable fixed point lies close above the touchdown height),
    and every sign change of ``P(y) - y`` between two successful strides is refined by ``brentq``.
    """
    E = default_energy(p) if E is None else E
    lo, hi = _domain(p, E)
    ys = lo + (hi - lo) * np.linspace(0.0, 1.0, n + 2)[1:-1] ** 2
    f = np.array([apex_map(y, p, E)[0] - y for y in ys])
    out = []
    for i in range(n - 1):
        if np.isfinite(f[i]) and np.isfinite(f[i + 1]) and f[i] * f[i + 1] < 0:
            y = brentq(lambda z: apex_map(z, p, E)[0] - z, ys[i], ys[i + 1], xtol=xtol,
                       rtol=4 * np.finfo(float).eps, maxiter=200)
            r = stride((0.0, y, apex_speed(y, E, p), 0.0), p)
            out.append(FixedPoint(y, apex_speed(y, E, p), slope(y, p, E), r.period,
                                  float(r.state[0]), bool(r.state[2] > 0.0)))
    return out


def _min_gap(alpha: float, k: float, E: float, y_guess: float) -> tuple[float, float]:
    """``min_y (P(y) - y)`` near `y_guess` at (`k`, `alpha`), and where it is."""
    p = params(k, alpha)
    lo, hi = _domain(p, E)
    a, b = max(lo + 1e-9, y_guess - 0.05), min(hi - 1e-9, y_guess + 0.05)

    def gap(y):
        v, st = apex_map(y, p, E)
        return v - y if st == 0 else 1.0  # a failed stride is no fixed point
    r = minimize_scalar(gap, bounds=(a, b), method="bounded", options={"xatol": 1e-10})
    return float(r.fun), float(r.x)


def fold_alpha(k: float, a_none: float, a_some: float, *, E: float | None = None,
               xtol: float = 1e-10) -> float:
    """The angle of attack where the two fixed points merge (saddle-node), between `a_none`
    (no fixed point) and `a_some` (two fixed points): ``brentq`` on ``min_y (P(y) - y) = 0``."""
    E = default_energy(params(k, a_some)) if E is None else E
    fps = fixed_points(params(k, a_some), E)
    if len(fps) < 2:
        raise ValueError(f"alpha = {a_some}: {len(fps)} fixed points, expected the pair")
    # the pair: the two lowest fixed points (the lower stable or period-doubled, the upper one
    # with slope > 1)
    guess = [0.5 * (fps[0].y + fps[1].y)]

    def h(alpha):
        v, y = _min_gap(alpha, k, E, guess[0])
        guess[0] = y
        return v
    return brentq(h, a_none, a_some, xtol=xtol)


def _lower_fixed_point(k, alpha, E, y_guess, width=0.02):
    p = params(k, alpha)
    lo, hi = _domain(p, E)
    a, b = max(lo + 1e-9, y_guess - width), min(hi - 1e-9, y_guess + width)
    return brentq(lambda z: apex_map(z, p, E)[0] - z, a, b, xtol=1e-14,
                  rtol=4 * np.finfo(float).eps, maxiter=200)


def period_doubling_alpha(k: float, a_in: float, a_out: float, *, E: float | None = None,
                          xtol: float = 1e-10) -> float:
    """The angle of attack where the slope at the lower fixed point passes -1, between `a_in`
    (slope > -1) and `a_out` (slope < -1): ``brentq`` on ``P'(y*(alpha)) + 1``."""
    E = default_energy(params(k, a_in)) if E is None else E
    y = [fixed_points(params(k, a_in), E)[0].y]

    def h(alpha):
        ystar = _lower_fixed_point(k, alpha, E, y[0])
        y[0] = ystar
        return slope(ystar, params(k, alpha), E) + 1.0
    return brentq(h, a_in, a_out, xtol=xtol)


def stable_band(k: float, alphas, *, E: float | None = None) -> tuple[float, float]:
    """The stable band ``(alpha_fold, alpha_period_doubling)`` at stiffness `k` (rad).

    `alphas` is a coarse increasing grid that contains the band; at each of its angles the fixed
    points are counted and the lowest one's slope taken. The lower edge is where a pair of fixed
    points is born between two grid angles (a third, upper unstable fixed point at slow high apexes
    may exist on both sides), the upper edge where the lowest one's slope passes -1; both are then
    refined by :func:`fold_alpha` and :func:`period_doubling_alpha`.
    """
    alphas = [float(a) for a in alphas]
    E = default_energy(params(k, alphas[0])) if E is None else E
    info = []
    for a in alphas:
        fps = fixed_points(params(k, a), E)
        info.append((a, len(fps), fps[0].multiplier if fps else math.nan))
    lo = hi = None
    for (a0, n0, s0), (a1, n1, s1) in zip(info, info[1:]):
        if lo is None and n1 - n0 == 2:  # a pair is born (a third, upper one may be there)
            lo = fold_alpha(k, a0, a1, E=E)
        if n0 >= 1 and n1 >= 1 and s0 > -1.0 >= s1 and abs(s0) < 1.0:
            hi = period_doubling_alpha(k, a0, a1, E=E)
    if lo is None or hi is None:
        raise ValueError(f"k = {k}: the grid {alphas[0]}..{alphas[-1]} does not hold both edges "
                         f"of the band ({info})")
    return lo, hi
