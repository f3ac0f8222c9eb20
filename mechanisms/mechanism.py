"""Planar mechanisms described by their parts, built into bond graphs automatically.

A :class:`Mechanism` is a list of parts:

- **bodies**: mass, rotational inertia about the centre of mass (a number, an
  expression of the parameters, or ``"slender"``: a slender bar between its two
  points, ``J = m L^2 / 12`` about their midpoint), named points in the body
  frame, the centre of mass ``com`` in that frame (default: the midpoint of a
  slender bar, else the frame origin). A body with ``rotates=False`` only
  translates (its angle stays ``angle``), e.g. a robot body with its pitch held;
- **the ground**: named world points;
- **joints**: ``revolute`` between two points (``"crank.B"``, ``"ground.A"``) or
  ``prismatic``: point ``a`` slides on the line through point ``b`` along
  ``axis`` (in ``b``'s body frame, the world frame for the ground), with the
  relative angle ``theta_a - theta_b`` held at ``angle``;
- **springs** and **dampers** on a revolute joint's angle ``theta_b - theta_a``
  (a C or R on the relative angular velocity; the spring's state is its
  deflection ``q = angle - rest``) or between two points (a force along the
  line: ``-k (L - rest)`` and ``-c dL/dt``, or a law in ``q = L - rest``, ``f = dL/dt``);
- **torques** (motors) on a body or a joint and **forces** at points:
  expressions of the states, rates, time, inputs and parameters;
- **contacts**: a point held to a ground anchor by springs and dampers in x and
  y (the Linkage Leg's toe), states ``q_<name>_x, q_<name>_y`` = point - anchor;
- gravity ``-g`` along world y (parameter ``g``).

Expressions (strings) are read only by :func:`bondgraph.expressions.parse_expression`;
names by :func:`bondgraph.expressions.check_identifier`. Names usable in
torque, force, output and event expressions::

    <body>_theta, <body>_omega              angle (rad) and angular velocity
    <body>_x, <body>_y, <body>_vx, <body>_vy    centre of mass position, velocity
    <body>_<P>_x, <body>_<P>_y, <body>_<P>_vx, <body>_<P>_vy   a point's
    ground_<P>_x, ground_<P>_y              a ground point
    <joint>_angle, <joint>_rate             theta_b - theta_a of a revolute joint
    <joint>_slide                           a prismatic joint's position along its axis
    parameters, inputs, t

The position level (loops, assembly, the choice of states) is in
:mod:`leg_models.kinematics`. :meth:`Mechanism.build_graph` makes the bond
graph from :mod:`leg_models.rigid_body` modules; :meth:`Mechanism.outputs`
gives every loop's residuals (``loop_<joint>_x``, ...) and the file's outputs as
expressions of the derived system's states, rates and parameters, and
:meth:`Mechanism.derive` adds them to the derived system.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from bondgraph import MTF, TF, BondGraph, C, One, R, Se, Sf, Zero
from bondgraph.errors import BondGraphError, ModelError
from bondgraph.expressions import check_identifier, contract_str, parse_expression
from bondgraph.graph import LAW_SYMBOLS, T

from . import contacts as _parts
from .contacts import SpringLeg, UnilateralContact
from .kinematics import MODES, CoordinateChoice, Kinematics, block_cramer, choose_coordinates
from .rigid_body import joint_torque, planar_body, point_mass

__all__ = [
    "Body",
    "Joint",
    "Spring",
    "Damper",
    "Torque",
    "Force",
    "Contact",
    "UnilateralContact",
    "SpringLeg",
    "InitialState",
    "Event",
    "Parameter",
    "Mechanism",
    "Assembly",
    "InconsistentInitialState",
]


class InconsistentInitialState(ModelError):
    """An initial state whose loops are open by more than the tolerance."""


def _suggest(name, known):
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


class _Names(Mapping):
    """The names an expression may use; values built on first use (flow probes)."""

    def __init__(self, static: dict, lazy: dict):
        self._static = static
        self._lazy = lazy
        self._made: dict = {}

    def __getitem__(self, key):
        if key in self._static:
            return self._static[key]
        if key in self._made:
            return self._made[key]
        if key in self._lazy:
            v = self._lazy[key]()
            self._made[key] = v
            return v
        raise KeyError(key)

    def __contains__(self, key):
        return key in self._static or key in self._lazy

    def __iter__(self):
        yield from self._static
        yield from self._lazy

    def __len__(self):
        return len(self._static) + len(self._lazy)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# ---------------------------------------------------------------------- the mechanism
class Mechanism:
    """A planar mechanism: its parts, its position level and its bond graph.

    Parameters
    ----------
    name : str
    description : str
    parameters : dict of str -> number or str, or list of Parameter
    inputs : list of str
        External inputs (kernel arguments), usable in torque and force expressions.
    gravity : number or str
        The gravity parameter ``g`` (m/s^2), acting along -y.
    ground : dict of str -> (x, y)
    bodies, joints, springs, dampers, torques, forces, contacts : lists of the parts
    outputs : dict of str -> str
        Named output expressions (besides the loop residuals, always outputs).
    events : list of Event
    initial_states : list of InitialState
        The first (or the one named ``default``) is the default.
    parameter_sets : dict of str -> dict
        Named sets of parameter overrides.
    drivers : list of str
        Bodies (or coordinate names) whose coordinates must be independent
        (states); also the preferred roots of floating groups.
    source : str, optional
        The file it was read from (named in messages).
    locations : dict of str -> int, optional
        Line of every field path (``joints[2].b``) in `source`.

    Raises
    ------
    ModelError
        Naming the part (file, field and line when read from a file) and what to change.
    """

    def __init__(self, name, *, description="", parameters=None, inputs=(), gravity=9.81,
                 ground=None, bodies=(), joints=(), springs=(), dampers=(), torques=(),
                 forces=(), contacts=(), outputs=None, events=(), initial_states=(),
                 parameter_sets=None, drivers=(), source=None, locations=None,
                 unilateral_contacts=(), spring_legs=(), hybrid=(), sections=()):
        self.source = None if source is None else str(source)
        self.locations = dict(locations or {})
        self.name = name
        if not isinstance(name, str) or not name:
            raise ModelError(f"{self._where('name')}: a mechanism needs a non-empty name")
        try:
            BondGraph(name)
        except ModelError as err:
            raise ModelError(f"{self._where('name')}: {err}") from None
        self.description = str(description or "")
        self.gravity = gravity
        self.parameters = self._parameters(parameters)
        self.inputs = tuple(self._ident(u, f"inputs[{i}]", "input") for i, u in enumerate(inputs))
        self.ground = {}
        for p, xy in (ground or {}).items():
            self._ident(p, f"ground.{p}", "ground point")
            self.ground[p] = xy
        self.bodies = tuple(self._with_path(b, f"bodies.{getattr(b, 'name', i)}", Body)
                            for i, b in enumerate(bodies))
        self.joints = tuple(self._with_path(j, f"joints[{i}]", Joint) for i, j in enumerate(joints))
        self.springs = tuple(self._with_path(s, f"springs[{i}]", Spring) for i, s in enumerate(springs))
        self.dampers = tuple(self._with_path(s, f"dampers[{i}]", Damper) for i, s in enumerate(dampers))
        self.torques = tuple(self._with_path(s, f"torques[{i}]", Torque) for i, s in enumerate(torques))
        self.forces = tuple(self._with_path(s, f"forces[{i}]", Force) for i, s in enumerate(forces))
        self.contacts = tuple(self._with_path(s, f"contacts[{i}]", Contact)
                              for i, s in enumerate(contacts))
        self.unilateral_contacts = tuple(
            self._with_path(s, f"unilateral_contacts[{i}]", UnilateralContact)
            for i, s in enumerate(unilateral_contacts))
        self.spring_legs = tuple(self._with_path(s, f"spring_legs[{i}]", SpringLeg)
                                 for i, s in enumerate(spring_legs))
        self.hybrid_defs = tuple(hybrid)      # leg_models.hybrid_file.HybridDef
        self.section_defs = tuple(sections)   # leg_models.hybrid_file.SectionDef
        self.user_outputs = dict(outputs or {})
        self.event_list = tuple(self._with_path(e, f"events.{getattr(e, 'name', i)}", Event)
                                for i, e in enumerate(events))
        self.initial_list = tuple(self._with_path(s, f"initial.{getattr(s, 'name', i)}", InitialState)
                                  for i, s in enumerate(initial_states))
        self.parameter_sets = {k: dict(v) for k, v in (parameter_sets or {}).items()}
        self.drivers = tuple(drivers)
        self._validate()

    def content_digest(self) -> str:
        """A sha256 of the mechanism's definition (every part as given; not its source or
        line numbers): equal definitions give equal digests, any change another one."""
        import hashlib

        parts = (self.name, self.description, self.gravity, self.parameters, self.inputs,
                 self.ground, self.bodies, self.joints, self.springs, self.dampers, self.torques,
                 self.forces, self.contacts, self.user_outputs, self.event_list,
                 self.initial_list, self.parameter_sets, self.drivers,
                 self.unilateral_contacts, self.spring_legs, self.hybrid_defs,
                 self.section_defs)
        return hashlib.sha256(repr(parts).encode()).hexdigest()

    # ------------------------------------------------------------------ locations
    def _where(self, path: str) -> str:
        """``file:line: `path``` (or without the file and line when not known)."""
        line = None
        p = path
        while p:
            if p in self.locations:
                line = self.locations[p]
                break
            cut = max(p.rfind("."), p.rfind("["))
            p = p[:cut] if cut > 0 else ""
        loc = f"`{path}`"
        if self.source:
            return f"{self.source}:{line}: {loc}" if line else f"{self.source}: {loc}"
        return f"mechanism {getattr(self, 'name', '?')!r}: {loc}"

    def _err(self, path, msg) -> ModelError:
        return ModelError(f"{self._where(path)}: {msg}")

    def _ident(self, name, path, what):
        try:
            return check_identifier(name, what)
        except ModelError as err:
            raise self._err(path, str(err)) from None

    def _with_path(self, part, path, kind):
        if not isinstance(part, kind):
            raise self._err(path, f"expected a {kind.__name__}, got {type(part).__name__}")
        return part if part.path else dataclasses.replace(part, path=path)

    # ------------------------------------------------------------------ parameters
    def _parameters(self, parameters):
        out = {}
        items = parameters.items() if isinstance(parameters, Mapping) else (
            (p.name, p) for p in (parameters or ()))
        for k, v in items:
            path = f"parameters.{k}"
            self._ident(k, path, "parameter")
            if k == "g":
                raise self._err(path, "`g` is the gravity parameter; set `gravity` instead, or "
                                "rename the parameter")
            p = v if isinstance(v, Parameter) else Parameter(k, v)
            if not p.path:
                p = dataclasses.replace(p, path=path)
            if isinstance(p.default, bool) or not (_is_num(p.default) or isinstance(p.default, str)):
                raise self._err(path, f"a parameter's default must be a number or an expression, "
                                f"got {p.default!r}")
            out[k] = p
        return out

    def _parse(self, raw, names, path, what="expression"):
        if isinstance(raw, bool) or not (_is_num(raw) or isinstance(raw, (str, sp.Basic))):
            raise self._err(path, f"expected a number or an expression string, got {raw!r}")
        if isinstance(raw, sp.Basic):
            return raw
        try:
            return parse_expression(raw, names, what=what)
        except ModelError as err:
            hint = ""
            if isinstance(raw, str) and re.fullmatch(
                    r"\s*[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[A-Za-z][A-Za-z0-9^*/ .]*", raw):
                hint = ("; values are plain numbers in SI units (kg, m, s, N, rad): write "
                        f"{raw.split()[0] if raw.split() else raw} without the unit (a parameter "
                        "may declare its unit: `{ value = 0.6, unit = \"kg\" }`)")
            raise self._err(path, str(err) + hint) from None

    def _param_names(self) -> dict:
        """The names of a parameter expression: the parameters only."""
        return {n: sp.Symbol(n, real=True) for n in self.param_defaults}

    @cached_property
    def param_defaults(self) -> dict:
        """``{name: default}``: numbers or sympy expressions of other parameters, in order.

        The user's parameters, then ``g``, then ``<body>_m`` and ``<body>_J``
        for bodies whose mass or inertia is not a bare parameter name.
        """
        base = {n: sp.Symbol(n, real=True) for n in self.parameters}
        base["g"] = sp.Symbol("g", real=True)
        out = {}
        for n, p in self.parameters.items():
            out[n] = self._parse(p.default, base, p.path)
        out["g"] = self._parse(self.gravity, base, "gravity")
        for b in self.bodies:
            for key, val in (("m", b.mass), ("J", b.inertia)):
                if key == "J" and not b.rotates:
                    continue
                if isinstance(val, str) and val in self.parameters:
                    continue
                pname = f"{b.name}_{key}"
                if pname in base:
                    raise self._err(f"parameters.{pname}", f"the name is taken by body "
                                    f"{b.name!r}'s {'mass' if key == 'm' else 'inertia'}; rename "
                                    f"the parameter")
                if key == "J" and val == "slender":
                    out[pname] = self._slender(b)
                elif (key == "J" and isinstance(val, str) and val.isidentifier()
                      and val not in base and difflib.get_close_matches(val, ["slender"], 1, 0.7)):
                    raise self._err(f"{b.path}.inertia", f"unknown name {val!r} (did you mean "
                                    "\"slender\", a slender bar between the body's two points?)")
                else:
                    out[pname] = self._parse(val, base, f"{b.path}.{'mass' if key == 'm' else 'inertia'}")
                base[pname] = sp.Symbol(pname, real=True)
        # check references (in order-independent fashion) and cycles
        known = set(base.values())
        for n, d in out.items():
            bad = sp.sympify(d, strict=True).free_symbols - known
            if bad:
                raise self._err(f"parameters.{n}", f"unknown names {sorted(map(str, bad))}")
        return out

    def _slender(self, b):
        pts = list(b.points.items())
        if len(pts) != 2:
            raise self._err(f"{b.path}.inertia", f"`slender` needs exactly two points (the bar's "
                            f"ends); body {b.name!r} has {len(pts)}: give the inertia instead")
        ns = {n: sp.Symbol(n, real=True) for n in self.parameters}
        (pa, a), (pb, c) = pts
        va = self._vec(a, ns, f"{b.path}.points.{pa}")
        vb = self._vec(c, ns, f"{b.path}.points.{pb}")
        L2 = (vb[0] - va[0]) ** 2 + (vb[1] - va[1]) ** 2
        m = (sp.Symbol(b.mass, real=True) if isinstance(b.mass, str) and b.mass in self.parameters
             else sp.Symbol(f"{b.name}_m", real=True))
        return m * L2 / 12

    def _vec(self, v, ns, path):
        if not isinstance(v, (tuple, list)) or len(v) != 2:
            raise self._err(path, f"expected a pair [x, y], got {v!r}")
        return (self._parse(v[0], ns, f"{path}[0]"), self._parse(v[1], ns, f"{path}[1]"))

    def param_values(self, overrides: dict | None = None) -> dict:
        """Numeric parameter values ``{name: float}``: defaults, `overrides`, derived defaults.

        A default that is an expression of other parameters is recomputed from
        the overridden values unless it is overridden itself.
        """
        overrides = dict(overrides or {})
        unknown = [k for k in overrides if k not in self.param_defaults]
        if unknown:
            raise ModelError(f"mechanism {self.name!r}: unknown parameter {unknown[0]!r}"
                             f"{_suggest(unknown[0], self.param_defaults)}; its parameters: "
                             f"{', '.join(self.param_defaults)}")
        vals: dict = {}
        for k, v in overrides.items():
            if isinstance(v, bool) or not _is_num(v) or not math.isfinite(float(v)):
                raise ModelError(f"mechanism {self.name!r}: parameter {k!r} must be a finite "
                                 f"number, got {v!r}")
            vals[k] = float(v)
        pending = {k: sp.sympify(d, strict=True) for k, d in self.param_defaults.items() if k not in vals}
        for _ in range(len(pending) + 1):
            progressed = False
            for k, d in list(pending.items()):
                names = {s.name for s in d.free_symbols}
                if names <= set(vals):
                    vals[k] = self._real(k, d.xreplace({sp.Symbol(n, real=True): vals[n]
                                                        for n in names}), vals, names)
                    del pending[k]
                    progressed = True
            if not pending or not progressed:
                break
        if pending:
            raise ModelError(f"mechanism {self.name!r}: the defaults of {sorted(pending)} depend "
                             f"on each other in a cycle; give one of them a number")
        return {k: vals[k] for k in self.param_defaults}

    def _param_path(self, k: str) -> str:
        if k in self.parameters:
            return self.parameters[k].path or f"parameters.{k}"
        if k == "g":
            return "gravity"
        for b in self.bodies:
            if k == f"{b.name}_m":
                return f"{b.path}.mass"
            if k == f"{b.name}_J":
                return f"{b.path}.inertia"
        return f"parameters.{k}"

    def _real(self, k: str, e, vals: dict, names) -> float:
        """The value of parameter `k`'s default `e` (numbers substituted): a finite real
        double, else a ModelError naming its field and line and the values it used."""
        try:
            v = complex(sp.N(e, 17))
        except (TypeError, ValueError, OverflowError, ZeroDivisionError):
            v = complex(math.nan)
        if math.isfinite(v.real) and math.isfinite(v.imag) and \
                abs(v.imag) <= 1e-12 * max(abs(v.real), 1.0):
            return v.real
        used = ", ".join(f"{n} = {vals[n]:g}" for n in sorted(names)) or "no other parameter"
        what = ("not a real number" if math.isfinite(v.real) and math.isfinite(v.imag)
                else "not finite")
        raise self._err(self._param_path(k), f"the value of `{k}` is {what} ({used}); give "
                        "values for which it is a finite real number")

    # ------------------------------------------------------------------ validation
    def _ref(self, ref, path, *, ground=True):
        """``"body.point"`` -> (body, point), checked."""
        if not isinstance(ref, str) or ref.count(".") != 1:
            raise self._err(path, f"expected \"body.point\" (e.g. \"crank.B\" or \"ground.A\"), "
                            f"got {ref!r}")
        body, point = ref.split(".")
        if body == "ground":
            if not ground:
                raise self._err(path, "a point of a moving body is needed here, not the ground")
            if point not in self.ground:
                raise self._err(path, f"no ground point {point!r}{_suggest(point, self.ground)}; "
                                f"ground points: {', '.join(self.ground) or '(none)'}")
            return body, point
        bodies = {b.name: b for b in self.bodies}
        if body not in bodies:
            raise self._err(path, f"no body {body!r}{_suggest(body, bodies)}; bodies: "
                            f"{', '.join(bodies) or '(none)'}")
        pts = bodies[body].points
        if point not in pts:
            raise self._err(path, f"body {body!r} has no point {point!r}{_suggest(point, pts)}; "
                            f"its points: {', '.join(pts) or '(none)'}")
        return body, point

    def _validate(self):
        if not self.bodies:
            raise self._err("bodies", "a mechanism needs at least one body")
        seen: dict = {}

        def claim(name, path, what):
            if name in seen:
                raise self._err(path, f"the name {name!r} is already used by {seen[name]}; "
                                f"names of bodies, joints, springs, dampers, torques, forces, "
                                f"contacts, outputs and events must be distinct")
            seen[name] = f"{what} at `{path}`"

        for b in self.bodies:
            self._ident(b.name, b.path, "body")
            if b.name == "ground":
                raise self._err(b.path, "`ground` is the fixed frame; rename the body")
            claim(b.name, b.path, "a body")
            if not b.points:
                raise self._err(f"{b.path}.points", "a body needs at least one named point "
                                "(its joints attach there)")
            for p in b.points:
                self._ident(p, f"{b.path}.points.{p}", "point")
            if not isinstance(b.rotates, bool):
                raise self._err(f"{b.path}.rotates", f"expected true or false, got {b.rotates!r}")
        # joints: names and references
        names = []
        common = {}
        for i, j in enumerate(self.joints):
            a = self._ref(j.a, f"{j.path}.a")
            b = self._ref(j.b, f"{j.path}.b")
            if a[0] == b[0]:
                raise self._err(j.path, f"a joint must join two different bodies; both ends are "
                                f"on {a[0]!r}")
            if a[0] == "ground" and j.type == "prismatic":
                raise self._err(f"{j.path}.a", "the sliding point `a` of a prismatic joint must "
                                "be on a moving body; put the ground on side `b`")
            if j.type not in ("revolute", "prismatic"):
                raise self._err(f"{j.path}.type", f"unknown joint type {j.type!r}; use "
                                f"\"revolute\" or \"prismatic\"")
            common[i] = a[1] if a[1] == b[1] else None
        counts = {}
        for v in common.values():
            if v is not None:
                counts[v] = counts.get(v, 0) + 1
        for i, j in enumerate(self.joints):
            if j.name is not None:
                nm = self._ident(j.name, f"{j.path}.name", "joint")
            elif common[i] is not None and counts[common[i]] == 1 and common[i] not in seen:
                nm = common[i]
            else:
                nm = f"j{i}"
            claim(nm, j.path, "a joint")
            names.append(nm)
        self.joint_names = tuple(names)
        self._joint_index = {n: i for i, n in enumerate(names)}
        kinds = (("springs", "spring"), ("dampers", "damper"), ("torques", "torque"),
                 ("forces", "force"), ("contacts", "contact"),
                 ("unilateral_contacts", "unilateral"), ("spring_legs", "leg"))
        self._names_of: dict = {}
        for attr, stem in kinds:
            lst = []
            for i, part in enumerate(getattr(self, attr)):
                nm = part.name if part.name is not None else f"{stem}{i}"
                self._ident(nm, f"{part.path}.name", stem)
                claim(nm, part.path, f"a {stem}")
                lst.append(nm)
            self._names_of[attr] = tuple(lst)
        # the unilateral parts: their outputs, events and parameters (leg_models.contacts)
        for nm, path, what in _parts.part_names(self):
            claim(nm, path, what)
        _parts.validate(self)
        _parts.check_unique(self, self.parameters)
        added = _parts.part_parameters(self)
        self._part_params = frozenset(added)
        for k, (d, unit, doc, path) in added.items():
            self.parameters[k] = Parameter(k, d, unit, doc, path)
        for k in self.user_outputs:
            self._ident(k, f"outputs.{k}", "output")
            claim(k, f"outputs.{k}", "an output")
        for e in self.event_list:
            self._ident(e.name, e.path, "event")
            claim(e.name, e.path, "an event")
            if e.direction not in (-1, 0, 1) or isinstance(e.direction, bool):
                raise self._err(f"{e.path}.direction", f"expected -1, 0 or 1, got {e.direction!r}")
            if not isinstance(e.terminal, bool):
                raise self._err(f"{e.path}.terminal", f"expected true or false, got {e.terminal!r}")
        # references of joint parts
        for attr in ("springs", "dampers"):
            for part in getattr(self, attr):
                if (part.joint is None) == (part.between is None):
                    raise self._err(part.path, "give exactly one of `joint` (on a joint angle) "
                                    "or `between` (two points)")
                if part.joint is not None:
                    self._revolute(part.joint, f"{part.path}.joint")
                else:
                    self._pair_of_points(part.between, f"{part.path}.between")
        for s in self.springs:
            if (s.stiffness is None) == (s.law is None):
                raise self._err(s.path, "give exactly one of `stiffness` or `law`")
            if s.state is not None:
                if s.joint is None:
                    raise self._err(f"{s.path}.state", "only joint springs have a state")
                self._ident(s.state, f"{s.path}.state", "state")
        for d in self.dampers:
            if (d.damping is None) == (d.law is None):
                raise self._err(d.path, "give exactly one of `damping` or `law`")
        for tq in self.torques:
            if (tq.joint is None) == (tq.body is None):
                raise self._err(tq.path, "give exactly one of `body` or `joint`")
            if tq.joint is not None:
                self._revolute(tq.joint, f"{tq.path}.joint")
            else:
                self._body(tq.body, f"{tq.path}.body", rotating=True)
        for f in self.forces:
            self._ref(f.point, f"{f.path}.point", ground=False)
        for c in self.contacts:
            self._ref(c.point, f"{c.path}.point", ground=False)
            if (c.stiffness is None) == (c.law is None):
                raise self._err(c.path, "give exactly one of `stiffness` or `law`")
            if c.damper_law is not None and c.damping not in (None, 0, 0.0):
                raise self._err(c.path, "give `damping` or `damper_law`, not both")
        for d in self.drivers:
            self._driver(d)
        # every expression, parsed now so that errors point at the file
        self.param_defaults  # noqa: B018 - parses the parameters and bodies' masses
        self._check_expressions()
        self.kinematics  # noqa: B018 - the tree and loops
        for lp in self.kinematics.loops:
            for r in lp.rows:
                if r in seen:
                    raise ModelError(f"mechanism {self.name!r}: the name {r!r} ({seen[r]}) is "
                                     f"also the residual output of loop `{lp.name}`; rename it")
        for st in self.initial_list:
            self._ident(st.name, st.path, "initial state")
        for k in self.parameter_sets:
            self._ident(k, f"parameter_sets.{k}", "parameter set")
        if len({s.name for s in self.initial_list}) != len(self.initial_list):
            raise self._err("initial", "two initial states have the same name")
        from .hybrid_file import validate as validate_hybrid

        validate_hybrid(self)  # the hybrid phases and sections, against every name

    def _body(self, name, path, rotating=False):
        bodies = {b.name: b for b in self.bodies}
        if name not in bodies:
            raise self._err(path, f"no body {name!r}{_suggest(name, bodies)}")
        if rotating and not bodies[name].rotates:
            raise self._err(path, f"body {name!r} does not rotate (rotates = false): no torque "
                            f"can act on it")
        return bodies[name]

    def _revolute(self, name, path):
        if name not in self._joint_index:
            raise self._err(path, f"no joint {name!r}{_suggest(name, self._joint_index)}; "
                            f"joints: {', '.join(self.joint_names) or '(none)'}")
        j = self.joints[self._joint_index[name]]
        if j.type != "revolute":
            raise self._err(path, f"joint {name!r} is {j.type}: springs, dampers and torques act "
                            f"on revolute joints")
        a, b = j.a.split(".")[0], j.b.split(".")[0]
        rot = {x.name: x.rotates for x in self.bodies}
        if not rot.get(a, False) and not rot.get(b, False):
            raise self._err(path, f"joint {name!r} joins two bodies that do not rotate: it has no "
                            f"angle")
        return self._joint_index[name]

    def _pair_of_points(self, v, path):
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise self._err(path, f"expected two points [\"body.P\", \"body.Q\"], got {v!r}")
        a = self._ref(v[0], f"{path}[0]")
        b = self._ref(v[1], f"{path}[1]")
        if a == b:
            raise self._err(path, "the two points are the same")
        return a, b

    def _driver(self, d):
        bodies = {b.name: b for b in self.bodies}
        path = f"drivers[{self.drivers.index(d)}]"
        if d in bodies:
            return d
        if isinstance(d, str) and d.rsplit("_", 1)[0] in bodies:
            return d
        raise self._err(path, f"no body or coordinate {d!r}{_suggest(d, bodies)}")

    # ------------------------------------------------------------------ symbolic pieces
    @cached_property
    def kinematics(self) -> Kinematics:
        """The kinematic tree, coordinates and loops (:class:`~leg_models.kinematics.Kinematics`)."""
        ns = {n: sp.Symbol(n, real=True) for n in self.param_defaults}
        bodies = []
        for b in self.bodies:
            pts = {p: self._vec(v, ns, f"{b.path}.points.{p}") for p, v in b.points.items()}
            if b.com is not None:
                com = self._vec(b.com, ns, f"{b.path}.com")
            elif b.inertia == "slender" and len(pts) == 2:
                (p0, p1) = list(pts.values())
                com = ((p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2)
            else:
                com = (sp.S(0), sp.S(0))
            arms = {p: (v[0] - com[0], v[1] - com[1]) for p, v in pts.items()}
            angle = self._parse(b.angle, ns, f"{b.path}.angle")
            bodies.append(dict(name=b.name, rotates=b.rotates, angle=angle, arms=arms))
        ground = {p: self._vec(v, ns, f"ground.{p}") for p, v in self.ground.items()}
        joints = []
        for i, j in enumerate(self.joints):
            a = tuple(j.a.split("."))
            b = tuple(j.b.split("."))
            axis = self._vec(j.axis, ns, f"{j.path}.axis")
            norm = sp.sqrt(axis[0] ** 2 + axis[1] ** 2)
            if norm.is_number and float(norm) == 0:
                raise self._err(f"{j.path}.axis", "the axis must not be zero")
            if norm.is_number and abs(float(norm) - 1) < 1e-15:
                norm = sp.S(1)
            joints.append(dict(name=self.joint_names[i], type=j.type, a=a, b=b,
                               axis=(axis[0] / norm, axis[1] / norm),
                               angle=self._parse(j.angle, ns, f"{j.path}.angle")))
        drivers = []
        for d in self.drivers:
            drivers.append(d if d in {b.name for b in self.bodies} else d.rsplit("_", 1)[0])
        return Kinematics(bodies, ground, joints, drivers,
                          where=lambda i: self._where(self.joints[i].path))

    @property
    def loops(self):
        """The loops (:class:`~leg_models.kinematics.Loop`), named after their closing joints."""
        return self.kinematics.loops

    @property
    def coordinates(self):
        return self.kinematics.coordinates

    def grubler(self) -> int:
        """The Grübler count: ``3 n_rotating + 2 n_translating`` minus the joints' constraints.

        A revolute joint removes two freedoms; a prismatic one two, or one when
        neither side rotates (the relative angle is then held by construction).
        """
        kin = self.kinematics
        lost = sum(2 if j["type"] == "revolute" or kin._prismatic_turns(j) else 1
                   for j in kin.joints)
        return sum(3 if b.rotates else 2 for b in self.bodies) - lost

    def _quantities(self, g: BondGraph | None = None, *, rates: bool = False) -> _Names:
        """The names of expressions.

        Velocities are the graph's flow probes when `g` is given (for the
        elements of the graph), the time derivatives of the positions in the
        rate symbols ``<coordinate>_dot`` of the derived system when `rates`
        (for outputs and events: they are then expressions of the system's own
        states, rates and parameters), else placeholder symbols (for checking).
        """
        kin = self.kinematics
        static = {"t": T}
        for n in self.param_defaults:
            static[n] = sp.Symbol(n, real=True)
        for u in self.inputs:
            static[u] = sp.Symbol(u, real=True)
        lazy = {}
        origin = {}
        qdot = {kin.symbols[c.name]: sp.Symbol(f"{c.name}_dot", real=True)
                for c in kin.coordinates}

        def put(name, fn, what):
            if name in static or name in lazy:
                raise ModelError(f"mechanism {self.name!r}: the name {name!r} of {what} is also "
                                 f"{origin.get(name, 'a parameter or input')}; rename one")
            origin[name] = what
            lazy[name] = fn

        def ddt(expr):
            return sum((sp.diff(expr, q) * qd for q, qd in qdot.items()), sp.S(0))

        def vel(port, position):
            """A velocity: a flow probe of `port`, or d/dt of `position()`."""
            if rates:
                return lambda: ddt(position())
            if g is None:
                return lambda: sp.Symbol(f"f__{port.replace('.', '_')}", real=True)
            return lambda: g.flow_of(port)

        rot = {b.name: b.rotates for b in self.bodies}
        for b in self.bodies:
            n = b.name
            if b.rotates:
                put(f"{n}_theta", lambda n=n: kin.angle(n), f"body {n!r}'s angle")
                put(f"{n}_omega", vel(f"{n}.w", lambda n=n: kin.angle(n)),
                    f"body {n!r}'s angular velocity")
            put(f"{n}_x", lambda n=n: kin.com(n)[0], f"body {n!r}'s x")
            put(f"{n}_y", lambda n=n: kin.com(n)[1], f"body {n!r}'s y")
            put(f"{n}_vx", vel(f"{n}.vx", lambda n=n: kin.com(n)[0]), f"body {n!r}'s vx")
            put(f"{n}_vy", vel(f"{n}.vy", lambda n=n: kin.com(n)[1]), f"body {n!r}'s vy")
            for p in b.points:
                put(f"{n}_{p}_x", lambda n=n, p=p: kin.point(n, p)[0], f"point {n}.{p}'s x")
                put(f"{n}_{p}_y", lambda n=n, p=p: kin.point(n, p)[1], f"point {n}.{p}'s y")
                if rates or not b.rotates or p in self._attached[n]:
                    px = f"{n}.{p}_x" if b.rotates else f"{n}.x"
                    py = f"{n}.{p}_y" if b.rotates else f"{n}.y"
                    put(f"{n}_{p}_vx", vel(px, lambda n=n, p=p: kin.point(n, p)[0]),
                        f"point {n}.{p}'s vx")
                    put(f"{n}_{p}_vy", vel(py, lambda n=n, p=p: kin.point(n, p)[1]),
                        f"point {n}.{p}'s vy")
                else:  # a point without a port: v = v_c + omega perp(R arm)
                    def pv(n=n, p=p, ax=0):
                        arm = kin.bodies[n]["arms"][p]
                        th = kin.angle(n)
                        c_, s_ = sp.cos(th), sp.sin(th)
                        rx = c_ * arm[0] - s_ * arm[1]
                        ry = s_ * arm[0] + c_ * arm[1]
                        w = vel(f"{n}.w", None)()
                        return ((vel(f"{n}.vx", None)() - w * ry) if ax == 0
                                else (vel(f"{n}.vy", None)() + w * rx))

                    put(f"{n}_{p}_vx", lambda pv=pv: pv(ax=0), f"point {n}.{p}'s vx")
                    put(f"{n}_{p}_vy", lambda pv=pv: pv(ax=1), f"point {n}.{p}'s vy")
        for p in self.ground:
            put(f"ground_{p}_x", lambda p=p: kin.point("ground", p)[0], f"ground point {p!r}'s x")
            put(f"ground_{p}_y", lambda p=p: kin.point("ground", p)[1], f"ground point {p!r}'s y")
        for i, j in enumerate(self.joints):
            jn = self.joint_names[i]
            a, b = j.a.split(".")[0], j.b.split(".")[0]
            if j.type == "revolute" and (rot.get(a) or rot.get(b)):
                put(f"{jn}_angle", lambda a=a, b=b: kin.angle(b) - kin.angle(a),
                    f"joint {jn!r}'s angle")

                def rate(a=a, b=b):
                    w = sp.S(0)
                    if rot.get(b):
                        w += vel(f"{b}.w", lambda: kin.angle(b))()
                    if rot.get(a):
                        w -= vel(f"{a}.w", lambda: kin.angle(a))()
                    return w

                put(f"{jn}_rate", rate, f"joint {jn!r}'s rate")
            elif j.type == "prismatic":
                put(f"{jn}_slide", lambda i=i: kin.slide(kin.joints[i]), f"joint {jn!r}'s slide")
        result = _Names(static, lazy)
        for name, fn, what in _parts.names(self, result):
            put(name, fn, what)
        return result

    @cached_property
    def _attached(self) -> dict:
        """``{body: set of points}`` that joints, forces, contacts, point springs and dampers use."""
        out = {b.name: set() for b in self.bodies}
        refs = [r for j in self.joints for r in (j.a, j.b)]
        refs += [f.point for f in self.forces] + [c.point for c in self.contacts]
        refs += _parts.attached(self)
        refs += [r for part in (*self.springs, *self.dampers) if part.between is not None
                 for r in part.between]
        for r in refs:
            body, p = r.split(".")
            if body != "ground":
                out[body].add(p)
        return out

    def _check_expressions(self):
        ns = self._quantities()
        pn = self._param_names()
        law_q = dict(pn, q=LAW_SYMBOLS["q"])
        law_f = dict(pn, f=LAW_SYMBOLS["f"])
        for tq in self.torques:
            self._parse(tq.torque, ns, f"{tq.path}.torque")
        for f in self.forces:
            self._parse(f.fx, ns, f"{f.path}.fx")
            self._parse(f.fy, ns, f"{f.path}.fy")
        for s in self.springs:
            if s.law is not None:
                self._parse(s.law, law_q, f"{s.path}.law")
            else:
                self._parse(s.stiffness, pn, f"{s.path}.stiffness")
            self._parse(s.rest, pn, f"{s.path}.rest")
        for d in self.dampers:
            if d.law is not None:
                self._parse(d.law, law_f, f"{d.path}.law")
            else:
                self._parse(d.damping, pn, f"{d.path}.damping")
        for c in self.contacts:
            if c.law is not None:
                self._parse(c.law, law_q, f"{c.path}.law")
            else:
                self._parse(c.stiffness, pn, f"{c.path}.stiffness")
            if c.damper_law is not None:
                self._parse(c.damper_law, law_f, f"{c.path}.damper_law")
            elif c.damping is not None:
                self._parse(c.damping, pn, f"{c.path}.damping")
            if c.anchor is not None:
                self._vec(c.anchor, pn, f"{c.path}.anchor")
        _parts.check_expressions(self)
        for k, v in self.user_outputs.items():
            self._parse(v, ns, f"outputs.{k}")
        for e in self.event_list:
            self._parse(e.expression, ns, f"{e.path}.expression")
        for s in self.initial_list:
            for k, v in s.values.items():
                self._parse(v, pn, f"{s.path}.{k}")
            for k, v in s.guess.items():
                self._parse(v, pn, f"{s.path}.guess.{k}")
            for k, v in s.assembly.items():
                if v not in MODES:
                    raise self._err(f"{s.path}.assembly.{k}", f"unknown assembly mode {v!r}; use "
                                    f"{' or '.join(repr(m) for m in MODES)}")
        for name, overrides in self.parameter_sets.items():
            for k, v in overrides.items():
                if k not in self.param_defaults:
                    raise self._err(f"parameter_sets.{name}.{k}", f"unknown parameter {k!r}"
                                    f"{_suggest(k, self.param_defaults)}")
                if isinstance(v, bool) or not _is_num(v):
                    raise self._err(f"parameter_sets.{name}.{k}", f"expected a number, got {v!r}")
                if not math.isfinite(float(v)):
                    raise self._err(f"parameter_sets.{name}.{k}", f"must be finite, got {v!r}")
        # every default a finite real number (masses and inertias included), before any code
        # is generated: sqrt(a - 1) with a = 0.1 is named here, not met as a complex value later
        self.param_values()

    # ------------------------------------------------------------------ numbers and assembly
    def numeric(self, params: dict | None = None):
        """The numeric kinematics (:class:`~leg_models.kinematics.NumericKinematics`) at `params`."""
        vals = self.param_values(params)
        key = tuple(vals.values())
        cache = self.__dict__.setdefault("_numeric_cache", {})
        if key not in cache:
            if len(cache) > 16:
                cache.clear()
            cache[key] = self.kinematics.numeric(vals)
        return cache[key]

    def _value(self, raw, pv, path):
        e = self._parse(raw, self._param_names(), path)
        v = e.xreplace({sp.Symbol(k, real=True): x for k, x in pv.items()})
        try:
            return float(v)
        except TypeError:
            raise self._err(path, f"{raw!r} is not a number with the parameters given") from None

    def _initial(self, name):
        if name is None:
            if not self.initial_list:
                return InitialState()
            return next((s for s in self.initial_list if s.name == "default"), self.initial_list[0])
        for s in self.initial_list:
            if s.name == name:
                return s
        names = [s.name for s in self.initial_list]
        raise ModelError(f"mechanism {self.name!r}: no initial state {name!r}{_suggest(name, names)}"
                         f"; its initial states: {', '.join(names) or '(none)'}")

    def _assemble_q(self, given: dict, guess: dict, modes: dict, nk, where="assemble"):
        """Positions: Newton from the guess; the branch per `modes`; multi-start if needed."""
        kin = self.kinematics
        n = nk.n
        q0 = np.zeros(n)
        for k, v in guess.items():
            q0[kin.coord_index[k]] = v
        for k, v in given.items():
            q0[kin.coord_index[k]] = v
        free = [i for i in range(n) if kin.coordinates[i].name not in given]
        mode_joints = {}
        for jn, mode in modes.items():
            if jn not in self._joint_index:
                raise ModelError(f"{where}: assembly mode for {jn!r}: no joint of that name"
                                 f"{_suggest(jn, self._joint_index)}")
            i = self._joint_index[jn]
            if self.joints[i].type != "revolute":
                raise ModelError(f"{where}: assembly mode for {jn!r}: only revolute joints have "
                                 f"an elbow")
            nk.elbow_loop(i)
            mode_joints[i] = mode

        def mode_ok(q):
            bad = []
            for i, mode in mode_joints.items():
                s = nk.elbow(i, q)
                if abs(s) < 1e-12 * nk.length_scale ** 2 or (s > 0) != (mode == "elbow-up"):
                    bad.append(i)
            return bad

        rng = np.random.default_rng(12345)
        starts = [q0]
        tried = 0
        best = None
        while starts and tried < 80:
            start = starts.pop(0)
            tried += 1
            q, res, ok = nk.solve(start, free)
            if ok:
                bad = mode_ok(q)
                if not bad:
                    return q, res
                if best is None:
                    best = (q, res, bad)
                if tried < 8:
                    qr = q.copy()
                    for i in bad:
                        qr = nk.reflect_guess(i, qr)
                    starts.insert(0, qr)
            if not starts:
                qs = q0.copy()
                qs[free] = q0[free] + rng.uniform(-math.pi, math.pi, len(free))
                starts.append(qs)
        if best is not None:
            i = best[2][0]
            raise ModelError(
                f"{where}: no assembly with joint {self.joint_names[i]!r} "
                f"{mode_joints[i]} was found from {tried} starting points; the loop may not "
                f"close in that mode at the coordinates given (give a guess, or the other mode)")
        loops = ", ".join(f"`{lp.name}`" for lp in kin.loops)
        given_s = ", ".join(f"{k} = {v:g}" for k, v in given.items()) or "(none)"
        raise ModelError(
            f"{where}: the loops ({loops}) do not close at the coordinates given ({given_s}): "
            f"Newton found no assembly from {tried} starting points (smallest residual "
            f"{nk.solve(q0, free)[1]:.3g}); check the lengths and the given angles")

    def assemble(self, values: dict | None = None, *, params: dict | None = None,
                 assembly: dict | None = None, guess: dict | None = None,
                 initial: str | None = None) -> Assembly:
        """A consistent configuration from the coordinates given.

        Parameters
        ----------
        values : dict
            Coordinates (``crank_theta``, ``robot_x``), rates (``crank_omega``,
            ``robot_vx``) or spring/contact states (``q_knee``), numbers or
            expressions of parameters. Coordinates not given are solved from the
            loops (Newton); floating-base positions not given start at 0. Rates
            of given coordinates default to 0; the rates of solved coordinates
            follow from ``J qdot = 0``. Joint springs start at ``angle - rest``,
            contacts at ``point - anchor``.
        params : dict, optional
            Parameter overrides.
        assembly : dict, optional
            ``{joint: "elbow-up" | "elbow-down"}`` (see :mod:`leg_models.kinematics`).
        guess : dict, optional
            Starting values of coordinates for Newton (pick the branch near them).
        initial : str, optional
            Start from this named initial state (its values, modes and guess,
            updated by the arguments).

        Returns
        -------
        Assembly

        Raises
        ------
        ModelError
            Unknown names, no assembly, or coordinates that the loops leave undetermined.
        """
        st = self._initial(initial) if initial is not None or values is None else InitialState()
        where = f"mechanism {self.name!r}: assemble" + (f" ({self._where(st.path)})" if st.path else "")
        pv = self.param_values(params)
        nk = self.numeric(params)
        kin = self.kinematics
        raw = dict(st.values)
        raw.update(values or {})
        modes = dict(st.assembly)
        modes.update(assembly or {})
        graw = dict(st.guess)
        graw.update(guess or {})
        coord_names = {c.name for c in kin.coordinates}
        rate_of = {c.rate: c.name for c in kin.coordinates}
        cstates = self._c_states()
        given, rates, cvals = {}, {}, {}
        for k, v in raw.items():
            x = self._value(v, pv, f"{st.path}.{k}" if st.path else f"values.{k}")
            if k in coord_names:
                given[k] = x
            elif k in rate_of:
                rates[k] = x
            elif k in cstates:
                cvals[k] = x
            else:
                known = [*(c.name for c in kin.coordinates), *rate_of, *cstates]
                at = (self._where(f"{st.path}.{k}") if st.path and k in st.values and
                      k not in (values or {}) else where)
                raise ModelError(f"{at}: {k!r} is not a coordinate, rate or spring state of "
                                 f"{self.name!r}{_suggest(k, known)}; they are: {', '.join(known)}")
        gs = {}
        for k, v in graw.items():
            if k not in coord_names:
                at = self._where(f"{st.path}.guess.{k}") if k in st.guess else where
                raise ModelError(f"{at}: guess {k!r} is not a coordinate{_suggest(k, coord_names)}; "
                                 f"the coordinates: {', '.join(c.name for c in kin.coordinates)}")
            gs[k] = self._value(v, pv, f"{st.path}.guess.{k}")
        for r in kin.roots:  # floating bases start at the origin unless given
            for ax in "xy":
                given.setdefault(f"{r}_{ax}", 0.0)
        q, res = self._assemble_q(given, gs, modes, nk, where)
        free = [i for i, c in enumerate(kin.coordinates) if c.name not in given]
        J = nk.jac(q)
        if free:
            sv = np.linalg.svd(J[:, free], compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * max(1.0, sv[0] if sv.size else 1.0)))
            if rank < len(free):
                names = [kin.coordinates[i].name for i in free]
                raise ModelError(
                    f"{where}: under-determined: the loops fix {rank} of the {len(free)} "
                    f"coordinates not given ({', '.join(names)}); give {len(free) - rank} more of "
                    f"them (the independent ones are "
                    f"{', '.join(self.coordinate_choice.independent)})")
        # rates
        qd = np.zeros(nk.n)
        known_r = []
        for i, c in enumerate(kin.coordinates):
            if c.rate in rates:
                if i in free:
                    raise ModelError(
                        f"{where}: {c.rate!r} is the rate of {c.name!r}, which the loops solve; "
                        f"give the rates of the given coordinates instead")
                qd[i] = rates[c.rate]
            if i not in free:
                known_r.append(i)
        if free and nk.n_rows:
            rhs = -J[:, known_r] @ qd[known_r]
            sol, *_ = np.linalg.lstsq(J[:, free], rhs, rcond=None)
            qd[free] = sol
        coords = {c.name: float(q[i]) for i, c in enumerate(kin.coordinates)}
        ratesd = {c.rate: float(qd[i]) for i, c in enumerate(kin.coordinates)}
        # spring and contact states
        states = dict(coords)
        choice = self.coordinate_choice
        for c in kin.coordinates:
            if c.name in choice.independent:
                states[c.rate] = ratesd[c.rate]
        for k, (kind, part) in cstates.items():
            if k in cvals:
                states[k] = cvals[k]
            elif kind == "spring":
                j = self.joints[self._joint_index[part.joint]]
                a, b = j.a.split(".")[0], j.b.split(".")[0]
                ang = nk.angle(b, q) - nk.angle(a, q)
                states[k] = ang - self._value(part.rest, pv, f"{part.path}.rest")
            else:
                c, ax = part
                body, pt = c.point.split(".")
                p = nk.point(body, pt, q)
                if c.anchor is None:
                    states[k] = 0.0
                else:
                    anc = [self._value(c.anchor[i], pv, f"{c.path}.anchor[{i}]") for i in range(2)]
                    states[k] = float(p["xy".index(ax)] - anc["xy".index(ax)])
        found = {}
        for lp in kin.loops:
            for i, _ in lp.cycle:
                if i is not None and i >= 0 and self.joints[i].type == "revolute" \
                        and self.joint_names[i] not in found:
                    try:
                        s = nk.elbow(i, q)
                    except ModelError:
                        continue
                    found[self.joint_names[i]] = "elbow-up" if s > 0 else "elbow-down"
        return Assembly(coords, ratesd, states, float(res), found)

    def _c_states(self) -> dict:
        """``{state name: ("spring", Spring) | ("contact", (Contact, axis))}``."""
        out = {}
        for s, nm in zip(self.springs, self._names_of["springs"]):
            if s.joint is not None:
                out[s.state or f"q_{nm}"] = ("spring", s)
        for c, nm in zip(self.contacts, self._names_of["contacts"]):
            for ax in "xy":
                out[f"q_{nm}_{ax}"] = ("contact", (c, ax))
        return out

    def initial_state(self, name: str | None = None, params: dict | None = None) -> dict:
        """The states ``{name: value}`` of a named initial state, assembled (default: the default)."""
        return self.assemble(params=params, initial=self._initial(name).name
                             if self.initial_list else None).states

    @property
    def initial_state_names(self) -> tuple:
        return tuple(s.name for s in self.initial_list) or ("default",)

    def initial_states(self, params: dict | None = None) -> dict:
        """``{name: {state: value}}`` of every named initial state, assembled."""
        return {n: self.initial_state(n, params) for n in self.initial_state_names}

    def loop_residuals(self, x, params: dict | None = None, state_names=None) -> dict:
        """``{row: value}`` of every loop residual at the state `x` (dict, or array with names)."""
        kin = self.kinematics
        if isinstance(x, Mapping):
            d = dict(x)
        else:
            if state_names is None:
                raise ModelError(f"mechanism {self.name!r}: an array state needs `state_names`")
            x = np.asarray(x, dtype=float)
            d = dict(zip(state_names, x))
        missing = [c.name for c in kin.coordinates if c.name not in d]
        if missing:
            raise ModelError(f"mechanism {self.name!r}: the state lacks the coordinates {missing}")
        q = np.array([float(d[c.name]) for c in kin.coordinates])
        return self.numeric(params).residuals(q)

    def check_initial_state(self, x, params: dict | None = None, tol: float = 1e-9,
                            state_names=None) -> dict:
        """Refuse a state whose loops are open by more than `tol` (m, or rad for angle rows).

        Returns the residuals ``{row: value}`` when every one is within `tol`.

        Raises
        ------
        InconsistentInitialState
            Naming the loop, its bodies, the residual and what to do.
        """
        res = self.loop_residuals(x, params, state_names)
        if not res:
            return res
        row, worst = max(res.items(), key=lambda kv: abs(kv[1]))
        if abs(worst) > tol or not math.isfinite(worst):
            lp = next(lp for lp in self.kinematics.loops if row in lp.rows)
            unit = "rad" if row.endswith("_angle") else "m"
            raise InconsistentInitialState(
                f"mechanism {self.name!r}: the initial state does not close loop `{lp.name}` "
                f"(bodies {', '.join(lp.bodies)}): residual `{row}` = {worst:.3g} {unit} exceeds "
                f"the tolerance {tol:g}; assemble a consistent state (Mechanism.assemble, or a "
                f"named initial state of the model) instead of setting the angles by hand")
        return res

    # ------------------------------------------------------------------ the choice of states
    @cached_property
    def coordinate_choice(self) -> CoordinateChoice:
        """The independent coordinates (states) and dependent ones (see :func:`choose_coordinates`)."""
        kin = self.kinematics
        nk = self.numeric()
        st = self._initial(None)
        pv = self.param_values()
        given = {}
        coord_names = {c.name for c in kin.coordinates}
        for k, v in st.values.items():
            if k in coord_names:
                given[k] = self._value(v, pv, f"{st.path}.{k}")
        guess = {k: self._value(v, pv, f"{st.path}.guess.{k}") for k, v in st.guess.items()
                 if k in coord_names}
        for r in kin.roots:
            for ax in "xy":
                given.setdefault(f"{r}_{ax}", 0.0)
        where = f"mechanism {self.name!r}: the reference configuration" + (
            f" ({self._where(st.path)})" if st.path else "")
        if kin.loops:
            q, _ = self._assemble_q(given, guess, dict(st.assembly), nk, where)
        else:
            q = np.zeros(nk.n)
            for k, v in {**guess, **given}.items():
                q[kin.coord_index[k]] = v
        idx = kin.coord_index
        pref, forced = [], []
        for d in self.drivers:
            if d in idx:
                forced.append(idx[d])
            else:
                for c in kin.coordinates:
                    if c.body == d:
                        forced.append(idx[c.name])
        for r in kin.roots:
            pref += [idx[f"{r}_x"], idx[f"{r}_y"]]
        for tq in self.torques:
            if tq.body is not None:
                body = tq.body
            else:
                j = self.joints[self._joint_index[tq.joint]]
                b, a = j.b.split(".")[0], j.a.split(".")[0]
                rot = {x.name: x.rotates for x in self.bodies}
                body = b if rot.get(b) else a
            if f"{body}_theta" in idx:
                pref.append(idx[f"{body}_theta"])
        pref += list(range(nk.n))
        choice = choose_coordinates(nk, q, list(dict.fromkeys(pref)), grubler=self.grubler(),
                                    forced=forced,
                                    where=lambda i: self._where(self.joints[i].path),
                                    label=f"mechanism {self.name!r}")
        self._check_inertia(choice, nk, q)
        if choice.notes and choice.notes[-1].startswith("no choice stays regular"):
            warnings.warn(f"mechanism {self.name!r}: {'; '.join(choice.notes)}; the equations "
                          f"are singular where the dependent coordinates lock (see "
                          f"`coordinate_choice.notes`)", stacklevel=2)
        return choice

    def _check_inertia(self, choice, nk, q):
        """Every independent coordinate must move some mass (else M is singular)."""
        kin = self.kinematics
        idx = kin.coord_index
        ind = [idx[n] for n in choice.independent]
        dep = [idx[n] for n in choice.dependent]
        S = np.zeros((nk.n, len(ind)))
        S[ind, range(len(ind))] = 1.0
        if dep:
            J = nk.jac(q)
            S[dep] = -np.linalg.solve(J[:, dep], J[:, ind])
        pv = self.param_values()
        Mg = np.zeros((len(ind), len(ind)))
        for b in self.bodies:
            m = pv.get(f"{b.name}_m", pv.get(b.mass) if isinstance(b.mass, str) else None)
            if m is None:
                m = float(b.mass)
            _, Jc = nk.chain(b.name).eval(q, True)
            Mg += m * (Jc @ S).T @ (Jc @ S)
            if b.rotates:
                Ib = pv.get(f"{b.name}_J", pv.get(b.inertia) if isinstance(b.inertia, str) else None)
                if Ib is None:
                    Ib = float(b.inertia)
                row = S[idx[f"{b.name}_theta"]]
                Mg += Ib * np.outer(row, row)
        w, V = np.linalg.eigh(Mg)
        if w.size and w[0] <= 1e-12 * max(1.0, abs(w[-1])):
            k = int(np.argmax(np.abs(V[:, 0])))
            name = choice.independent[k]
            raise ModelError(
                f"mechanism {self.name!r}: under-constrained: the coordinate `{name}` moves no "
                f"mass (the bodies it moves are massless and have no inertia at the default "
                f"parameters), so the mass matrix is singular; give them mass or inertia, or "
                f"constrain the coordinate with a joint")

    # ------------------------------------------------------------------ the bond graph
    def _geo(self, expr):
        """An arm component as text for planar_body, its parameters renamed ``geo_<name>``."""
        e = sp.sympify(expr, strict=True)
        ren = {s: sp.Symbol(f"geo_{s.name}", real=True) for s in e.free_symbols}
        return contract_str(e.xreplace(ren)), {f"geo_{s.name}": s.name for s in e.free_symbols}

    def build_graph(self) -> BondGraph:
        """The bond graph of the mechanism, from :mod:`leg_models.rigid_body` modules.

        States: the independent coordinates' rates (the inertias of
        :attr:`coordinate_choice`), the joint springs' and contacts'
        deflections, then every coordinate (body angles, floating-base
        positions). The outputs that matter (loop residuals, the file's
        outputs) are not part of the graph: :meth:`outputs` gives them as
        expressions of the derived system's names, and :meth:`derive` adds them.
        """
        try:
            return self._build_graph()
        except BondGraphError as err:
            if isinstance(err, ModelError) and str(err).startswith(("mechanism", self.source or "\0")):
                raise
            raise ModelError(f"mechanism {self.name!r}: building its bond graph failed: {err}") from err

    def _build_graph(self) -> BondGraph:
        kin = self.kinematics
        choice = self.coordinate_choice
        ind = set(choice.independent)
        g = BondGraph(self.name, doc=self.description)
        derived = {}  # the parameters the mechanism makes for its bodies, with their units
        for b in self.bodies:
            derived[f"{b.name}_m"] = ("kg", f"mass of body {b.name!r}")
            derived[f"{b.name}_J"] = ("kg m^2", f"rotational inertia of body {b.name!r} about "
                                      "its centre of mass")
        derived["g"] = ("m/s^2", "gravity")
        for n, d in self.param_defaults.items():
            p = self.parameters.get(n)
            unit = p.unit if p else derived.get(n, ("", ""))[0]
            doc = p.doc if p else derived.get(n, ("", ""))[1]
            g.param(n, float(d) if sp.sympify(d, strict=True).is_number else d, unit=unit, doc=doc)
        for u in self.inputs:
            g.input(u)
        rot = {b.name: b.rotates for b in self.bodies}
        for b in self.bodies:
            bk = kin.bodies[b.name]
            m = b.mass if isinstance(b.mass, str) and b.mass in self.parameters else f"{b.name}_m"
            if b.rotates:
                geo_bind = {}
                pts = {}
                if not self._attached[b.name]:
                    raise self._err(b.path, f"body {b.name!r} is attached to nothing: no joint, "
                                    f"force, contact, point spring or damper uses its points")
                for p, (ax, ay) in bk["arms"].items():
                    if p not in self._attached[b.name]:
                        continue
                    sx, bx = self._geo(ax)
                    sy, by = self._geo(ay)
                    geo_bind.update(bx)
                    geo_bind.update(by)
                    pts[p] = (sx, sy)
                J = (b.inertia if isinstance(b.inertia, str) and b.inertia in self.parameters
                     else f"{b.name}_J")
                tr = tuple("state" if f"{b.name}_{ax}" in ind else "dependent" for ax in "xy")
                sub = planar_body(pts, geometry={k: 1.0 for k in geo_bind},
                                  rotation="state" if f"{b.name}_theta" in ind else "dependent",
                                  translation=tr, name=b.name)
                g.add_submodel(sub, b.name, params=dict(m=m, J=J, g="g", **geo_bind))
            else:
                tr = tuple("state" if f"{b.name}_{ax}" in ind else "dependent" for ax in "xy")
                g.add_submodel(point_mass(translation=tr, name=b.name), b.name,
                               params=dict(m=m, g="g"))
        for r in kin.roots:
            g.displacement(f"{r}_x", of=f"{r}.vx", doc=f"x of the centre of mass of {r!r}")
            g.displacement(f"{r}_y", of=f"{r}.vy", doc=f"y of the centre of mass of {r!r}")
        ns = self._quantities(g)

        def port(ref, ax):
            body, p = ref.split(".")
            return f"{body}.{p}_{ax}" if rot[body] else f"{body}.{ax}"

        # joints
        for i, j in enumerate(self.joints):
            jn = self.joint_names[i]
            a, b = j.a.split(".")[0], j.b.split(".")[0]
            if j.type == "revolute":
                if b == "ground" or a == "ground":
                    moving = j.a if b == "ground" else j.b
                    for ax in "xy":
                        g.add(Sf(f"{jn}_pin_{ax}", 0))
                        g.bond(f"{jn}_pin_{ax}", port(moving, ax))
                else:
                    for ax in "xy":
                        g.bond(port(j.a, ax), port(j.b, ax))
            else:
                self._prismatic(g, i, j, port, rot)
        # torques, springs and dampers on joints; body torques
        on_joint: dict = {}
        for s, nm in zip(self.springs, self._names_of["springs"]):
            if s.joint is not None:
                el = (C(nm, law=self._law(s.law, "q", s.path), state=s.state or f"q_{nm}")
                      if s.law is not None else
                      C(nm, stiffness=self._parse(s.stiffness, self._param_names(), f"{s.path}.stiffness"),
                        state=s.state or f"q_{nm}"))
                on_joint.setdefault(s.joint, []).append(el)
        for d, nm in zip(self.dampers, self._names_of["dampers"]):
            if d.joint is not None:
                el = (R(nm, law=self._law(d.law, "f", d.path)) if d.law is not None else
                      R(nm, self._parse(d.damping, self._param_names(), f"{d.path}.damping")))
                on_joint.setdefault(d.joint, []).append(el)
        for tq, nm in zip(self.torques, self._names_of["torques"]):
            expr = self._parse(tq.torque, ns, f"{tq.path}.torque")
            if tq.joint is not None:
                on_joint.setdefault(tq.joint, []).append(Se(nm, expr))
            else:
                g.add(Se(nm, expr))
                g.bond(nm, f"{tq.body}.omega")
        for jn, els in on_joint.items():
            j = self.joints[self._joint_index[jn]]
            a, b = j.a.split(".")[0], j.b.split(".")[0]
            ra, rb = rot.get(a, False), rot.get(b, False)
            if ra and rb:
                joint_torque(g, f"{a}.omega", f"{b}.omega", jn, els)
            elif rb:  # rel = omega_b
                for el in els:
                    g.add(el)
                    if el.kind == "Se":
                        g.bond(el.name, f"{b}.omega")
                    else:
                        g.bond(f"{b}.omega", el.name)
            else:  # rel = -omega_a
                g.add(Zero(f"{jn}_split"), One(f"{jn}_rel"))
                g.bond(f"{jn}_split", f"{a}.omega")
                g.bond(f"{jn}_split", f"{jn}_rel")
                for el in els:
                    g.add(el)
                    if el.kind == "Se":
                        g.bond(el.name, f"{jn}_rel")
                    else:
                        g.bond(f"{jn}_rel", el.name)
        # point springs, dampers and forces
        pn = self._param_names()
        for s, nm in zip(self.springs, self._names_of["springs"]):
            if s.between is not None:
                q = self._length(s.between, ns) - self._parse(s.rest, pn, f"{s.path}.rest")
                f = (self._law(s.law, "q", s.path).xreplace({LAW_SYMBOLS["q"]: q})
                     if s.law is not None else self._parse(s.stiffness, pn, f"{s.path}.stiffness") * q)
                self._line_force(g, nm, s.between, f, ns, port)
        for d, nm in zip(self.dampers, self._names_of["dampers"]):
            if d.between is not None:
                v = self._length_rate(d.between, ns)
                f = (self._law(d.law, "f", d.path).xreplace({LAW_SYMBOLS["f"]: v})
                     if d.law is not None else self._parse(d.damping, pn, f"{d.path}.damping") * v)
                self._line_force(g, nm, d.between, f, ns, port)
        for fo, nm in zip(self.forces, self._names_of["forces"]):
            for ax, raw in (("x", fo.fx), ("y", fo.fy)):
                e = self._parse(raw, ns, f"{fo.path}.f{ax}")
                if e != 0:
                    g.add(Se(f"{nm}_{ax}", e))
                    g.bond(f"{nm}_{ax}", port(fo.point, ax))
        # contacts
        for c, nm in zip(self.contacts, self._names_of["contacts"]):
            for ax in "xy":
                k = (C(f"{nm}_k{ax}", law=self._law(c.law, "q", c.path), state=f"q_{nm}_{ax}")
                     if c.law is not None else
                     C(f"{nm}_k{ax}", stiffness=self._parse(c.stiffness, pn, f"{c.path}.stiffness"),
                       state=f"q_{nm}_{ax}"))
                g.add(k)
                g.bond(port(c.point, ax), k.name)
                if c.damper_law is not None:
                    r = R(f"{nm}_c{ax}", law=self._law(c.damper_law, "f", c.path, "damper_law"))
                else:
                    damp = self._parse(c.damping if c.damping is not None else 0, pn,
                                       f"{c.path}.damping")
                    r = None if damp == 0 else R(f"{nm}_c{ax}", damp)
                if r is not None:
                    g.add(r)
                    g.bond(port(c.point, ax), r.name)
        _parts.build(self, g, ns, port)  # unilateral contacts and spring legs
        return g

    def _law(self, raw, var, path, field="law"):
        """A constitutive law: an expression of `var` (``q`` or ``f``) and the parameters."""
        names = dict(self._param_names(), **{var: LAW_SYMBOLS[var]})
        return self._parse(raw, names, f"{path}.{field}")

    def _pos(self, ref, ns):
        body, p = ref.split(".")
        pre = f"ground_{p}" if body == "ground" else f"{body}_{p}"
        return ns[f"{pre}_x"], ns[f"{pre}_y"]

    def _vel(self, ref, ns):
        body, p = ref.split(".")
        if body == "ground":
            return sp.S(0), sp.S(0)
        return ns[f"{body}_{p}_vx"], ns[f"{body}_{p}_vy"]

    def _length(self, pair, ns):
        (ax, ay), (bx, by) = self._pos(pair[0], ns), self._pos(pair[1], ns)
        return sp.sqrt((ax - bx) ** 2 + (ay - by) ** 2)

    def _length_rate(self, pair, ns):
        (ax, ay), (bx, by) = self._pos(pair[0], ns), self._pos(pair[1], ns)
        (avx, avy), (bvx, bvy) = self._vel(pair[0], ns), self._vel(pair[1], ns)
        L = sp.sqrt((ax - bx) ** 2 + (ay - by) ** 2)
        return ((ax - bx) * (avx - bvx) + (ay - by) * (avy - bvy)) / L

    def _line_force(self, g, nm, pair, f, ns, port):
        """The force of a spring or damper between two points: `f` > 0 pulls them together.

        On point ``a``: ``-f u``; on point ``b``: ``+f u``, with ``u`` the unit
        vector from ``b`` to ``a`` (a ground point takes no element).
        """
        (ax, ay), (bx, by) = self._pos(pair[0], ns), self._pos(pair[1], ns)
        L = sp.sqrt((ax - bx) ** 2 + (ay - by) ** 2)
        ux, uy = (ax - bx) / L, (ay - by) / L
        for side, ref, sign in (("a", pair[0], -1), ("b", pair[1], 1)):
            if ref.split(".")[0] == "ground":
                continue
            for axn, u in (("x", ux), ("y", uy)):
                name = f"{nm}_{side}{axn}"
                g.add(Se(name, sign * f * u))
                g.bond(name, port(ref, axn))

    def _prismatic(self, g, i, j, port, rot):
        """``omega_a = omega_b`` and ``n_b . (v_P - v_Q) - s omega_b = 0`` as bond-graph constraints."""
        kin = self.kinematics
        jn = self.joint_names[i]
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

    # ------------------------------------------------------------------ for the model abstraction
    @cached_property
    def _system(self):
        from bondgraph import derive

        s = derive(self.build_graph())
        named = self.output_expressions()
        clash = [k for k in named if k in s.outputs]
        if clash:
            raise ModelError(f"mechanism {self.name!r}: output {clash[0]!r} has the name of a "
                             f"bond output; rename it")
        return dataclasses.replace(s, outputs={**named, **s.outputs})

    def derive(self, *, hold: float | None = None):
        """The derived system ``M xdot = F`` with :meth:`outputs` added first (cached).

        With `hold` (1/s), stabilised against drift (see :meth:`stabilise`).
        """
        s = self._system
        return s if hold is None else self.stabilise(s, hold)

    @cached_property
    def _output_exprs(self) -> dict:
        ns = self._quantities(rates=True)
        out = {row: expr for row, expr in self.kinematics.constraints()}
        out.update(_parts.outputs(self, ns))
        for k, v in self.user_outputs.items():
            out[k] = self._parse(v, ns, f"outputs.{k}")
        return out

    def output_expressions(self) -> dict:
        """``{name: sympy expression}`` of :meth:`outputs`."""
        return dict(self._output_exprs)

    def outputs(self) -> dict:
        """``{name: expression text}``: the loop residuals (``loop_<joint>_x``, ...), then the
        file's outputs.

        The expressions use only the derived system's states, their rates
        ``<state>_dot``, parameters, inputs and ``t`` (velocities are written as
        time derivatives of the positions), so they can be added to any derived
        system of this mechanism, parsed by
        :func:`bondgraph.expressions.parse_expression`.
        """
        return {k: contract_str(v) for k, v in self._output_exprs.items()}

    def units(self) -> dict:
        """Units of the states and of :meth:`outputs` that have a fixed one."""
        out = {}
        for c in self.kinematics.coordinates:
            out[c.name] = "rad" if c.kind == "theta" else "m"
            out[c.rate] = "rad/s" if c.kind == "theta" else "m/s"
        for lp in self.kinematics.loops:
            for r in lp.rows:
                out[r] = "rad" if r.endswith("_angle") else "m"
        for k, (kind, _part) in self._c_states().items():
            out[k] = "rad" if kind == "spring" else "m"
        out.update(_parts.units(self))
        return out

    def events(self) -> dict:
        """``{name: {"expr": text, "terminal": bool, "direction": int}}``.

        The expression is in the derived system's names (as :meth:`outputs`),
        the form ``codegen.compile_model(system, events=...)`` and
        ``bondgraph.model.EventDef(**spec)`` take.
        """
        ns = self._quantities(rates=True)
        out = {e.name: {"expr": contract_str(self._parse(e.expression, ns,
                                                         f"{e.path}.expression")),
                        "terminal": e.terminal, "direction": e.direction}
               for e in self.event_list}
        for name, (expr, direction) in _parts.events(self, ns).items():
            out[name] = {"expr": contract_str(expr), "terminal": False, "direction": direction}
        return out

    def state_problems(self, x: dict, values: dict | None = None, tol: float = 1e-9) -> list:
        """The loops open by more than `tol` at the state `x`, one message each (none: ``[]``).

        `values` are parameter values (unknown names are ignored, so a model's
        full value dict can be passed). The shape of ``ModelSpec.state_check``.
        """
        params = self._known(values)
        res = self.loop_residuals(x, params)
        out = []
        for lp in self.kinematics.loops:
            for r in lp.rows:
                v = res[r]
                if not (abs(v) <= tol):
                    unit = "rad" if r.endswith("_angle") else "m"
                    out.append(f"loop `{lp.name}` (bodies {', '.join(lp.bodies)}) is open: "
                               f"`{r}` = {v:.3g} {unit} (tolerance {tol:g}); assemble the state "
                               f"(give the independent coordinates "
                               f"{', '.join(self.coordinate_choice.independent)} and let the "
                               f"loops place the others)")
        return out

    def complete_state(self, x: dict, values: dict | None = None, given=()) -> dict:
        """`x` with its coordinates solved so that every loop closes (``ModelSpec.assemble``).

        The coordinates in `given` are held; so are the other independent
        coordinates, as long as the loops leave room (a given dependent
        coordinate frees an independent one, the last first). The others are
        solved by Newton from their values in `x`, on the same branch (the
        assembly modes found at `x` are kept where `x` is closed). Rates of the
        held coordinates are taken from `x` (given ones as they are), the
        others follow from ``J qdot = 0``; the other states are left as they are.
        """
        params = self._known(values)
        kin = self.kinematics
        nk = self.numeric(params)
        coords = [c.name for c in kin.coordinates]
        missing = [c for c in coords if c not in x]
        if missing:
            raise ModelError(f"mechanism {self.name!r}: the state lacks the coordinates {missing}")
        given = set(given)
        held = [c for c in coords if c in given]
        dof = self.coordinate_choice.dof
        for c in self.coordinate_choice.independent:
            if c not in held and len(held) < dof:
                held.append(c)
        q0 = np.array([float(x[c]) for c in coords])
        modes = {}
        if max((abs(v) for v in nk.phi(q0)), default=0.0) < 1e-6 * nk.length_scale:
            for lp in kin.loops:
                for i, _ in lp.cycle:
                    if i is not None and i >= 0 and self.joints[i].type == "revolute":
                        try:
                            sgn = nk.elbow(i, q0)
                        except ModelError:
                            continue
                        modes.setdefault(self.joint_names[i],
                                         "elbow-up" if sgn > 0 else "elbow-down")
        values_in = {c: float(x[c]) for c in held}
        for c in kin.coordinates:
            if c.name in held and c.rate in x:
                values_in[c.rate] = float(x[c.rate])
        guess = {c: float(x[c]) for c in coords if c not in held}
        a = self.assemble(values_in, params=params, assembly=modes, guess=guess)
        out = dict(x)
        out.update({k: v for k, v in a.coordinates.items()})
        out.update({k: v for k, v in a.rates.items() if k in x})
        return out

    def undefined_at(self, x: dict, values: dict | None = None, t: float = 0.0) -> list:
        """The torque and force expressions that are not finite real numbers at the state `x`
        (``log(crank_theta)`` at ``crank_theta = 0``), one message each with its file, field
        and line (the shape of ``ModelSpec.diagnose``; used when a run fails at its start)."""
        ns = self._quantities(rates=True)
        vals = {**self._known(values), **{k: float(v) for k, v in x.items()}, "t": float(t)}
        fields = [(tq.torque, f"{tq.path}.torque") for tq in self.torques]
        for f in self.forces:
            fields += [(f.fx, f"{f.path}.fx"), (f.fy, f"{f.path}.fy")]
        out = []
        for raw, path in fields:
            try:
                e = self._parse(raw, ns, path)
                e = sp.sympify(e, strict=True)
                e = e.xreplace({s: vals[s.name] for s in e.free_symbols if s.name in vals})
                if e.free_symbols:  # needs a rate: not decided here
                    continue
                v = complex(sp.N(e, 17))
            except (ModelError, TypeError, ValueError, ZeroDivisionError, OverflowError):
                continue
            if not (math.isfinite(v.real) and math.isfinite(v.imag)) or \
                    abs(v.imag) > 1e-12 * max(abs(v.real), 1.0):
                shown = "not finite" if not math.isfinite(abs(v)) else f"{v.real:.6g}{v.imag:+.6g}i"
                out.append(f"{self._where(path)}: {str(raw)!r} is {shown} at the initial state")
        return out

    def _known(self, values):
        """The entries of `values` that are parameters of this mechanism."""
        return {k: float(v) for k, v in (values or {}).items() if k in self.param_defaults}

    def state_vector(self, states: dict, state_names) -> np.ndarray:
        """`states` (a dict) as a vector in the order `state_names` (e.g. ``model.state_names``)."""
        missing = [n for n in state_names if n not in states]
        if missing:
            raise ModelError(f"mechanism {self.name!r}: no value for the states {missing}")
        return np.array([states[n] for n in state_names], dtype=float)

    # ------------------------------------------------------------------ drift
    def stabilise(self, system, rate: float = 2.0, *, name: str = "loop_hold"):
        """A copy of `system` whose dependent coordinates are pulled back onto the loops.

        The kinematic rows of the dependent coordinates ``q_D`` become
        ``q_D' = w_D(x) - k J_D^-1 Phi(q)``: with ``J q' = 0`` satisfied exactly
        by the loop solve, ``Phi' = -k Phi``, so drift decays at the rate ``k``
        (1/s, the new parameter `name`, default `rate`; ``k = 0`` turns it off at
        run time). ``J_D^-1 Phi`` is solved symbolically by block-triangular
        Cramer's rule (:func:`~leg_models.kinematics.block_cramer`), so the only
        new denominators are the blocks of ``det J_D`` (the loop determinant).
        It changes the equations only, so every backend (numba, C, FMU) runs it.
        The dynamics are unchanged: only where the integrated angles sit on the
        loop.

        Cost and effect, measured on the four-bar example over 60 s at the
        default rtol 1e-6: the right-hand side evaluates ``Phi`` and a 2x2
        solve more, with no measurable cost (22,880 against 22,988
        evaluations, 3.5 ms against 4.0 ms for the run); the loop
        residual, which grows linearly without it (6.2e-8 m at 60 s, 5.7e-7 m
        at 600 s), stays bounded at 1.2e-8 m (mean 1e-9 m) with ``k = 2``.
        Larger ``k`` is not better with an explicit integrator: at ``k = 20``
        the residual stays near 1e-7 m (the stiff correction fights the step
        error control); keep ``k`` at a few per second.
        """
        choice = self.coordinate_choice
        if not choice.dependent:
            return system
        kin = self.kinematics
        rows = kin.constraints()
        Phi = sp.Matrix([e for _, e in rows])
        D = [kin.symbols[n] for n in choice.dependent]
        JD = Phi.jacobian(D)
        delta = block_cramer(JD, Phi, what=f"the loops of {self.name!r}")
        k = sp.Symbol(name, real=True)
        if k in system.params:
            raise ModelError(f"stabilise: the system already has a parameter {name!r}")
        idx = system.state_index
        F = sp.Matrix(system.F)
        for d, dl in zip(D, delta):
            i = idx.get(d.name)
            if i is None:
                raise ModelError(f"stabilise: {d.name!r} is not a state of {system.name!r}")
            if any(system.M[i, j] != (1 if i == j else 0) for j in range(system.n_states)):
                raise ModelError(f"stabilise: the row of {d.name!r} is not kinematic")
            F[i] = F[i] - k * dl
        defaults = dict(system.param_defaults)
        defaults[name] = float(rate)
        return dataclasses.replace(system, F=sp.ImmutableMatrix(F), params=system.params + (k,),
                                   param_defaults=defaults)

    def replace(self, **changes) -> "Mechanism":
        """A new mechanism with some constructor arguments changed (the others kept)."""
        own = {k: v for k, v in self.parameters.items() if k not in self._part_params}
        kw = dict(description=self.description, parameters=own, inputs=self.inputs,
                  gravity=self.gravity, ground=self.ground, bodies=self.bodies,
                  joints=self.joints, springs=self.springs, dampers=self.dampers,
                  torques=self.torques, forces=self.forces, contacts=self.contacts,
                  outputs=self.user_outputs, events=self.event_list,
                  initial_states=self.initial_list, parameter_sets=self.parameter_sets,
                  drivers=self.drivers, source=self.source, locations=self.locations,
                  unilateral_contacts=self.unilateral_contacts, spring_legs=self.spring_legs,
                  hybrid=self.hybrid_defs, sections=self.section_defs)
        name = changes.pop("name", self.name)
        unknown = [k for k in changes if k not in kw]
        if unknown:
            raise ModelError(f"Mechanism.replace: unknown argument {unknown[0]!r}"
                             f"{_suggest(unknown[0], kw)}")
        kw.update(changes)
        return Mechanism(name, **kw)

    def __repr__(self) -> str:
        return (f"Mechanism({self.name!r}, bodies={[b.name for b in self.bodies]}, "
                f"joints={list(self.joint_names)}, loops={[lp.name for lp in self.loops]})")
