"""Hybrid test models written out by hand (DerivedSystem + Hybrid), with their references.

- :func:`bouncer`: a point mass on a compliant unilateral contact (Kelvin-Voigt, the force
  ``k d + c d'`` of the penetration ``d = -y``, clipped at zero by ending contact when the
  force reaches zero). Closed form in :func:`bounce_closed_form`.
- :func:`slip`: the spring-mass runner (SLIP): flight ballistic with the leg held at the angle
  of attack ``alpha``; touchdown at ``body_y = l0 sin(alpha)`` falling, the foot anchored
  where it touched (a reset of ``foot_x``); lift-off when the leg is back at ``l0``
  lengthening. Reference: tests/reference/slip_reference.py (scipy).
- :func:`rod`: a planar rod whose lower end strikes the ground and sticks (a plastic
  impact, solved by a linear-solve reset). Closed form in :func:`rod_closed_form`.
"""

from __future__ import annotations

import math

import sympy as sp

from bondgraph.model import Guard, Hybrid, LinearReset, Mode
from tests.codegen.systems import make_system


def bouncer():
    y, v = sp.symbols("y v")
    m, g, k, c, contact = sp.symbols("m g k c contact")
    d, dd = -y, -v
    force = contact * (k * d + c * dd)
    system = make_system("bouncer", (y, v), (m, g, k, c, contact),
                         {"m": 1.0, "g": 9.81, "k": 1.0e4, "c": 20.0, "contact": 0.0},
                         [[1, 0], [0, m]], [v, -m * g + force],
                         outputs={"force": k * d + c * dd})
    events = {"touch": {"expr": "y", "terminal": False, "direction": -1},
              "release": {"expr": "k*(-y) + c*(-v)", "terminal": False, "direction": -1},
              "apex": {"expr": "v", "terminal": False, "direction": -1}}
    hybrid = Hybrid("bounce", modes=(
        Mode("flight", params={"contact": 0.0}, events={"apex": {}}),
        Mode("contact", params={"contact": 1.0})),
        transitions=(Guard("flight", "touch", "contact"), Guard("contact", "release", "flight")),
        section="apex", t_max=5.0)
    return system, events, hybrid


def bounce_closed_form(m, g, k, c, h0, n_bounces):
    """Apex heights, contact durations and restitutions of the bouncer from rest at h0.

    In contact, ``m d'' + c d' + k d = m g`` from ``d = 0, d' = v0``; contact ends at the
    first root of ``k d + c d' = 0`` (found by bisection on the closed form), where the mass
    leaves at ``y = -d``, ``v = -d'``, and rises ballistically.
    """
    wn = math.sqrt(k / m)
    z = c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - z * z)
    s = z * wn
    out = []
    y, v = h0, 0.0
    for _ in range(n_bounces):
        v0 = math.sqrt(v * v + 2 * g * y)  # speed at y = 0, falling
        A = -m * g / k
        B = (v0 + s * A) / wd

        def dfun(t, A=A, B=B):
            e = math.exp(-s * t)
            d = m * g / k + e * (A * math.cos(wd * t) + B * math.sin(wd * t))
            dd = e * ((-s * A + wd * B) * math.cos(wd * t) + (-s * B - wd * A) * math.sin(wd * t))
            return d, dd

        def force(t):
            d, dd = dfun(t)
            return k * d + c * dd

        lo, hi = 1e-9, math.pi / wd * 1.5
        # the force starts at c v0 > 0; it crosses zero before the velocity would return
        t = lo
        step = (hi - lo) / 2000
        while force(t + step) > 0:
            t += step
        a, b = t, t + step
        for _ in range(200):
            mid = 0.5 * (a + b)
            if force(mid) > 0:
                a = mid
            else:
                b = mid
        tc = 0.5 * (a + b)
        d, dd = dfun(tc)
        y, v = -d, -dd
        apex = y + v * v / (2 * g)
        out.append({"v_in": v0, "contact_time": tc, "v_out": v, "e": v / v0, "apex": apex,
                    "y_release": y})
        y, v = apex, 0.0
    return out


