"""The names an expression of a mechanism may use (angles, positions, velocities, joint
angles and slides, parameters, inputs, ``t``), built on first use.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import sympy as sp

from bondgraph import BondGraph
from bondgraph.errors import ModelError
from bondgraph.graph import T

from . import contacts as _parts

__all__ = ["NamesMixin"]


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



class NamesMixin:
    """The names part of :class:`~mechanisms.mechanism.Mechanism`."""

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
            j.kind.names(kin, i, jn, a, b, rot, put, vel)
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
