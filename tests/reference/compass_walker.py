"""Independent reference of the passive compass-gait walker: own Lagrangian, own impact law.

This module shares nothing with the project (it imports only the standard library, numpy and
scipy; a test checks this with ``ast`` and by running it with the project's packages blocked).

Model (Goswami, Thuilot & Espiau 1998 setting)
----------------------------------------------
Two rigid massless legs of length ``l = a + b`` hinged at the hip; each carries a point mass
``m`` at ``a`` from its foot (``b`` from the hip); a point mass ``m_h`` at the hip; gravity ``g``
along ``-y``; a slope of angle ``gamma`` descending in ``+x``. The walker walks in ``+x``.

Coordinates: the absolute leg angles ``th_st`` (stance) and ``th_sw`` (swing) from the
vertical, each the direction from that leg's foot to the hip, ``(sin th, cos th)``; so
``th_st > 0`` leans the stance leg forward. With the stance foot pinned at the origin::

    hip = l (sin th_st, cos th_st)
    stance mass = a (sin th_st, cos th_st)
    swing mass  = hip - b (sin th_sw, cos th_sw),    swing foot = hip - l (sin th_sw, cos th_sw)

Lagrange's equations for point masses ``p_k(q)`` with Jacobians ``J_k = dp_k/dq``::

    M(q) qdd = - sum_k m_k J_k^T (Jdot_k qd) - dV/dq,    M = sum_k m_k J_k^T J_k,
    V = g sum_k m_k y_k

(``Jdot_k qd`` is the velocity-product acceleration of ``p_k``, formed here by hand).

Heel strike and impact
----------------------
With ``phi = th - gamma`` (angles from the slope normal) the swing foot's height above the slope
is ``l (cos phi_st - cos phi_sw)`` and its distance ahead of the stance foot along the slope
``l (sin phi_st - sin phi_sw)``. A step is integrated in two stages: until the legs cross
(``sin phi_st - sin phi_sw`` rising through 0; the swing foot passes the stance foot, scuffing
ignored), then until heel strike ``phi_st + phi_sw = 0`` (rising through 0: the foot, ahead,
moving down into the slope).

The impact is plastic: with floating-base coordinates ``qf = (x_hip, y_hip, th_st, th_sw)``,
mass matrix ``Mf`` and the swing foot's Jacobian ``J = d(swing foot)/dqf``, the velocities just
after it solve one linear system::

    Mf (qfd+ - qfd-) = J^T Lambda,        J qfd+ = 0

(``Lambda`` the impulse on the swing foot); the old stance foot gets no impulse and leaves the
ground. Then the legs swap roles: ``(th_st, th_sw) <- (th_sw, th_st)`` and likewise for the
rates. Checks: the normal impulse pushes (``Lambda . n > 0``), the kinetic energy lost
``1/2 qfd-^T Mf qfd- - 1/2 qfd+^T Mf qfd+ >= 0``, the trailing foot moves away from the slope.

The section is heel strike, just after the impact and the swap: ``phi_st + phi_sw = 0``, state
``(th_st, th_sw, dth_st, dth_sw)``; the period-one gait is a fixed point of the 3-D map of
``(th_st, dth_st, dth_sw)`` (``th_sw = 2 gamma - th_st`` on the section).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

__all__ = [
    "PARAM_NAMES", "STATE_NAMES", "MESSAGES", "RTOL", "ATOL", "params", "mass_matrix",
    "forcing", "rhs", "energy", "floating_mass_matrix", "Impact", "impact", "Step", "step",
    "stride_batch", "section_gap", "section_gap_batch", "on_section", "GaitFixedPoint",
    "fixed_point", "jacobian", "GUESS",
]

#: column order of a parameter row
PARAM_NAMES = ("m", "m_h", "a", "b", "gamma", "g")
STATE_NAMES = ("th_st", "th_sw", "dth_st", "dth_sw")
RTOL, ATOL = 1e-12, 1e-12
MESSAGES = {
    1: "the walker fell (the hip reached the slope's level)",
    2: "no heel strike within the time limit",
    3: "the integrator failed",
    4: "the impulse at heel strike pulls the foot into the slope",
}
#: a guess near the 3-degree period-one gait (after impact and swap)
GUESS = (-0.22, 0.32, 1.1, 0.38)
_T_MAX = 5.0


def params(*, m: float = 5.0, m_h: float = 10.0, a: float = 0.5, b: float = 0.5,
           gamma_deg: float = 3.0, g: float = 9.81) -> np.ndarray:
    """A parameter row in :data:`PARAM_NAMES` order (slope in degrees here, rad in the row)."""
    return np.array([m, m_h, a, b, math.radians(gamma_deg), g], dtype=float)


def _unpack(p):
    m, m_h, a, b, gamma, g = (float(v) for v in p)
    return m, m_h, a, b, a + b, gamma, g


def _jacobians(q, p):
    """Jacobians (2 x 2) of hip, stance mass, swing mass with respect to (th_st, th_sw)."""
    m, m_h, a, b, l, gamma, g = _unpack(p)
    ss, cs = math.sin(q[0]), math.cos(q[0])
    sw, cw = math.sin(q[1]), math.cos(q[1])
    JH = np.array([[l * cs, 0.0], [-l * ss, 0.0]])
    Jst = np.array([[a * cs, 0.0], [-a * ss, 0.0]])
    Jsw = np.array([[l * cs, -b * cw], [-l * ss, b * sw]])
    return JH, Jst, Jsw


def mass_matrix(q, p) -> np.ndarray:
    """``M(q) = sum m_k J_k^T J_k`` (2 x 2) of the pinned walker."""
    m, m_h = float(p[0]), float(p[1])
    JH, Jst, Jsw = _jacobians(q, p)
    return m_h * JH.T @ JH + m * Jst.T @ Jst + m * Jsw.T @ Jsw


def forcing(q, qd, p) -> np.ndarray:
    """``- sum m_k J_k^T (Jdot_k qd) - dV/dq`` (2,)."""
    m, m_h, a, b, l, gamma, g = _unpack(p)
    ss, cs = math.sin(q[0]), math.cos(q[0])
    sw, cw = math.sin(q[1]), math.cos(q[1])
    w1, w2 = qd[0] ** 2, qd[1] ** 2
    JH, Jst, Jsw = _jacobians(q, p)
    # velocity-product accelerations of p = c (sin th, cos th): c (-sin th, -cos th) thd^2
    aH = np.array([-l * ss * w1, -l * cs * w1])
    ast = np.array([-a * ss * w1, -a * cs * w1])
    asw = aH + np.array([b * sw * w2, b * cw * w2])
    dV = np.array([-g * ss * (m_h * l + m * a + m * l), g * m * b * sw])
    return -(m_h * JH.T @ aH + m * Jst.T @ ast + m * Jsw.T @ asw) - dV


def rhs(t, s, p):
    q, qd = s[:2], s[2:]
    qdd = np.linalg.solve(mass_matrix(q, p), forcing(q, qd, p))
    return [qd[0], qd[1], qdd[0], qdd[1]]


def energy(s, p) -> float:
    """Kinetic plus potential energy of the pinned walker (the stance foot at height 0)."""
    m, m_h, a, b, l, gamma, g = _unpack(p)
    q, qd = np.asarray(s[:2], float), np.asarray(s[2:], float)
    T = 0.5 * qd @ mass_matrix(q, p) @ qd
    y_h = l * math.cos(q[0])
    V = g * (m_h * y_h + m * a * math.cos(q[0]) + m * (y_h - b * math.cos(q[1])))
    return float(T + V)


def floating_mass_matrix(qf, p) -> np.ndarray:
    """``Mf`` (4 x 4) in ``(x_hip, y_hip, th_st, th_sw)``, both feet free."""
    m, m_h, a, b, l, gamma, g = _unpack(p)
    JH = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    Mf = m_h * JH.T @ JH
    for k in (2, 3):
        th = qf[k]
        J = np.zeros((2, 4))
        J[0, 0] = J[1, 1] = 1.0
        J[0, k], J[1, k] = -b * math.cos(th), b * math.sin(th)
        Mf += m * J.T @ J
    return Mf


def _foot_jacobian(qf, k, l):
    J = np.zeros((2, 4))
    J[0, 0] = J[1, 1] = 1.0
    J[0, k], J[1, k] = -l * math.cos(qf[k]), l * math.sin(qf[k])
    return J


@dataclass(frozen=True)
class Impact:
    """The plastic impact at heel strike, before the swap of the legs."""

    qfd_minus: np.ndarray      # (4,) floating-base velocities just before
    qfd_plus: np.ndarray       # (4,) just after
    impulse: np.ndarray        # (2,) on the swing foot, world frame
    normal_impulse: float      # along the slope's normal (> 0: pushes)
    tangential_impulse: float  # along the slope (the friction the no-slip landing needs)
    energy_lost: float         # kinetic energy lost (>= 0)
    trailing_normal_speed: float  # the old stance foot's speed away from the slope after it
    state_after: np.ndarray    # (4,) after the swap: (th_st, th_sw, dth_st, dth_sw)


def impact(s, p) -> Impact:
    """The impact law ``Mf (qfd+ - qfd-) = J^T Lambda, J qfd+ = 0`` at a pre-impact state."""
    m, m_h, a, b, l, gamma, g = _unpack(p)
    th_st, th_sw, w_st, w_sw = (float(v) for v in s)
    hip = (l * math.sin(th_st), l * math.cos(th_st))
    qf = np.array([hip[0], hip[1], th_st, th_sw])
    # pinned stance foot: hip velocity = l (cos th_st, -sin th_st) dth_st
    qfd = np.array([l * math.cos(th_st) * w_st, -l * math.sin(th_st) * w_st, w_st, w_sw])
    Mf = floating_mass_matrix(qf, p)
    J = _foot_jacobian(qf, 3, l)
    A = np.zeros((6, 6))
    A[:4, :4], A[:4, 4:], A[4:, :4] = Mf, -J.T, J
    sol = np.linalg.solve(A, np.concatenate([Mf @ qfd, np.zeros(2)]))
    qfd_p, lam = sol[:4], sol[4:]
    n = np.array([math.sin(gamma), math.cos(gamma)])
    t = np.array([math.cos(gamma), -math.sin(gamma)])
    lost = 0.5 * qfd @ Mf @ qfd - 0.5 * qfd_p @ Mf @ qfd_p
    trailing = float(n @ (_foot_jacobian(qf, 2, l) @ qfd_p))
    after = np.array([th_sw, th_st, qfd_p[3], qfd_p[2]])
    return Impact(qfd, qfd_p, lam, float(n @ lam), float(t @ lam), float(lost), trailing, after)


@dataclass(frozen=True)
class Step:
    """One step from heel strike to heel strike (after impact and swap at both ends)."""

    state: np.ndarray          # (4,) after the next impact and swap
    period: float
    status: int
    before_impact: np.ndarray | None = None
    impact: Impact | None = None
    t_cross: float = math.nan  # when the swing foot passed the stance foot


def step(state, p, *, rtol: float = RTOL, atol: float = ATOL) -> Step:
    """Integrate one step from `state` (just after an impact and swap) to the next."""
    gamma = float(p[4])
    s0 = np.asarray(state, dtype=float)

    def fell(t, s, p):
        return math.cos(s[0]) - 0.05
    fell.terminal, fell.direction = True, -1

    def cross(t, s, p):
        return math.sin(s[0] - gamma) - math.sin(s[1] - gamma)
    cross.terminal, cross.direction = True, 1

    def strike(t, s, p):
        return (s[0] - gamma) + (s[1] - gamma)
    strike.terminal, strike.direction = True, 1

    A = solve_ivp(rhs, (0.0, _T_MAX), s0, method="DOP853", args=(p,), events=[cross, fell],
                  rtol=rtol, atol=atol)
    if A.status < 0:
        return Step(A.y[:, -1], math.nan, 3)
    if A.t_events[1].size:
        return Step(A.y_events[1][0], math.nan, 1)
    if not A.t_events[0].size:
        return Step(A.y[:, -1], math.nan, 2)
    t1, s1 = float(A.t_events[0][0]), A.y_events[0][0]
    Bv = solve_ivp(rhs, (0.0, _T_MAX), s1, method="DOP853", args=(p,), events=[strike, fell],
                   rtol=rtol, atol=atol)
    if Bv.status < 0:
        return Step(Bv.y[:, -1], math.nan, 3, t_cross=t1)
    if Bv.t_events[1].size:
        return Step(Bv.y_events[1][0], math.nan, 1, t_cross=t1)
    if not Bv.t_events[0].size:
        return Step(Bv.y[:, -1], math.nan, 2, t_cross=t1)
    t2, s2 = float(Bv.t_events[0][0]), Bv.y_events[0][0].copy()
    s2[1] = 2.0 * gamma - s2[0]  # on the strike surface exactly
    imp = impact(s2, p)
    if imp.normal_impulse <= 0.0:
        return Step(imp.state_after, math.nan, 4, s2, imp, t1)
    return Step(imp.state_after, t1 + t2, 0, s2, imp, t1)


def stride_batch(X, P, *, rtol: float = RTOL, atol: float = ATOL):
    """:func:`step` row by row: ``(X (B, 4), P (B, 6)) -> (X_next, period, status)``."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    P = np.atleast_2d(np.asarray(P, dtype=float))
    if P.shape[0] == 1 and X.shape[0] > 1:
        P = np.repeat(P, X.shape[0], axis=0)
    out = np.full_like(X, np.nan)
    per = np.full(X.shape[0], np.nan)
    st = np.zeros(X.shape[0], dtype=np.int64)
    for i in range(X.shape[0]):
        r = step(X[i], P[i], rtol=rtol, atol=atol)
        out[i], per[i], st[i] = r.state, r.period, r.status
    return out, per, st


