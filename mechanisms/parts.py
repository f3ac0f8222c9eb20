"""The parts of a planar mechanism, as the user gives them (see :mod:`mechanisms.mechanism`).

Frozen dataclasses: :class:`Body`, :class:`Joint`, :class:`Spring`, :class:`Damper`,
:class:`Torque`, :class:`Force`, :class:`Contact`, :class:`InitialState`, :class:`Event`,
:class:`Parameter`, and :class:`Assembly` (a consistent configuration). Each keeps its
``path`` in the model file (``joints[2]``) for messages.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

from bondgraph.errors import ModelError

from .joints import JointType, joint_type

__all__ = ["Body", "Joint", "Spring", "Damper", "Torque", "Force", "Contact", "InitialState",
           "Event", "Parameter", "Assembly", "InconsistentInitialState", "suggest", "is_num"]


class InconsistentInitialState(ModelError):
    """An initial state whose loops are open by more than the tolerance."""


def suggest(name, known):
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=3)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


# ---------------------------------------------------------------------- the parts
@dataclass(frozen=True)
class Parameter:
    """A parameter: default (number or expression of other parameters), unit, description."""

    name: str
    default: Any
    unit: str = ""
    doc: str = ""
    path: str = ""


@dataclass(frozen=True)
class Body:
    """A planar rigid body (or, with ``rotates=False``, a translating one).

    Parameters
    ----------
    name : str
    mass : number or str
        Mass (kg): a number, a parameter name or an expression of parameters.
    inertia : number or str
        Rotational inertia about the centre of mass (kg m^2), or ``"slender"``
        (a slender bar between its two points: ``mass * L**2 / 12``).
    points : dict of str -> (x, y)
        Named points in the body frame (numbers or expressions of parameters).
    com : (x, y), optional
        The centre of mass in the body frame (default: the midpoint of a
        slender bar, else ``(0, 0)``).
    rotates : bool
        False: the body translates only, its angle held at `angle` (rad).
    """

    name: str
    mass: Any = 0.0
    inertia: Any = 0.0
    points: dict = field(default_factory=dict)
    com: Any = None
    rotates: bool = True
    angle: Any = 0.0
    path: str = ""


@dataclass(frozen=True)
class Joint:
    """A joint between the points ``a`` and ``b`` (``"body.point"``, ``"ground.point"``).

    ``type="revolute"`` makes the two points coincide; ``type="prismatic"``
    keeps point ``a`` on the line through point ``b`` along `axis` (in ``b``'s
    body frame) and the angle ``theta_a - theta_b`` at `angle`. The default
    name is the two points' common name (``"B"`` for ``crank.B``-``coupler.B``),
    else ``j<index>``.
    """

    a: str
    b: str
    type: str = "revolute"
    name: str | None = None
    axis: Any = (1.0, 0.0)
    angle: Any = 0.0
    path: str = ""

    @property
    def kind(self) -> JointType:
        """What the joint's type does (:mod:`mechanisms.joints`)."""
        return joint_type(self.type)


@dataclass(frozen=True)
class Spring:
    """A spring on a revolute `joint` (torsional) or `between` two points (linear).

    Give `stiffness` (linear) or `law` (an expression of the deflection ``q``
    and parameters, the torque or force it resists with). Joint springs are C
    elements whose state (`state`, default ``q_<name>``) is the deflection
    ``q = joint angle - rest``; `rest` sets its initial value at assembly.
    Point springs act along the line between the points with ``q = L - rest``.
    """

    name: str | None = None
    joint: str | None = None
    between: Any = None
    stiffness: Any = None
    law: Any = None
    rest: Any = 0.0
    state: str | None = None
    path: str = ""


@dataclass(frozen=True)
class Damper:
    """A damper on a revolute `joint` or `between` two points: `damping` or a `law` in ``f``."""

    name: str | None = None
    joint: str | None = None
    between: Any = None
    damping: Any = None
    law: Any = None
    path: str = ""


@dataclass(frozen=True)
class Torque:
    """A torque (motor) on a `body` (reaction on the ground) or a revolute `joint`.

    On a joint it acts on body ``b`` and its reaction on body ``a``. `torque`
    is an expression of states, rates, time, inputs and parameters.
    """

    torque: Any
    name: str | None = None
    joint: str | None = None
    body: str | None = None
    path: str = ""


@dataclass(frozen=True)
class Force:
    """A force ``(fx, fy)`` (world frame) at a `point`: expressions like torques."""

    point: str
    fx: Any = 0.0
    fy: Any = 0.0
    name: str | None = None
    path: str = ""


@dataclass(frozen=True)
class Contact:
    """A point held to a ground anchor by springs and dampers along world x and y.

    `stiffness` (or `law` in ``q``) and `damping` (or `damper_law` in ``f``).
    The states ``q_<name>_x``, ``q_<name>_y`` are the point's displacement from
    the `anchor` (world position; default: where the point is at assembly).
    """

    point: str
    stiffness: Any = None
    damping: Any = 0.0
    law: Any = None
    damper_law: Any = None
    anchor: Any = None
    name: str | None = None
    path: str = ""


@dataclass(frozen=True)
class InitialState:
    """A named initial state: `values` of coordinates, rates or spring states; `assembly` modes.

    `assembly` maps revolute joints on loops to ``"elbow-up"`` or
    ``"elbow-down"``; `guess` gives starting values of coordinates for Newton.
    """

    name: str = "default"
    values: dict = field(default_factory=dict)
    assembly: dict = field(default_factory=dict)
    guess: dict = field(default_factory=dict)
    path: str = ""


@dataclass(frozen=True)
class Event:
    """An event: a zero crossing of `expression` (``direction`` -1, 0, 1), terminal or not."""

    name: str
    expression: Any
    terminal: bool = True
    direction: int = 0
    path: str = ""


@dataclass(frozen=True)
class Assembly:
    """A consistent configuration of a mechanism.

    Attributes
    ----------
    coordinates, rates : dict of str -> float
        Every position coordinate (``crank_theta``, ``robot_x``) and its rate
        (``crank_omega``, ``robot_vx``), dependent ones included.
    states : dict of str -> float
        The values of the bond graph's states (every coordinate, the rates of
        the independent ones, the springs' and contacts' deflections).
    residual : float
        Largest loop residual (m or rad).
    modes : dict of str -> str
        The assembly mode found at every revolute joint on a loop.
    """

    coordinates: dict
    rates: dict
    states: dict
    residual: float
    modes: dict



def is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)

