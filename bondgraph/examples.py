"""Small example bond graphs with textbook equations (used by the CLI and the tests).

Each builder returns a :class:`~bondgraph.graph.BondGraph`; parameters carry defaults.
"""

from __future__ import annotations

from .elements import MTF, C, I, One, R, Se, Zero
from .graph import BondGraph

__all__ = ["msd", "rlc", "pendulum", "two_masses", "r_loop"]


def msd() -> BondGraph:
    """Mass-spring-damper driven by a force: ``m v' = F - k q - b v``, ``q' = v``."""
    g = BondGraph("msd", doc="mass-spring-damper: m v' = F - k q - b v, q' = v")
    g.param("F", 1.0, doc="applied force", unit="N")
    g.param("m", 1.0, doc="mass", unit="kg")
    g.param("k", 4.0, doc="spring stiffness", unit="N/m")
    g.param("b", 0.4, doc="damping", unit="N s/m")
    g.add(Se("force", "F"), One("v"), I("mass", "m"), C("spring", stiffness="k"), R("damper", "b"))
    for el in ("mass", "spring", "damper"):
        g.bond("v", el)
    g.bond("force", "v")
    return g


def rlc() -> BondGraph:
    """Series RLC driven by a voltage: ``L i' = V - R i - q / C``, ``q' = i``."""
    g = BondGraph("rlc", doc="series RLC circuit: L i' = V - R i - q/C, q' = i")
    g.param("V", 1.0, doc="source voltage", unit="V")
    g.param("L", 1.0, doc="inductance", unit="H")
    g.param("C", 0.25, doc="capacitance", unit="F")
    g.param("R", 0.5, doc="resistance", unit="Ohm")
    g.add(Se("source", "V"), One("loop"), I("inductor", "L"), C("capacitor", compliance="C"),
          R("resistor", "R"))
    g.bond("source", "loop")
    for el in ("inductor", "capacitor", "resistor"):
        g.bond("loop", el)
    return g


def pendulum() -> BondGraph:
    """A point-mass pendulum built from MTFs on its integrated angle.

    The rod's angular velocity ``omega`` (a 1-junction with the rod's own
    rotational inertia ``J``, default 0: massless) is integrated to the angle
    ``theta`` (from the world x axis; hanging at rest is ``-pi/2``). Two MTFs with
    moduli ``-l sin(theta)`` and ``l cos(theta)`` give the bob's velocity, where
    the bob's mass sits in derivative causality with gravity::

        (J + m l^2) omega' = -m g l cos(theta),   theta' = omega
    """
    g = BondGraph("pendulum", doc="pendulum: (J + m l^2) w' = -m g l cos(theta), theta' = w")
    g.param("m", 1.0, doc="bob mass", unit="kg")
    g.param("l", 1.0, doc="rod length", unit="m")
    g.param("g", 9.81, doc="gravity", unit="m/s^2")
    g.param("J", 0.0, doc="rotational inertia of the rod about the pivot", unit="kg m^2")
    g.add(One("w"), I("rod", "J", state="omega", prefer="state"))
    g.bond("w", "rod")
    g.displacement("theta", of="w", doc="rod angle from the world x axis")
    g.add(MTF("arm_x", "-l*sin(theta)"), MTF("arm_y", "l*cos(theta)"), One("vx"), One("vy"),
          I("bob_x", "m"), I("bob_y", "m"), Se("gravity", "-m*g"))
    g.bond("w", "arm_x")
    g.bond("arm_x", "vx")
    g.bond("w", "arm_y")
    g.bond("arm_y", "vy")
    g.bond("vx", "bob_x")
    g.bond("vy", "bob_y")
    g.bond("gravity", "vy")
    return g


def two_masses() -> BondGraph:
    """Two inertias on one 1-junction (derivative causality): ``(m1 + m2) v' = F``."""
    g = BondGraph("two-masses", doc="two rigidly joined masses: (m1 + m2) v' = F")
    g.param("F", 1.0, doc="applied force", unit="N")
    g.param("m1", 1.0, doc="first mass", unit="kg")
    g.param("m2", 0.5, doc="second mass (dependent)", unit="kg")
    g.add(Se("force", "F"), One("v"), I("mass1", "m1"), I("mass2", "m2"))
    g.bond("force", "v")
    g.bond("v", "mass1")
    g.bond("v", "mass2")
    return g


def r_loop() -> BondGraph:
    """``Se -> 1{R1} -> 0{R2} -> 1{R3, C}``: an algebraic loop among the resistors.

    ``q' = (F r2/(r1+r2) - q/c) / (r3 + r1 r2/(r1+r2))``.
    """
    g = BondGraph("r-loop", doc="resistor network with an algebraic loop")
    g.params({"F": 1.0, "r1": 1.0, "r2": 2.0, "r3": 0.5, "c": 0.1})
    g.add(Se("source", "F"), One("j1"), R("R1", "r1"), Zero("j0"), R("R2", "r2"), One("j2"),
          R("R3", "r3"), C("cap", compliance="c"))
    g.bond("source", "j1")
    g.bond("j1", "R1")
    g.bond("j1", "j0")
    g.bond("j0", "R2")
    g.bond("j0", "j2")
    g.bond("j2", "R3")
    g.bond("j2", "cap")
    return g
