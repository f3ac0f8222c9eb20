"""Independent reference: a point mass bouncing on a compliant unilateral contact.

This module shares nothing with the project (standard library, numpy and scipy only).

Model
-----
A point mass ``m`` at height ``y`` (velocity ``v``) under gravity ``g`` above a ground at
``y = 0``. In contact the penetration is ``d = -y >= 0`` and the normal force is Kelvin-Voigt,
``F = k d + c d' = -k y - c v``, clipped so that it never pulls. Contact begins when ``y``
falls through 0 and ends when ``F`` falls to zero (not when ``d`` does: the damper would
otherwise hold the mass down at the end); after release the mass is in flight even though
``y < 0`` for a moment.

Closed form of one contact (underdamped, ``c^2 < 4 k m``), from touchdown with ``v0 < 0``: with
``sigma = c / (2 m)``, ``w0 = sqrt(k / m)``, ``wd = sqrt(w0^2 - sigma^2)`` and ``A = m g / k``::

    y(t) = -A + exp(-sigma t) (A cos(wd t) + B sin(wd t)),      B = (v0 + sigma A) / wd
    v(t) = exp(-sigma t) ((wd B - sigma A) cos(wd t) - (sigma B + wd A) sin(wd t))

The contact ends at the first ``t_c > 0`` with ``k y + c v = 0``; without gravity it is explicit,
``wd t_c = pi - atan2(c wd, k - c sigma)``, and the coefficient of restitution
``e = v(t_c) / |v0| = exp(-sigma t_c) (cos(wd t_c) - (sigma / wd) sin(wd t_c))`` does not depend
on ``v0``. With gravity ``t_c`` is the root of the closed form (``brentq``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = ["Contact", "closed_form", "simulate", "Bounce"]


@dataclass(frozen=True)
class Contact:
    """One contact phase: its duration, the release state, the restitution."""

    duration: float
    y_release: float
    v_release: float
    restitution: float     # v_release / |v0|
    max_penetration: float


def _consts(m, k, c):
    sigma = c / (2.0 * m)
    w0 = math.sqrt(k / m)
    if sigma >= w0:
        raise ValueError("the closed form is for the underdamped contact (c^2 < 4 k m)")
    return sigma, math.sqrt(w0 * w0 - sigma * sigma)


def _yv(t, v0, m, k, c, g):
    sigma, wd = _consts(m, k, c)
    A = m * g / k
    B = (v0 + sigma * A) / wd
    e = math.exp(-sigma * t)
    cs, sn = math.cos(wd * t), math.sin(wd * t)
    y = -A + e * (A * cs + B * sn)
    v = e * ((wd * B - sigma * A) * cs - (sigma * B + wd * A) * sn)
    return y, v


def closed_form(v0: float, m: float, k: float, c: float, g: float = 0.0) -> Contact:
    """The contact from touchdown at speed `v0` (< 0) in closed form."""
    if not v0 < 0:
        raise ValueError("`v0` must be negative (falling onto the ground)")
    sigma, wd = _consts(m, k, c)
    if g == 0.0:
        tc = (math.pi - math.atan2(c * wd, k - c * sigma)) / wd
    else:
        def force(t):
            y, v = _yv(t, v0, m, k, c, g)
            return -k * y - c * v
        ts = np.linspace(1e-9, 2.0 * math.pi / wd, 2001)
        f = np.array([force(t) for t in ts])
        i = int(np.flatnonzero((f[:-1] > 0) & (f[1:] <= 0))[0])
        tc = brentq(force, ts[i], ts[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
    y, v = _yv(tc, v0, m, k, c, g)
    # deepest point: v = 0 inside the contact
    tm = brentq(lambda t: _yv(t, v0, m, k, c, g)[1], 0.0, tc, xtol=1e-15)
    return Contact(tc, y, v, v / abs(v0), -_yv(tm, v0, m, k, c, g)[0])


@dataclass(frozen=True)
class Bounce:
    """A simulated run: the contacts and the apex heights between them."""

    contacts: list
    apexes: list
    min_force: float         # the smallest contact force seen in contact (>= 0)


def simulate(y0: float, m: float, k: float, c: float, g: float, n_contacts: int = 3, *,
             rtol: float = 1e-12, atol: float = 1e-13) -> Bounce:
    """Drop from rest at `y0` > 0 and integrate `n_contacts` contacts with ``solve_ivp`` and events
    (touchdown: ``y`` falling through 0; release: the force ``-k y - c v`` falling through 0;
    deepest point: ``v`` rising through 0). ``min_force`` is the smallest force sampled inside
    the contacts (it must not be negative: the contact never pulls)."""
    def flight(t, s):
        return [s[1], -g]

    def contact(t, s):
        return [s[1], -g + (-k * s[0] - c * s[1]) / m]

    def touchdown(t, s):
        return s[0]
    touchdown.terminal, touchdown.direction = True, -1

    def release(t, s):
        return -k * s[0] - c * s[1]
    release.terminal, release.direction = True, -1

    def apex(t, s):
        return s[1]
    apex.terminal, apex.direction = False, -1

    def bottom(t, s):
        return s[1]
    bottom.terminal, bottom.direction = False, 1

    s = np.array([y0, 0.0])
    contacts, apexes, fmin = [], [], math.inf
    for _ in range(n_contacts):
        fl = solve_ivp(flight, (0.0, 100.0), s, method="DOP853", events=[touchdown, apex],
                       rtol=rtol, atol=atol)
        if fl.t_events[1].size:
            apexes.append(float(fl.y_events[1][-1][0]))
        s = fl.y_events[0][0].copy()
        s[0] = 0.0
        v0 = s[1]
        ct = solve_ivp(contact, (0.0, 100.0), s, method="DOP853", events=[release, bottom],
                       rtol=rtol, atol=atol, dense_output=True)
        tc = float(ct.t_events[0][0])
        tt = np.linspace(0.0, tc, 400)[1:-1]
        yy = ct.sol(tt)
        fmin = min(fmin, float(np.min(-k * yy[0] - c * yy[1])))
        s = ct.y_events[0][0].copy()
        ymin = float(ct.y_events[1][0][0])
        contacts.append(Contact(tc, float(s[0]), float(s[1]), float(s[1]) / abs(v0), -ymin))
    fl = solve_ivp(flight, (0.0, 100.0), s, method="DOP853", events=[apex], rtol=rtol,
                   atol=atol)
    if fl.t_events[0].size:
        apexes.append(float(fl.y_events[0][0][0]))
    return Bounce(contacts, apexes, fmin)
