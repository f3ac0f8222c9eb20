"""The joint types of a planar mechanism: one class per type, with what the type does.

A :class:`~mechanisms.parts.Joint` names its type (``"revolute"`` or ``"prismatic"``);
:func:`joint_type` gives the :class:`JointType` that knows, for that type,

- its own checks of the two ends (:meth:`JointType.check`);
- how many freedoms it removes (:meth:`JointType.freedoms_removed`, the Grübler count);
- whether it is a tree edge of the kinematic tree or always closes a loop, the rows of the
  loop it closes and their expressions ``Phi(q)`` (:meth:`JointType.loop_rows`,
  :meth:`JointType.constraints`);
- the names it adds to expressions (``<joint>_angle`` and ``<joint>_rate``, or
  ``<joint>_slide``: :meth:`JointType.names`);
- its bonds in the mechanism's bond graph (:meth:`JointType.build`).

The joints of :class:`~mechanisms.kinematics.Kinematics` are dicts (``name``, ``type``,
``a``, ``b``, ``axis``, ``angle``, with ends ``(body, point)``); these methods take them.
"""

from __future__ import annotations

import sympy as sp

from bondgraph import MTF, TF, Sf, Zero
from bondgraph.errors import ModelError

from .rigid_body import joint_torque

__all__ = ["JointType", "Revolute", "Prismatic", "JOINT_TYPES", "joint_type"]


class JointType:
    """What a joint type does (the base class; one subclass per type)."""

    #: the type's name in a model file (``joints[i].type``)
    name = ""
    #: whether springs, dampers and torques act on the joint's angle, and it has an elbow
    #: (an assembly mode ``elbow-up``/``elbow-down``) on a loop
    has_angle = False
    #: whether the joint always closes a loop (else it is a tree edge when it joins two
    #: bodies not yet connected)
    always_closes = False

    def check(self, mech, j, a, b) -> None:
        """Checks of joint `j` (a :class:`~mechanisms.parts.Joint`) with ends `a`, `b`
        (``(body, point)``) that belong to its type; raises a ModelError naming the field."""

    def freedoms_removed(self, kin, kj) -> int:
        """The freedoms the joint removes (``kj``: its kinematics dict)."""
        raise ModelError(f"joint type {self.name!r} does not say what freedoms it removes")

    def loop_rows(self, kin, kj) -> tuple:
        """The names of the rows of the loop the joint closes."""
        raise ModelError(f"joint type {self.name!r} cannot close a loop")

    def constraints(self, kin, kj, rows) -> list:
        """``[(row, expression of the coordinates)]`` of the loop the joint closes."""
        raise ModelError(f"joint type {self.name!r} cannot close a loop")

    def names(self, kin, i, jn, a, b, rot, put, vel) -> None:
        """Add the joint's names to an expression namespace with ``put(name, fn, what)``."""

    def build(self, mech, g, i, j, port, rot) -> None:
        """Add the joint's elements and bonds to the mechanism's bond graph `g`."""
        raise ModelError(f"joint type {self.name!r} cannot be built into a bond graph")

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Revolute(JointType):
    """A revolute joint: the points ``a`` and ``b`` coincide (two constraints)."""

    name = "revolute"
    has_angle = True

    def freedoms_removed(self, kin, kj) -> int:
        return 2

    def loop_rows(self, kin, kj) -> tuple:
        return (f"loop_{kj['name']}_x", f"loop_{kj['name']}_y")

    def constraints(self, kin, kj, rows) -> list:
        x, y = kin.position(kin.point_chain(*kj["a"]).minus(kin.point_chain(*kj["b"])))
        return [(rows[0], x), (rows[1], y)]

    def names(self, kin, i, jn, a, b, rot, put, vel) -> None:
        if not (rot.get(a) or rot.get(b)):
            return
        put(f"{jn}_angle", lambda: kin.angle(b) - kin.angle(a), f"joint {jn!r}'s angle")

        def rate():
            w = sp.S(0)
            if rot.get(b):
                w += vel(f"{b}.w", lambda: kin.angle(b))()
            if rot.get(a):
                w -= vel(f"{a}.w", lambda: kin.angle(a))()
            return w

        put(f"{jn}_rate", rate, f"joint {jn!r}'s rate")

    def build(self, mech, g, i, j, port, rot) -> None:
        """A shared point velocity (two bonds), or a pin to the ground (two zero flows)."""
        jn = mech.joint_names[i]
        a, b = j.a.split(".")[0], j.b.split(".")[0]
        if b == "ground" or a == "ground":
            moving = j.a if b == "ground" else j.b
            for ax in "xy":
                g.add(Sf(f"{jn}_pin_{ax}", 0))
                g.bond(f"{jn}_pin_{ax}", port(moving, ax))
        else:
            for ax in "xy":
                g.bond(port(j.a, ax), port(j.b, ax))


