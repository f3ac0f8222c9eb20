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
  y, states ``q_<name>_x, q_<name>_y`` = point - anchor;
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
:mod:`mechanisms.kinematics`. :meth:`Mechanism.build_graph` makes the bond
graph from :mod:`mechanisms.rigid_body` modules; :meth:`Mechanism.outputs`
gives every loop's residuals (``loop_<joint>_x``, ...) and the file's outputs as
expressions of the derived system's states, rates and parameters, and
:meth:`Mechanism.derive` adds them to the derived system.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from functools import cached_property

import numpy as np
import sympy as sp

from bondgraph import BondGraph, derive
from bondgraph.errors import ModelError
from bondgraph.expressions import check_identifier, contract_str

from . import contacts as _parts
from .assembly import AssemblyMixin
from .build import BuildMixin
from .checks import CheckMixin
from .contacts import SpringLeg, UnilateralContact
from .kinematics import Kinematics, block_cramer
from .names import NamesMixin
from .parameters import ParameterMixin
from .parts import (
    Assembly,
    Body,
    Contact,
    Damper,
    Event,
    Force,
    InconsistentInitialState,
    InitialState,
    Joint,
    Parameter,
    Spring,
    Torque,
)
from .parts import suggest as _suggest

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



# ---------------------------------------------------------------------- the mechanism
class Mechanism(ParameterMixin, CheckMixin, NamesMixin, AssemblyMixin, BuildMixin):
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
        self.hybrid_defs = tuple(hybrid)      # mechanisms.hybrid_file.HybridDef
        self.section_defs = tuple(sections)   # mechanisms.hybrid_file.SectionDef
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

    # ------------------------------------------------------------------ symbolic pieces
    @cached_property
    def kinematics(self) -> Kinematics:
        """The kinematic tree, coordinates and loops (:class:`~mechanisms.kinematics.Kinematics`)."""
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
            joints.append(dict(name=self.joint_names[i], type=j.type, kind=j.kind, a=a, b=b,
                               axis=(axis[0] / norm, axis[1] / norm),
                               angle=self._parse(j.angle, ns, f"{j.path}.angle")))
        drivers = []
        for d in self.drivers:
            drivers.append(d if d in {b.name for b in self.bodies} else d.rsplit("_", 1)[0])
        return Kinematics(bodies, ground, joints, drivers,
                          where=lambda i: self._where(self.joints[i].path))

    @property
    def loops(self):
        """The loops (:class:`~mechanisms.kinematics.Loop`), named after their closing joints."""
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
        lost = sum(j["kind"].freedoms_removed(kin, j) for j in kin.joints)
        return sum(3 if b.rotates else 2 for b in self.bodies) - lost

    # ------------------------------------------------------------------ for the model abstraction
    @cached_property
    def _system(self):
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
        Cramer's rule (:func:`~mechanisms.kinematics.block_cramer`), so the only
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
