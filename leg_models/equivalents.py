"""The simple mechanisms the simplification leaves (the paper's section 4).

Swing: a double pendulum hanging from the robot body (a free point mass in
projectile motion), driven at the hip by the (replayed) hip torque. Link 1 is
the thigh (``m1`` at ``c1`` from the hip, ``J1`` about its centre); link 2 hangs
from the knee (``m2`` at ``c2`` from the knee along the link, ``J2``). From the
leg at simplification level 4 (``m1, I1, I2, m3`` kept): ``m2 = m3`` lumped at
O2 (``c2 = a4``), ``J2 = I2``; at level 5 (``m2`` kept): a massless first link
(``m1 = 0``, ``J1 = I1``), ``m2 = m2`` at ``c2 = a4/2``.

States: ``link1_omega, link2_omega, robot_vx, robot_vy, link1_theta,
link2_theta, hip_x, hip_y``; hip angle ``th1 = link1_theta``, knee angle
``th2 = link2_theta - link1_theta``.
"""

from __future__ import annotations

import math

from bondgraph import BondGraph
from bondgraph.errors import ModelError

from .rigid_body import hip_motor, planar_body, point_mass, revolute

__all__ = ["floating_double_pendulum", "dp_params_from_leg", "dp_params_from_kept", "dp_hip_inertia"]


def floating_double_pendulum(name: str = "floating-double-pendulum") -> BondGraph:
    """A double pendulum on a free point mass, with a hip torque ``u_scale * u_hip`` (see module doc)."""
    g = BondGraph(name, doc="double pendulum hanging from a free robot body")
    for k, v, unit in (
        ("l1", 0.45, "m"), ("c1", 0.225, "m"), ("m1", 0.5, "kg"), ("J1", 0.5 * 0.45**2 / 12, "kg m^2"),
        ("c2", 0.56, "m"), ("m2", 0.5, "kg"), ("J2", 0.5 * 0.56**2 / 12, "kg m^2"),
        ("mrobot", 10.0, "kg"), ("g", 9.81, "m/s^2"),
        ("J_hip", 0.0, "kg m^2"), ("kp", 0.0, "1/s^2"), ("kd", 0.0, "1/s"), ("th_td", -math.pi / 4, "rad"),
        ("u_scale", 1.0, ""),
    ):
        g.param(k, v, unit=unit)
    g.input("u_hip", doc="open-loop hip torque (N m)")
    link1 = planar_body({"O0": ("-c", 0), "O1": ("l - c", 0)}, geometry={"l": 0.45, "c": 0.225},
                        rotation="state", translation="dependent", name="link")
    link2 = planar_body({"O1": ("-c", 0)}, geometry={"c": 0.28}, rotation="state",
                        translation="dependent", name="link")
    g.add_submodel(link1, "link1", params=dict(m="m1", J="J1", g="g", l="l1", c="c1"))
    g.add_submodel(link2, "link2", params=dict(m="m2", J="J2", g="g", c="c2"))
    g.add_submodel(point_mass(translation="state", name="robot"), "robot", params=dict(m="mrobot", g="g"))
    g.bond("robot.x", "link1.O0_x")
    g.bond("robot.y", "link1.O0_y")
    revolute(g, "link1.O1", "link2.O1")
    hip_motor(g, "link1")
    g.displacement("hip_x", of="robot.vx")
    g.displacement("hip_y", of="robot.vy")
    return g


def dp_params_from_leg(lp, level: int) -> dict:
    """Double-pendulum parameters from the leg's elements kept at a simplification level.

    Parameters
    ----------
    lp : LegParameters
    level : {4, 5}
        4: ``{m1, I1, I2, m3}`` kept (both links massive, m3 lumped at O2);
        5: ``{I1, I2, m2}`` kept (a massless first link).

    The leg's own m3 sits at ``x3`` from the toe; only ``x3 = 0.5`` (at O2) is a
    double pendulum exactly, any other offset moves it along the thigh direction.
    """
    base = dict(l1=lp.a1, mrobot=lp.mrobot, g=lp.g, J1=lp.I1, c1=lp.a1 / 2, J2=lp.I2)
    if level == 4:
        base.update(m1=lp.m1, m2=lp.m3, c2=lp.a4)
    elif level == 5:
        base.update(m1=0.0, m2=lp.m2, c2=lp.a4 / 2)
    else:
        raise ModelError(f"`level` must be 4 or 5 (the paper's swing levels), got {level}")
    return base


def dp_hip_inertia(pv: dict, th1: float, th2: float) -> float:
    """The double pendulum's moment of inertia about the hip at ``(th1, th2)``."""
    c2 = (pv["l1"] * math.cos(th1) + pv["c2"] * math.cos(th1 + th2),
          pv["l1"] * math.sin(th1) + pv["c2"] * math.sin(th1 + th2))
    return pv["J1"] + pv["m1"] * pv["c1"] ** 2 + pv["J2"] + pv["m2"] * (c2[0] ** 2 + c2[1] ** 2)


def dp_params_from_kept(lp, kept) -> dict:
    """Double-pendulum parameters lumped from whichever leg elements are `kept`.

    Link 1 turns with the thigh: ``m1`` at ``a1/2`` and rotational inertia
    ``I1`` plus the foot's ``I3`` (the parallelogram turns the foot with the
    thigh). Link 2 turns with the tibia: ``m2`` at ``a4/2`` and ``m3`` lumped at O2
    (exact for ``x3 = 0.5``), rotational inertia ``I2`` plus the tendon's ``I4``
    (it turns with the tibia) plus the parallel-axis terms about the lumped
    centre. The tendon's mass ``m4`` rides on the four-bar and has no place in a
    double pendulum: it is left out (reported by the caller).
    """
    kept = set(kept)

    def v(name):
        return getattr(lp, name) if name in kept or name in ("I1", "I2") else 0.0

    m2, m3 = v("m2"), v("m3")
    mass2 = m2 + m3
    c2 = (m2 * lp.a4 / 2 + m3 * lp.a4) / mass2 if mass2 > 0 else lp.a4 / 2
    J2 = v("I2") + v("I4") + m2 * (lp.a4 / 2 - c2) ** 2 + m3 * (lp.a4 - c2) ** 2
    return dict(l1=lp.a1, mrobot=lp.mrobot if "mrobot" in kept else 0.0, g=lp.g, J1=v("I1") + v("I3"),
                c1=lp.a1 / 2, m1=v("m1"), m2=mass2, c2=c2, J2=J2)