class Prismatic(JointType):
    """A prismatic joint: point ``a`` slides on the line through ``b`` along ``axis`` (in
    ``b``'s frame), the relative angle ``theta_a - theta_b`` held at ``angle``."""

    name = "prismatic"
    always_closes = True

    def check(self, mech, j, a, b) -> None:
        if a[0] == "ground":
            raise mech._err(f"{j.path}.a", "the sliding point `a` of a prismatic joint must "
                            "be on a moving body; put the ground on side `b`")

    @staticmethod
    def turns(kin, kj) -> bool:
        """Whether a side rotates (then the relative angle is a constraint row)."""
        return any(side[0] != "ground" and kin.bodies[side[0]]["rotates"]
                   for side in (kj["a"], kj["b"]))

    def freedoms_removed(self, kin, kj) -> int:
        return 2 if self.turns(kin, kj) else 1

    def loop_rows(self, kin, kj) -> tuple:
        if self.turns(kin, kj):
            return (f"loop_{kj['name']}_n", f"loop_{kj['name']}_angle")
        return (f"loop_{kj['name']}_n",)  # neither side rotates: the angle is held by construction

    def constraints(self, kin, kj, rows) -> list:
        d, n_loc, th_b = kin._prismatic_parts(kj)
        x, y = kin.position(d)
        c, s = sp.cos(th_b), sp.sin(th_b)
        nx, ny = c * n_loc[0] - s * n_loc[1], s * n_loc[0] + c * n_loc[1]
        out = [(rows[0], nx * x + ny * y)]
        if len(rows) == 2:
            out.append((rows[1], kin.angle(kj["a"][0]) - th_b - kj["angle"]))
        return out

    def names(self, kin, i, jn, a, b, rot, put, vel) -> None:
        put(f"{jn}_slide", lambda: kin.slide(kin.joints[i]), f"joint {jn!r}'s slide")

    def build(self, mech, g, i, j, port, rot) -> None:
        """``omega_a = omega_b`` and ``n_b . (v_P - v_Q) - s omega_b = 0`` as bond-graph
        constraints."""
        kin = mech.kinematics
        jn = mech.joint_names[i]
        a, b = j.a.split(".")[0], j.b.split(".")[0]
        kj = kin.joints[i]
        # rotation lock
        if rot.get(a) and (b == "ground" or not rot.get(b)):
            g.add(Sf(f"{jn}_lock", 0))
            g.bond(f"{jn}_lock", f"{a}.omega")
        elif rot.get(a) and rot.get(b):
            joint_torque(g, f"{b}.omega", f"{a}.omega", jn, [Sf(f"{jn}_lock", 0)])
        elif rot.get(b):
            g.add(Sf(f"{jn}_lock", 0))
            g.bond(f"{jn}_lock", f"{b}.omega")
        # the normal velocity
        th_b = kin.angle(b)
        t = kj["axis"]
        n_loc = (-t[1], t[0])
        c_, s_ = sp.cos(th_b), sp.sin(th_b)
        nx = c_ * n_loc[0] - s_ * n_loc[1]
        ny = s_ * n_loc[0] + c_ * n_loc[1]
        terms = [(port(j.a, "x"), nx), (port(j.a, "y"), ny)]
        if b != "ground":
            terms += [(port(j.b, "x"), -nx), (port(j.b, "y"), -ny)]
            if rot.get(b):
                terms.append((f"{b}.omega", -kin.slide(kj)))
        terms = [(p, sp.simplify(m) if sp.sympify(m, strict=True).is_number else m) for p, m in terms]
        terms = [(p, m) for p, m in terms if m != 0]
        if len(terms) == 1 and terms[0][1].is_number:
            g.add(Sf(f"{jn}_normal", 0))
            g.bond(f"{jn}_normal", terms[0][0])
            return
        g.add(Zero(f"{jn}_n"), Sf(f"{jn}_normal", 0))
        g.bond(f"{jn}_normal", f"{jn}_n")
        for k, (p, m) in enumerate(terms):
            moving = bool(sp.sympify(m, strict=True).free_symbols & set(kin.symbols.values()))
            el = (MTF if moving else TF)(f"{jn}_n{k}", m)
            g.add(el)
            g.bond(p, el.name)
            g.bond(el.name, f"{jn}_n")


#: every joint type by its name in a model file
JOINT_TYPES = {t.name: t for t in (Revolute(), Prismatic())}


def joint_type(name: str) -> JointType:
    """The :class:`JointType` of a type name; a ModelError naming the known ones otherwise."""
    try:
        return JOINT_TYPES[name]
    except (KeyError, TypeError):
        raise ModelError(f"unknown joint type {name!r}; use "
                         + " or ".join(f'"{n}"' for n in JOINT_TYPES)) from None
