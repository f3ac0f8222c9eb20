"""Position level of a planar mechanism: kinematic tree, loop constraints, assembly.

Coordinates ``q``
    every rotating body's angle ``<body>_theta`` (of its body x axis, from the
    world +x axis), and the centre-of-mass position ``<body>_x, <body>_y`` of
    the root body of every group of bodies that revolute joints do not connect
    to the ground (a floating base).

Tree and loops
    Revolute joints are taken in declaration order; a joint that joins two
    bodies not yet connected (the ground counts as a body) is a tree edge, a
    joint that joins two bodies already connected closes a loop named after
    it. Prismatic joints always close a loop. The root of a floating group is
    its first body listed among the drivers, else its first body.

Positions
    Every point is a chain ``p = r_root + sum_k R(theta_k) v_k`` over the tree
    path from its root: ``r_root`` is 0 (the ground) or ``(x, y)`` of the
    floating root, ``v_k`` are body-frame vectors (expressions of the
    parameters), ``R`` the rotation. Hence ``d p / d theta_k = perp(R(theta_k) v_k)``
    with ``perp(x, y) = (-y, x)``.

Constraints ``Phi(q) = 0`` (two rows per loop)
    revolute joint ``a.P``-``b.Q``: ``p(a.P) - p(b.Q)`` (metres);
    prismatic joint (point ``a.P`` on the line through ``b.Q`` along the unit
    axis ``t`` of ``b``'s frame, ``n = R(theta_b) perp(t)``):
    ``n . (p(a.P) - p(b.Q))`` (metres) and ``theta_a - theta_b - angle`` (rad).
    The velocity constraints are ``J(q) qdot = 0`` with ``J = dPhi/dq``.

Assembly
    Newton (Levenberg-Marquardt, then plain Newton to machine precision) on
    ``Phi`` for the coordinates not given. The branch of a loop is chosen by a
    guess or by an assembly mode at a revolute joint ``C`` of the loop:
    ``"elbow-up"`` when ``C`` lies to the left of the directed line from ``A``
    to ``B`` (``cross(B - A, C - A) > 0``), ``"elbow-down"`` when to the right;
    ``A`` is the other joint of ``C``'s body ``a`` on the loop, ``B`` the other
    joint of ``C``'s body ``b``. When the line ``A -> B`` points along +x,
    elbow-up puts ``C`` above it.

Choice of the independent coordinates (the states)
    See :func:`choose_coordinates`: drivers, then floating-base positions, then
    the angles of bodies a torque drives, then body declaration order, each
    kept only if the others can still be solved from the loops, and the whole
    choice kept only if the dependent block of ``J`` stays regular along a full
    revolution of each independent angle wherever the mechanism itself is
    regular.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .coordinates import CoordinateChoice, block_cramer, choose_coordinates
from .numeric import NumericKinematics, SweepResult

__all__ = [
    "Coordinate",
    "Loop",
    "Kinematics",
    "NumericKinematics",
    "CoordinateChoice",
    "SweepResult",
    "choose_coordinates",
    "block_cramer",
    "MODES",
]

#: the assembly modes of a revolute joint
MODES = ("elbow-up", "elbow-down")


def _perp(v):
    return (-v[1], v[0])


@dataclass(frozen=True)
class Coordinate:
    """One position coordinate: ``name`` (its state), ``kind`` (theta, x, y), ``body``, ``rate``."""

    name: str
    kind: str
    body: str
    rate: str


@dataclass(frozen=True)
class Loop:
    """A closed loop of the mechanism, named after the joint that closes it.

    Attributes
    ----------
    name : str
        The closing joint's name.
    joint : int
        Its index among the joints.
    kind : {"revolute", "prismatic"}
    rows : tuple of str
        Names of its two residual outputs: ``loop_<name>_x``, ``loop_<name>_y``
        (revolute, metres) or ``loop_<name>_n`` (metres), ``loop_<name>_angle`` (rad).
    bodies : tuple of str
        The bodies around the loop in order (``ground`` included).
    cycle : tuple of (int, str)
        ``(joint index, body after it)`` around the loop, starting at the closing joint.
    """

    name: str
    joint: int
    kind: str
    rows: tuple
    bodies: tuple
    cycle: tuple


@dataclass(frozen=True)
class _Chain:
    """``p = sum(sign * r_root) + sum R(angle(body)) v`` with symbolic vectors (body None: ground)."""

    roots: tuple  # ((floating root body, sign), ...)
    terms: tuple  # ((body | None, (vx, vy)), ...)

    def minus(self, other: "_Chain") -> "_Chain":
        rs: dict = {}
        for r, sg in self.roots + tuple((r, -sg) for r, sg in other.roots):
            rs[r] = rs.get(r, 0) + sg
        merged: dict = {}
        for body, v in self.terms + tuple((b, (-v[0], -v[1])) for b, v in other.terms):
            a = merged.get(body, (sp.S(0), sp.S(0)))
            merged[body] = (a[0] + v[0], a[1] + v[1])
        terms = tuple((b, v) for b, v in merged.items() if v != (0, 0))
        return _Chain(tuple((r, sg) for r, sg in rs.items() if sg), terms)


class Kinematics:
    """The symbolic position level of a mechanism (built by :class:`~mechanisms.mechanism.Mechanism`).

    Parameters
    ----------
    bodies : list of dict
        ``name``, ``rotates`` (bool), ``angle`` (sympy, the fixed angle of a
        non-rotating body), ``arms`` (point -> (x, y) sympy, from the centre of mass).
    ground : dict of str -> (sympy, sympy)
        Ground points (world frame).
    joints : list of dict
        ``name``, ``type``, ``a`` and ``b`` (body, point), ``axis`` (unit vector,
        sympy, prismatic), ``angle`` (sympy, prismatic).
    drivers : list of str
        Bodies preferred as roots of floating groups.
    where : callable (index) -> str
        The location of joint `index` for messages.
    """

    def __init__(self, bodies, ground, joints, drivers=(), where=None):
        self.bodies = {b["name"]: b for b in bodies}
        self.body_order = [b["name"] for b in bodies]
        self.ground = dict(ground)
        self.joints = list(joints)
        self._where = where or (lambda i: f"joint {self.joints[i]['name']!r}")
        # ---- union-find over revolute joints in declaration order
        parent = {n: n for n in ["ground", *self.body_order]}

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        tree_edges, closures = [], []
        for i, j in enumerate(self.joints):
            if j["kind"].always_closes:
                closures.append(i)
                continue
            ra, rb = find(j["a"][0]), find(j["b"][0])
            if ra == rb:
                closures.append(i)
            else:
                parent[ra] = rb
                tree_edges.append(i)
        self.tree_edges = tuple(tree_edges)
        self.closures = tuple(closures)
        # ---- roots and orientation (breadth first from each root)
        adj: dict = {n: [] for n in parent}
        for i in tree_edges:
            j = self.joints[i]
            adj[j["a"][0]].append((i, j["b"][0]))
            adj[j["b"][0]].append((i, j["a"][0]))
        self.parent_edge: dict = {}  # body -> (joint index, parent body, parent point, own point)
        self.roots: list = []  # floating roots
        seen = {"ground"}
        drivers = [d for d in drivers if d in self.bodies]

        def bfs(start, members):
            q = [start]
            while q:
                u = q.pop(0)
                members.append(u)
                for i, v in adj[u]:
                    if v in seen:
                        continue
                    seen.add(v)
                    j = self.joints[i]
                    own = j["a"] if j["a"][0] == v else j["b"]
                    oth = j["b"] if own is j["a"] else j["a"]
                    self.parent_edge[v] = (i, u, oth[1], own[1])
                    q.append(v)

        bfs("ground", [])
        for name in self.body_order:
            if name in seen:
                continue
            comp = self._component(name, adj)
            root = next((d for d in drivers if d in comp), None) or next(
                b for b in self.body_order if b in comp)
            seen.add(root)
            self.roots.append(root)
            bfs(root, [])
        # ---- coordinates
        coords = []
        for name in self.body_order:
            b = self.bodies[name]
            if name in self.roots:
                coords.append(Coordinate(f"{name}_x", "x", name, f"{name}_vx"))
                coords.append(Coordinate(f"{name}_y", "y", name, f"{name}_vy"))
            if b["rotates"]:
                coords.append(Coordinate(f"{name}_theta", "theta", name, f"{name}_omega"))
        self.coordinates = tuple(coords)
        self.coord_index = {c.name: i for i, c in enumerate(coords)}
        self.symbols = {c.name: sp.Symbol(c.name, real=True) for c in coords}
        # ---- loops
        loops = []
        for i in closures:
            j = self.joints[i]
            rows = j["kind"].loop_rows(self, j)
            cycle = self._cycle(i)
            loops.append(Loop(j["name"], i, j["type"], rows, tuple(b for _, b in cycle), cycle))
        self.loops = tuple(loops)

    # ------------------------------------------------------------------ structure
    @staticmethod
    def _component(start, adj):
        comp, stack = {start}, [start]
        while stack:
            u = stack.pop()
            for _, v in adj[u]:
                if v not in comp:
                    comp.add(v)
                    stack.append(v)
        return comp

    def _path_to_root(self, body):
        """``[(parent joint, body), ...]`` from `body` up to the ground.

        The parent joint of the ground is None; a floating root hangs from the
        ground by the virtual joint -1 (its free coordinates).
        """
        out = []
        while body in self.parent_edge:
            i, par, _, _ = self.parent_edge[body]
            out.append((i, body))
            body = par
        if body != "ground":
            out.append((-1, body))
        out.append((None, "ground"))
        return out

    def _cycle(self, closing):
        """``((joint, body after it), ...)`` around the loop closed by `closing`."""
        j = self.joints[closing]
        pa = self._path_to_root(j["a"][0])
        pb = self._path_to_root(j["b"][0])
        bodies_b = [b for _, b in pb]
        lca = next(b for _, b in pa if b in bodies_b)
        ka = [b for _, b in pa].index(lca)
        kb = bodies_b.index(lca)
        cycle = [(closing, j["b"][0])]
        # up from body b to the common ancestor: joint pb[k] leads to the body pb[k + 1]
        cycle += [(pb[k][0], pb[k + 1][1]) for k in range(kb)]
        # down from the common ancestor to body a
        cycle += [(pa[k][0], pa[k][1]) for k in reversed(range(ka))]
        return tuple(cycle)

    # ------------------------------------------------------------------ chains
    def angle(self, body):
        """The body's angle: its coordinate symbol, or the fixed angle (ground: 0)."""
        if body == "ground" or body is None:
            return sp.S(0)
        b = self.bodies[body]
        return self.symbols[f"{body}_theta"] if b["rotates"] else b["angle"]

    def com_chain(self, body) -> _Chain:
        if body in self.roots:
            return _Chain(((body, 1),), ())
        i, par, ppt, own = self.parent_edge[body]
        base = self.point_chain(par, ppt)
        arm = self.bodies[body]["arms"][own]
        return _Chain(base.roots, base.terms + ((body, (-arm[0], -arm[1])),))

    def point_chain(self, body, point) -> _Chain:
        if body == "ground":
            return _Chain((), ((None, self.ground[point]),))
        c = self.com_chain(body)
        arm = self.bodies[body]["arms"][point]
        return _Chain(c.roots, c.terms + ((body, arm),))

    def position(self, chain: _Chain):
        """The world position ``(x, y)`` of a chain as sympy expressions."""
        x, y = sp.S(0), sp.S(0)
        for root, sign in chain.roots:
            x += sign * self.symbols[f"{root}_x"]
            y += sign * self.symbols[f"{root}_y"]
        for body, (vx, vy) in chain.terms:
            a = self.angle(body)
            if a == 0:
                x += vx
                y += vy
            else:
                c, s = sp.cos(a), sp.sin(a)
                x += c * vx - s * vy
                y += s * vx + c * vy
        return x, y

    def point(self, body, point):
        return self.position(self.point_chain(body, point))

    def com(self, body):
        return self.position(self.com_chain(body))

    def _prismatic_parts(self, j):
        ab, bb = j["a"][0], j["b"][0]
        d = self.point_chain(ab, j["a"][1]).minus(self.point_chain(bb, j["b"][1]))
        t = j["axis"]
        n_loc = _perp(t)
        th_b = self.angle(bb)
        return d, n_loc, th_b

    def constraints(self):
        """``[(row name, sympy expression), ...]``: ``Phi(q)``, two rows per loop."""
        out = []
        for lp in self.loops:
            j = self.joints[lp.joint]
            out += j["kind"].constraints(self, j, lp.rows)
        return out

    def slide(self, j):
        """Prismatic joint: ``s = t_b . (p(a.P) - p(b.Q))``, the position along the axis."""
        d, n_loc, th_b = self._prismatic_parts(j)
        x, y = self.position(d)
        t = j["axis"]
        c, s = sp.cos(th_b), sp.sin(th_b)
        tx, ty = c * t[0] - s * t[1], s * t[0] + c * t[1]
        return tx * x + ty * y

    # ------------------------------------------------------------------ numbers
    def numeric(self, values: dict) -> "NumericKinematics":
        """The numeric kinematics for parameter values ``{symbol name: float}``."""
        return NumericKinematics(self, values)

