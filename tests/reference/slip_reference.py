"""The spring-mass runner (SLIP) by scipy's solve_ivp with events: an independent reference.

Imports nothing of the project. A point mass m on a massless spring leg (rest length l0,
stiffness k), g down, the angle of attack alpha measured from the horizontal with the foot
ahead of the body in +x:

- flight: x'' = 0, y'' = -g, until y = l0 sin(alpha) falling (touchdown); the foot lands at
  x + l0 cos(alpha), y = 0;
- stance: m r'' = k (l0 - |r|) r / |r| - m g e_y with r = body - foot, until |r| = l0
  lengthening (lift-off);
- flight again until vy = 0 falling (apex).

:func:`apex_map` takes an apex state (x, y, vx) to the next apex; each phase is integrated by
``solve_ivp(method="DOP853", rtol=1e-12, atol=1e-12)`` with its event located by scipy.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

RTOL = ATOL = 1e-12


def _flight_to(y_stop, direction, state, g):
    x, y, vx, vy = state

    def rhs(t, s):
        return [s[2], s[3], 0.0, -g]

    def ev(t, s):
        return s[1] - y_stop

    ev.terminal, ev.direction = True, direction
    if direction == 0:  # apex: vy = 0 falling
        def ev(t, s):  # noqa: F811 - the apex event replaces the height event
            return s[3]
        ev.terminal, ev.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 50.0), state, method="DOP853", rtol=RTOL, atol=ATOL, events=ev)
    if not sol.t_events[0].size:
        return None, None
    return float(sol.t_events[0][0]), np.array(sol.y_events[0][0])


def _stance(state, foot, m, k, l0, g):
    def rhs(t, s):
        dx, dy = s[0] - foot, s[1]
        r = math.hypot(dx, dy)
        f = k * (l0 - r) / r
        return [s[2], s[3], f * dx / m, f * dy / m - g]

    def liftoff(t, s):
        return math.hypot(s[0] - foot, s[1]) - l0

    liftoff.terminal, liftoff.direction = True, 1

    def fall(t, s):
        return s[1]

    fall.terminal, fall.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 10.0), state, method="DOP853", rtol=RTOL, atol=ATOL,
                    events=[liftoff, fall])
    if not sol.t_events[0].size:
        return None, None
    return float(sol.t_events[0][0]), np.array(sol.y_events[0][0])


def apex_map(x, y, vx, *, m=80.0, k=20000.0, l0=1.0, g=9.81, alpha=1.19):
    """The next apex ``(t, x, y, vx)`` from the apex ``(x, y, vx)`` (vy = 0); None on a fall."""
    s = np.array([x, y, vx, 0.0])
    t1, s = _flight_to(l0 * math.sin(alpha), -1, s, g)
    if s is None:
        return None
    foot = s[0] + l0 * math.cos(alpha)
    t2, s = _stance(s, foot, m, k, l0, g)
    if s is None:
        return None
    t3, s = _flight_to(None, 0, s, g)
    if s is None:
        return None
    return t1 + t2 + t3, s[0], s[1], s[2]


def energy(y, vx, vy=0.0, *, m=80.0, g=9.81):
    return m * g * y + 0.5 * m * (vx * vx + vy * vy)
