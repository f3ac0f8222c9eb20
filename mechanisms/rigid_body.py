"""The planar rigid-body module of Ragusila & Emami (2014), Fig. 1, and joints.

A body of mass ``m`` and rotational inertia ``J`` (about its centre of mass)
with named attachment points at local coordinates ``r_P = (rx, ry)`` from the
centre of mass (body frame: x along the link). The blocks of Fig. 1:

=====  ===================================================================
block  here
=====  ===================================================================
A      ``I "J"`` on the 1-junction ``w`` (angular velocity ``omega``);
       ``theta`` = integral of ``omega`` (the body angle, from world x).
B      moment-arm transformers ``TF "<P>_Bx"`` (modulus ``-ry``) and
       ``TF "<P>_By"`` (modulus ``rx``): the local velocity of ``P``
       relative to the centre, ``omega x r_P = (-ry omega, rx omega)``,
       on the 1-junctions ``<P>_ux``, ``<P>_uy``.
C, D   the ports ``<P>_x``, ``<P>_y``: 1-junctions whose common flow is the
       world velocity of ``P``. A flow source there (C) imposes a velocity
       (a pin), an effort source (D) applies a force; a bond to another
       body's port is a revolute joint (shared point velocity).
E      the coordinate transformation from the body frame to the world
       frame: four ``MTF`` with moduli ``cos(theta)``, ``sin(theta)``,
       ``-sin(theta)``, ``cos(theta)`` from ``<P>_ux``, ``<P>_uy`` into the
       world sums ``<P>_sx``, ``<P>_sy`` (0-junctions).
F      the translational inertias ``I "mx"``, ``I "my"`` on the world
       velocity 1-junctions ``vx``, ``vy`` of the centre of mass, and
       gravity ``Se "gravity" = -m g`` on ``vy``.
=====  ===================================================================

The world velocity of ``P`` is then ``v_P = v_c + R(theta) (omega x r_P)``:
``<P>_sx`` sums ``vx`` and the rotated arm velocity. Because every transformer
runs from the angular velocity towards the points, a body pinned at a point
gets its centre velocity from a plain sum (no division) and its translational
inertias take derivative causality.

Arm components that are exactly zero are left out (no zero-modulus TF).
Orientation of power: from the body out through its ports.
"""

from __future__ import annotations

import sympy as sp

from bondgraph import MTF, TF, BondGraph, I, One, Se, Sf, Zero
from bondgraph.errors import ModelError

__all__ = ["planar_body", "point_mass", "revolute", "pin_to_ground", "joint_torque"]


def _is_zero(v) -> bool:
    """Whether an arm component is exactly zero (a number, or a string that is a zero literal)."""
    if isinstance(v, str):
        try:
            return float(v) == 0.0
        except ValueError:
            return False  # an expression: kept (it is parsed safely when the graph is frozen)
    if isinstance(v, sp.Basic):
        return v == 0
    return isinstance(v, (int, float)) and v == 0


def planar_body(
    points: dict,
    *,
    geometry: dict | None = None,
    rotation: str | None = "state",
    translation: str | None = "dependent",
    gravity: bool = True,
    mass: bool = True,
    inertia: bool = True,
    name: str = "planar_body",
) -> BondGraph:
    """A planar rigid body as a submodel (blocks A-F of Fig. 1).

    Parameters
    ----------
    points : dict of str -> (rx, ry)
        Attachment points in the body frame relative to the centre of mass;
        numbers or expressions of the `geometry` parameters. Each point ``P``
        gives the ports ``P_x`` and ``P_y`` (world-frame velocity components).
    geometry : dict of str -> float, optional
        Geometry parameters (e.g. ``{"l": 0.45}``) the point coordinates use.
    rotation, translation : {"state", "dependent", None}
        Causality preference of the rotational inertia and of the two
        translational inertias; `translation` may also be a pair
        ``(x preference, y preference)``.
    gravity : bool
        Add the weight ``-m g`` on the vertical velocity junction.
    mass, inertia : bool
        Leave out the translational inertias and the weight (``mass=False``) or
        the rotational inertia (``inertia=False``): the body rebuilt without
        them, to compare with setting ``m`` or ``J`` to 0 at run time.

    Returns
    -------
    BondGraph
        Parameters ``m``, ``J``, ``g`` and the geometry; states named
        ``omega`` (if a state), ``vx``, ``vy`` (if states) and ``theta``.

    Examples
    --------
    >>> link = planar_body({"O": ("-l/2", 0), "E": ("l/2", 0)}, geometry={"l": 1.0})
    >>> sorted(link._ports)
    ['E_x', 'E_y', 'O_x', 'O_y']
    """
    if not points:
        raise ModelError(f"planar_body {name!r}: give at least one attachment point")
    g = BondGraph(name, doc="planar rigid body (Ragusila & Emami 2014, Fig. 1)")
    g.param("m", 1.0, doc="mass", unit="kg")
    g.param("J", 0.1, doc="rotational inertia about the centre of mass", unit="kg m^2")
    g.param("g", 9.81, doc="gravity", unit="m/s^2")
    for k, v in (geometry or {}).items():
        g.param(k, v, doc="geometry", unit="m")
    # F: translation in the world frame
    tx, ty = _pair(translation)
    g.add(One("vx"), One("vy"))
    if mass:
        g.add(I("mx", "m", state="vx", prefer=tx), I("my", "m", state="vy", prefer=ty))
        g.bond("vx", "mx")
        g.bond("vy", "my")
        if gravity:
            g.add(Se("gravity", "-m*g"))
            g.bond("gravity", "vy")
    # A: rotation
    g.add(One("w"))
    if inertia:
        g.add(I("J", "J", state="omega", prefer=rotation))
        g.bond("w", "J")
    g.displacement("theta", of="w", doc="body angle from the world x axis")
    for P, (rx, ry) in points.items():
        if not isinstance(P, str) or not P.isidentifier():
            raise ModelError(f"planar_body {name!r}: point name {P!r} must be an identifier")
        g.add(Zero(f"{P}_sx"), Zero(f"{P}_sy"), One(f"{P}_x"), One(f"{P}_y"))
        g.bond("vx", f"{P}_sx")
        g.bond("vy", f"{P}_sy")
        # B: moment arms (body frame), then E: rotation to the world frame
        if not _is_zero(ry):
            g.add(TF(f"{P}_Bx", f"-({ry})"), One(f"{P}_ux"),
                  MTF(f"{P}_Exx", "cos(theta)"), MTF(f"{P}_Exy", "sin(theta)"))
            g.bond("w", f"{P}_Bx")
            g.bond(f"{P}_Bx", f"{P}_ux")
            g.bond(f"{P}_ux", f"{P}_Exx")
            g.bond(f"{P}_Exx", f"{P}_sx")
            g.bond(f"{P}_ux", f"{P}_Exy")
            g.bond(f"{P}_Exy", f"{P}_sy")
        if not _is_zero(rx):
            g.add(TF(f"{P}_By", f"{rx}"), One(f"{P}_uy"),
                  MTF(f"{P}_Eyx", "-sin(theta)"), MTF(f"{P}_Eyy", "cos(theta)"))
            g.bond("w", f"{P}_By")
            g.bond(f"{P}_By", f"{P}_uy")
            g.bond(f"{P}_uy", f"{P}_Eyx")
            g.bond(f"{P}_Eyx", f"{P}_sx")
            g.bond(f"{P}_uy", f"{P}_Eyy")
            g.bond(f"{P}_Eyy", f"{P}_sy")
        # C/D: the ports (world velocity of P)
        g.bond(f"{P}_sx", f"{P}_x")
        g.bond(f"{P}_sy", f"{P}_y")
        g.port(f"{P}_x", f"{P}_x", doc=f"world x velocity of {P}")
        g.port(f"{P}_y", f"{P}_y", doc=f"world y velocity of {P}")
    g.port("omega", "w", optional=True, doc="angular velocity (for joint torques)")
    return g