def slip():
    x, y, vx, vy = sp.symbols("body_x body_y body_vx body_vy")
    m, g, k, l0, alpha, foot_x, stance = sp.symbols("m g k l0 alpha foot_x stance")
    dx, dy = x - foot_x, y
    leg = sp.sqrt(dx**2 + dy**2)
    f = stance * k * (l0 - leg) / leg
    energy = m * g * y + m * (vx**2 + vy**2) / 2 + stance * k * (l0 - leg) ** 2 / 2
    system = make_system(
        "slip", (x, y, vx, vy), (m, g, k, l0, alpha, foot_x, stance),
        {"m": 80.0, "g": 9.81, "k": 20000.0, "l0": 1.0, "alpha": 1.2, "foot_x": 0.0,
         "stance": 0.0},
        sp.diag(1, 1, m, m), [vx, vy, f * dx, f * dy - m * g],
        outputs={"energy": energy, "leg": leg})
    events = {"touchdown": {"expr": "body_y - l0*sin(alpha)", "terminal": False, "direction": -1},
              "liftoff": {"expr": "leg - l0", "terminal": False, "direction": 1},
              "apex": {"expr": "body_vy", "terminal": False, "direction": -1},
              "fall": {"expr": "body_y", "terminal": True, "direction": -1}}
    hybrid = Hybrid("run", modes=(
        Mode("flight", params={"stance": 0.0}, events={"apex": {}, "fall": {}}),
        Mode("stance", params={"stance": 1.0}, events={"fall": {}})),
        transitions=(
            Guard("flight", "touchdown", "stance", reset={"foot_x": "body_x + l0*cos(alpha)"},
                  name="touchdown"),
            Guard("stance", "liftoff", "flight", name="liftoff")),
        section="apex", t_max=200.0)
    return system, events, hybrid


def rod():
    x, y, th, vx, vy, w = sp.symbols("x y th vx vy w")
    m, L, g = sp.symbols("m L g")
    J = m * L**2 / 12
    system = make_system("rod", (x, y, th, vx, vy, w), (m, L, g),
                         {"m": 2.0, "L": 1.0, "g": 9.81},
                         sp.diag(1, 1, 1, m, m, J), [vx, vy, w, 0, -m * g, 0])
    events = {"strike": {"expr": "y - L/2*sin(th)", "terminal": False, "direction": -1}}
    # end P = G - (L/2)(cos th, sin th); its velocity v + w (L/2)(sin th, -cos th):
    # M (v+ - v-) = J^T Lambda, J v+ = 0 with J = [[1, 0, L/2 sin th], [0, 1, -L/2 cos th]]
    s, c = "L/2*sin(th)", "L/2*cos(th)"
    A = (("m", "0", "0", "-1", "0"),
         ("0", "m", "0", "0", "-1"),
         ("0", "0", "m*L**2/12", f"-({s})", f"{c}"),
         ("1", "0", s, "0", "0"),
         ("0", "1", f"-({c})", "0", "0"))
    b = ("m*vx", "m*vy", "m*L**2/12*w", "0", "0")
    impact = LinearReset(unknowns=("vx", "vy", "w", "Lx", "Ly"), A=A, b=b, nonnegative=("Ly",))
    hybrid = Hybrid("strike", modes=(Mode("free"), Mode("stuck", final=True)),
                    transitions=(Guard("free", "strike", "stuck", solve=impact, name="impact"),),
                    t_max=1.0)
    return system, events, hybrid


def rod_closed_form(m, L, th, vx, vy, w):
    """Velocities after the end sticks: angular momentum about the contact point is kept.

    ``H_P = m (r x v) + J w`` with ``r = G - P = (L/2)(cos th, sin th)``; after the impact the
    rod turns about P: ``w+ = H_P / (J + m L^2/4)``, ``v+ = w+ x r``.
    """
    J = m * L * L / 12
    rx, ry = L / 2 * math.cos(th), L / 2 * math.sin(th)
    H = m * (rx * vy - ry * vx) + J * w
    wp = H / (J + m * L * L / 4)
    vxp, vyp = -wp * ry, wp * rx
    # impulse: m (v+ - v-)
    return vxp, vyp, wp, m * (vxp - vx), m * (vyp - vy)
