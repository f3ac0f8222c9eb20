"""The bond graph of a mechanism, from the rigid-body modules of :mod:`mechanisms.rigid_body`.
"""

from __future__ import annotations

import sympy as sp

from bondgraph import BondGraph, C, One, R, Se, Zero
from bondgraph.errors import BondGraphError, ModelError
from bondgraph.expressions import contract_str
from bondgraph.graph import LAW_SYMBOLS

from . import contacts as _parts
from .rigid_body import joint_torque, planar_body, point_mass

__all__ = ["BuildMixin"]


class BuildMixin:
    """The bond-graph part of :class:`~mechanisms.mechanism.Mechanism`."""

    # ------------------------------------------------------------------ the bond graph
    def _geo(self, expr):
        """An arm component as text for planar_body, its parameters renamed ``geo_<name>``."""
        e = sp.sympify(expr, strict=True)
        ren = {s: sp.Symbol(f"geo_{s.name}", real=True) for s in e.free_symbols}
        return contract_str(e.xreplace(ren)), {f"geo_{s.name}": s.name for s in e.free_symbols}

    def build_graph(self) -> BondGraph:
        """The bond graph of the mechanism, from :mod:`mechanisms.rigid_body` modules.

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
            j.kind.build(self, g, i, j, port, rot)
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