def _pair(pref):
    """A causality preference for both translational inertias, or an ``(x, y)`` pair."""
    if isinstance(pref, (tuple, list)):
        if len(pref) != 2:
            raise ModelError(f"translation preference {pref!r}: give one preference or an (x, y) pair")
        return pref[0], pref[1]
    return pref, pref


def point_mass(*, translation: str | None = "state", gravity: bool = True, name: str = "point_mass") -> BondGraph:
    """A translating point mass (block F alone), e.g. the robot body with its pitch held fixed.

    Ports ``x`` and ``y``: the world velocity of the mass. Parameters ``m``, ``g``.
    `translation` is a causality preference, or an ``(x, y)`` pair of them.
    """
    g = BondGraph(name, doc="translating point mass (block F)")
    g.param("m", 1.0, doc="mass", unit="kg")
    g.param("g", 9.81, doc="gravity", unit="m/s^2")
    tx, ty = _pair(translation)
    g.add(One("vx"), One("vy"), I("mx", "m", state="vx", prefer=tx),
          I("my", "m", state="vy", prefer=ty))
    g.bond("vx", "mx")
    g.bond("vy", "my")
    if gravity:
        g.add(Se("gravity", "-m*g"))
        g.bond("gravity", "vy")
    g.port("x", "vx", doc="world x velocity")
    g.port("y", "vy", doc="world y velocity")
    return g


def revolute(g: BondGraph, a: str, b: str) -> None:
    """A revolute joint: point port ``a`` (e.g. ``"crank.B"``) shares its velocity with ``b``."""
    g.bond(f"{a}_x", f"{b}_x")
    g.bond(f"{a}_y", f"{b}_y")


def pin_to_ground(g: BondGraph, point: str, name: str) -> None:
    """Pin a point port to the ground: zero-velocity flow sources on both components."""
    g.add(Sf(f"{name}_x", 0), Sf(f"{name}_y", 0))
    g.bond(f"{name}_x", f"{point}_x")
    g.bond(f"{name}_y", f"{point}_y")


def joint_torque(g: BondGraph, parent: str, child: str, name: str, elements=()) -> str:
    """A 1-junction carrying the relative angular velocity ``omega_child - omega_parent``.

    `parent` and `child` are rotational ports (``"crank.omega"``). The given
    one-port elements (springs, dampers, torque sources) are bonded to it, so a
    C with stiffness ``k`` there is a torsional spring on the joint angle.
    Returns the name of the relative-velocity junction.
    """
    g.add(Zero(f"{name}_split"), One(f"{name}_rel"))
    g.bond(child, f"{name}_split")   # in:  omega_child
    g.bond(f"{name}_split", parent)  # out: omega_parent
    g.bond(f"{name}_split", f"{name}_rel")  # out: omega_child - omega_parent
    for el in elements:
        g.add(el)
        if el.kind in ("Se", "Sf"):
            g.bond(el.name, f"{name}_rel")
        else:
            g.bond(f"{name}_rel", el.name)
    return f"{name}_rel"
