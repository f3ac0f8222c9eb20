"""The double pendulum built from two planar rigid-body modules.

Two links hang from a fixed pivot in gravity; link 2 is pinned to the end of
link 1. Centres of mass at mid-link, ``J`` about the centre. Parameters and
defaults (the contract of ``bondleg equations --model double-pendulum``)::

    l1 = 0.45, l2 = 0.56, m1 = 0.5, m2 = 0.5, J1 = m1 l1^2/12, J2 = m2 l2^2/12, g = 9.81

States: ``link1_omega, link2_omega`` (absolute angular velocities) and
``link1_theta, link2_theta`` (absolute link angles measured counterclockwise
from the world x axis, from the pivot towards the distal end; hanging at rest
both are ``-pi/2``). The translational inertias are dependent (derivative
causality), exactly as in the Linkage Leg.
"""

from __future__ import annotations

from bondgraph import BondGraph
from mechanisms.rigid_body import pin_to_ground, planar_body, revolute

__all__ = ["double_pendulum"]


def double_pendulum(name: str = "double-pendulum") -> BondGraph:
    """The double pendulum of two planar bodies (see the module docstring)."""
    g = BondGraph(name, doc="double pendulum of two planar rigid bodies")
    g.param("l1", 0.45, doc="length of link 1", unit="m")
    g.param("l2", 0.56, doc="length of link 2", unit="m")
    g.param("m1", 0.5, doc="mass of link 1", unit="kg")
    g.param("m2", 0.5, doc="mass of link 2", unit="kg")
    g.param("J1", "m1*l1**2/12", doc="inertia of link 1 about its centre", unit="kg m^2")
    g.param("J2", "m2*l2**2/12", doc="inertia of link 2 about its centre", unit="kg m^2")
    g.param("g", 9.81, doc="gravity", unit="m/s^2")
    link1 = planar_body({"O": ("-l/2", 0), "E": ("l/2", 0)}, geometry={"l": 1.0}, name="link")
    link2 = planar_body({"O": ("-l/2", 0)}, geometry={"l": 1.0}, name="link")
    g.add_submodel(link1, "link1", params={"m": "m1", "J": "J1", "g": "g", "l": "l1"})
    g.add_submodel(link2, "link2", params={"m": "m2", "J": "J2", "g": "g", "l": "l2"})
    pin_to_ground(g, "link1.O", "pivot")
    revolute(g, "link1.E", "link2.O")
    return g
