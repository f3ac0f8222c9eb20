"""The checks of a mechanism's parts against each other: names, references, expressions.

Every error names the part, its field and its line in the model file and what to change.
"""

from __future__ import annotations

import math

from bondgraph.errors import ModelError
from bondgraph.graph import LAW_SYMBOLS

from . import contacts as _parts
from .hybrid_file import validate as validate_hybrid
from .joints import JOINT_TYPES
from .kinematics import MODES
from .parts import (
    Parameter,
)
from .parts import is_num as _is_num
from .parts import suggest as _suggest

__all__ = ["CheckMixin"]


class CheckMixin:
    """The checking part of :class:`~mechanisms.mechanism.Mechanism` (run by its constructor)."""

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
            if j.type not in JOINT_TYPES:
                raise self._err(f"{j.path}.type", f"unknown joint type {j.type!r}; use "
                                + " or ".join(f'"{t}"' for t in JOINT_TYPES))
            j.kind.check(self, j, a, b)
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
        # the unilateral parts: their outputs, events and parameters (mechanisms.contacts)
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
        if not j.kind.has_angle:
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
