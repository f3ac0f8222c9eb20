"""The rigid-body modules (:mod:`mechanisms.rigid_body`) and the Linkage Leg's hip motor.

The planar body of Ragusila & Emami (2014), Fig. 1, its joints and ground pins live in the
generic :mod:`mechanisms.rigid_body`; they are named here too, so that
``from leg_models.rigid_body import planar_body`` keeps working. :func:`hip_motor` is the
paper's leg's own: its PD law on the thigh.
"""

from __future__ import annotations

from bondgraph import BondGraph, Se
from mechanisms.rigid_body import joint_torque, pin_to_ground, planar_body, point_mass, revolute

__all__ = ["planar_body", "point_mass", "revolute", "pin_to_ground", "joint_torque", "hip_motor"]


def hip_motor(g: BondGraph, body: str, name: str = "hip_motor") -> None:
    """The hip torque on `body` (the robot body's pitch is held fixed, so the reaction does no work).

    ``tau = J_hip (kp (th_td - theta) - kd omega) + u_scale u_hip`` with the body's angle
    ``theta`` and rate ``omega``; the parameters ``J_hip, kp, kd, th_td, u_scale`` and the
    input ``u_hip`` must already be declared in `g`.
    """
    th = g.symbol(f"{body}.theta")
    w = g.flow_of(f"{body}.J")
    P = {k: g.symbol(k) for k in ("J_hip", "kp", "kd", "th_td", "u_scale", "u_hip")}
    g.add(Se(name, P["J_hip"] * (P["kp"] * (P["th_td"] - th) - P["kd"] * w) + P["u_scale"] * P["u_hip"]))
    g.bond(name, f"{body}.omega")