def section_gap(s, p) -> float:
    """``phi_st + phi_sw``: zero on the heel-strike section."""
    return float(s[0] + s[1] - 2.0 * float(p[4]))


def section_gap_batch(X, P):
    """:func:`section_gap` of every row: ``(B, 4), (B, 6) -> (B,)``."""
    X, P = np.atleast_2d(X), np.atleast_2d(P)
    return X[:, 0] + X[:, 1] - 2.0 * P[:, 4]


def on_section(z, p) -> np.ndarray:
    """The full state on the section from ``z = (th_st, dth_st, dth_sw)``."""
    return np.array([z[0], 2.0 * float(p[4]) - z[0], z[1], z[2]])


def _map3(z, p):
    r = step(on_section(z, p), p)
    if r.status != 0:
        return np.full(3, np.nan), r
    return r.state[[0, 2, 3]], r


def jacobian(z, p, *, h: float = 1e-4) -> np.ndarray:
    """The 3 x 3 Jacobian of the reduced map by Richardson-extrapolated central differences."""
    z = np.asarray(z, dtype=float)

    def d(hh):
        J = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = hh
            J[:, j] = (_map3(z + e, p)[0] - _map3(z - e, p)[0]) / (2.0 * hh)
        return J
    return (4.0 * d(h / 2.0) - d(h)) / 3.0


@dataclass(frozen=True)
class GaitFixedPoint:
    """The period-one gait: the state after impact and swap, its period and multipliers."""

    state: np.ndarray          # (4,)
    period: float
    multipliers: np.ndarray    # (3,) complex, largest modulus first
    jacobian: np.ndarray       # (3, 3)
    impact: Impact
    step_length: float         # 2 l sin(phi) along the slope
    residual: float


def fixed_point(p, guess=GUESS, *, xtol: float = 1e-13) -> GaitFixedPoint:
    """The period-one gait by ``scipy.optimize.root`` (hybr) on the reduced map."""
    z0 = np.asarray(guess, dtype=float)[[0, 2, 3]]
    sol = root(lambda z: _map3(z, p)[0] - z, z0, method="hybr", options={"xtol": xtol})
    z = sol.x
    zn, r = _map3(z, p)
    if r.status != 0 or not np.all(np.isfinite(zn)):
        raise ValueError(f"no period-one gait from {guess}: {sol.message}")
    J = jacobian(z, p)
    mu = np.linalg.eigvals(J)
    mu = mu[np.lexsort((-mu.real, -np.abs(mu)))]
    l = float(p[2] + p[3])
    phi = z[0] - float(p[4])
    return GaitFixedPoint(on_section(z, p), r.period, mu, J, r.impact,
                          2.0 * l * abs(math.sin(phi)), float(np.max(np.abs(zn - z))))
