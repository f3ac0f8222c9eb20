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

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from bondgraph.errors import ModelError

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
    """The symbolic position level of a mechanism (built by :class:`~leg_models.mechanism.Mechanism`).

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
            if j["type"] != "revolute":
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
            if j["type"] == "revolute":
                rows = (f"loop_{j['name']}_x", f"loop_{j['name']}_y")
            elif self._prismatic_turns(j):
                rows = (f"loop_{j['name']}_n", f"loop_{j['name']}_angle")
            else:  # neither side rotates: the angle is held by construction
                rows = (f"loop_{j['name']}_n",)
            cycle = self._cycle(i)
            loops.append(Loop(j["name"], i, j["type"], rows, tuple(b for _, b in cycle), cycle))
        self.loops = tuple(loops)

    # ------------------------------------------------------------------ structure
    def _prismatic_turns(self, j) -> bool:
        """Whether a side of prismatic joint `j` rotates (then its relative angle is a row)."""
        return any(side[0] != "ground" and self.bodies[side[0]]["rotates"] for side in (j["a"], j["b"]))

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
            if j["type"] == "revolute":
                d = self.point_chain(*j["a"]).minus(self.point_chain(*j["b"]))
                x, y = self.position(d)
                out += [(lp.rows[0], x), (lp.rows[1], y)]
            else:
                d, n_loc, th_b = self._prismatic_parts(j)
                x, y = self.position(d)
                c, s = sp.cos(th_b), sp.sin(th_b)
                nx, ny = c * n_loc[0] - s * n_loc[1], s * n_loc[0] + c * n_loc[1]
                out.append((lp.rows[0], nx * x + ny * y))
                if len(lp.rows) == 2:
                    out.append((lp.rows[1], self.angle(j["a"][0]) - th_b - j["angle"]))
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


def _num(expr, subs, what):
    v = sp.sympify(expr, strict=True).xreplace(subs)
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: {expr} does not evaluate to a number with the parameters "
                         f"given (free symbols {sorted(str(s) for s in v.free_symbols)})") from None
    if not math.isfinite(f):
        raise ModelError(f"{what}: {expr} evaluates to {f} with the parameters given")
    return f


class _NChain:
    """A chain with numbers: angle source per term (coordinate index or -1 with a fixed angle)."""

    __slots__ = ("roots", "idx", "ang", "vx", "vy")

    def __init__(self, kin, nk, chain):
        self.roots = [(kin.coord_index[f"{r}_x"], kin.coord_index[f"{r}_y"], float(sg))
                      for r, sg in chain.roots]
        idx, ang, vx, vy = [], [], [], []
        for body, v in chain.terms:
            if body is not None and kin.bodies[body]["rotates"]:
                idx.append(kin.coord_index[f"{body}_theta"])
                ang.append(0.0)
            else:
                idx.append(-1)
                ang.append(0.0 if body is None else nk.fixed_angle[body])
            vx.append(nk.value(v[0]))
            vy.append(nk.value(v[1]))
        self.idx = np.array(idx, dtype=np.int64)
        self.ang = np.array(ang)
        self.vx = np.array(vx)
        self.vy = np.array(vy)

    def eval(self, q, jac=False):
        a = np.where(self.idx >= 0, q[np.maximum(self.idx, 0)], self.ang) if len(self.idx) else self.ang
        c, s = np.cos(a), np.sin(a)
        tx = c * self.vx - s * self.vy
        ty = s * self.vx + c * self.vy
        x, y = tx.sum(), ty.sum()
        for ix, iy, sg in self.roots:
            x += sg * q[ix]
            y += sg * q[iy]
        if not jac:
            return np.array([x, y])
        J = np.zeros((2, q.shape[0]))
        m = self.idx >= 0
        np.add.at(J[0], self.idx[m], -ty[m])
        np.add.at(J[1], self.idx[m], tx[m])
        for ix, iy, sg in self.roots:
            J[0, ix] += sg
            J[1, iy] += sg
        return np.array([x, y]), J


@dataclass(frozen=True)
class SweepResult:
    """Configurations along a sweep of one coordinate (the others independent ones held).

    Attributes
    ----------
    values : ndarray
        The swept coordinate's values reached.
    q : ndarray, shape (n, n_coords)
        The assembled configurations.
    complete : bool
        Whether the sweep covered its whole span (a full revolution by default).
    limit : float or None
        Where assembly stopped (located by bisection), when not complete.
    """

    values: np.ndarray
    q: np.ndarray
    complete: bool
    limit: float | None = None


class NumericKinematics:
    """Numbers for :class:`Kinematics` at fixed parameter values: ``Phi``, ``J``, assembly, sweeps."""

    def __init__(self, kin: Kinematics, values: dict):
        self.kin = kin
        self.subs = {sp.Symbol(k, real=True): float(v) for k, v in values.items()}
        self.fixed_angle = {n: self.value(b["angle"]) for n, b in kin.bodies.items()
                            if not b["rotates"]}
        self.n = len(kin.coordinates)
        self._chains: dict = {}
        rows = []
        self.offsets = []
        off = 0
        for lp in kin.loops:
            self.offsets.append(off)
            off += len(lp.rows)
            j = kin.joints[lp.joint]
            if j["type"] == "revolute":
                d = kin.point_chain(*j["a"]).minus(kin.point_chain(*j["b"]))
                rows.append(("rev", _NChain(kin, self, d)))
            else:
                d, n_loc, _ = kin._prismatic_parts(j)
                bb, ab = j["b"][0], j["a"][0]
                nl = np.array([self.value(n_loc[0]), self.value(n_loc[1])])
                ib = kin.coord_index.get(f"{bb}_theta", -1)
                ia = kin.coord_index.get(f"{ab}_theta", -1)
                fb = self.fixed_angle.get(bb, 0.0)
                fa = self.fixed_angle.get(ab, 0.0)
                rows.append(("pri", _NChain(kin, self, d), nl, ib, fb, ia, fa,
                             self.value(j["angle"]), len(lp.rows) == 2))
        self._rows = rows
        self.n_rows = off
        lens = [abs(self.value(v)) for b in kin.bodies.values() for a in b["arms"].values() for v in a]
        lens += [abs(self.value(v)) for p in kin.ground.values() for v in p]
        self.length_scale = max([1e-3, *lens])

    def value(self, expr) -> float:
        return _num(expr, self.subs, "mechanism geometry")

    def chain(self, body, point=None) -> _NChain:
        key = (body, point)
        if key not in self._chains:
            ch = self.kin.com_chain(body) if point is None else self.kin.point_chain(body, point)
            self._chains[key] = _NChain(self.kin, self, ch)
        return self._chains[key]

    def point(self, body, point, q):
        return self.chain(body, point).eval(np.asarray(q, dtype=float))

    def com(self, body, q):
        return self.chain(body).eval(np.asarray(q, dtype=float))

    def angle(self, body, q):
        if body == "ground":
            return 0.0
        i = self.kin.coord_index.get(f"{body}_theta")
        return float(q[i]) if i is not None else self.fixed_angle[body]

    # -- Phi and J
    def phi(self, q, jac=False):
        q = np.asarray(q, dtype=float)
        r = np.zeros(self.n_rows)
        J = np.zeros((self.n_rows, self.n)) if jac else None
        for k, row in enumerate(self._rows):
            o = self.offsets[k]
            if row[0] == "rev":
                if jac:
                    p, Jp = row[1].eval(q, True)
                    J[o:o + 2] = Jp
                else:
                    p = row[1].eval(q)
                r[o:o + 2] = p
            else:
                _, ch, nl, ib, fb, ia, fa, off, turns = row
                tb = q[ib] if ib >= 0 else fb
                ta = q[ia] if ia >= 0 else fa
                c, s = math.cos(tb), math.sin(tb)
                nv = np.array([c * nl[0] - s * nl[1], s * nl[0] + c * nl[1]])
                if jac:
                    d, Jd = ch.eval(q, True)
                    J[o] = nv @ Jd
                    if ib >= 0:
                        J[o, ib] += np.array([-nv[1], nv[0]]) @ d
                    if turns and ia >= 0:
                        J[o + 1, ia] += 1.0
                    if turns and ib >= 0:
                        J[o + 1, ib] -= 1.0
                else:
                    d = ch.eval(q)
                r[o] = nv @ d
                if turns:
                    r[o + 1] = ta - tb - off
        return (r, J) if jac else r

    def jac(self, q):
        return self.phi(q, jac=True)[1]

    def residuals(self, q) -> dict:
        """``{row name: value}`` of every loop constraint at `q`."""
        r = self.phi(q)
        names = [n for lp in self.kin.loops for n in lp.rows]
        return dict(zip(names, r))

    # -- solving
    def solve(self, q0, free, *, tol=None, max_iter=60):
        """Solve ``Phi = 0`` for the coordinates `free` (indices), the others held at `q0`.

        Returns ``(q, residual, ok)``: Levenberg-Marquardt from `q0`, polished by
        Newton (least-squares steps) until ``|Phi| < tol`` (default
        ``1e-13 * length scale``) or no progress.
        """
        from scipy.optimize import least_squares

        tol = 1e-13 * self.length_scale if tol is None else tol
        q = np.array(q0, dtype=float)
        free = np.asarray(free, dtype=np.int64)
        if self.n_rows == 0:
            return q, 0.0, True
        if free.size == 0:
            r = self.phi(q)
            res = float(np.max(np.abs(r)))
            return q, res, res <= tol

        def fun(u):
            qq = q.copy()
            qq[free] = u
            return self.phi(qq)

        def jac(u):
            qq = q.copy()
            qq[free] = u
            return self.jac(qq)[:, free]

        r0 = self.phi(q)
        if np.max(np.abs(r0)) > tol:
            method = "lm" if self.n_rows >= free.size else "trf"
            try:
                sol = least_squares(fun, q[free], jac=jac, method=method, xtol=1e-15,
                                    ftol=1e-15, gtol=1e-15, max_nfev=200 * (free.size + 1))
                q[free] = sol.x
            except (ValueError, np.linalg.LinAlgError):
                pass
        best = float(np.max(np.abs(self.phi(q))))
        for _ in range(max_iter):
            if best <= tol:
                break
            r, J = self.phi(q, jac=True)
            step, *_ = np.linalg.lstsq(J[:, free], -r, rcond=None)
            qn = q.copy()
            qn[free] += step
            rn = float(np.max(np.abs(self.phi(qn))))
            if not np.isfinite(rn) or rn >= best:
                break
            q, best = qn, rn
        return q, best, best <= tol

    def elbow(self, joint: int, q, loop: Loop | None = None) -> float:
        """``cross(B - A, C - A)`` of revolute joint `joint` on its first loop (> 0: elbow-up)."""
        A, B, C = self._elbow_points(joint, q, loop)
        return float((B[0] - A[0]) * (C[1] - A[1]) - (B[1] - A[1]) * (C[0] - A[0]))

    def elbow_loop(self, joint: int) -> Loop:
        for lp in self.kin.loops:
            if any(i == joint for i, _ in lp.cycle):
                return lp
        raise ModelError(f"{self.kin._where(joint)}: the joint is on no closed loop, so it has no "
                         f"assembly mode; give modes only for joints of a loop")

    def _joint_point_on(self, i, body, q):
        if i is None or i < 0:
            raise ModelError(
                "an assembly mode needs the joints on both sides of the elbow, but this loop "
                "passes through a floating base there; give a guess for the angles instead")
        j = self.kin.joints[i]
        side = j["a"] if j["a"][0] == body else j["b"]
        return self.point(side[0], side[1], q)

    def _elbow_points(self, joint, q, loop=None):
        lp = loop or self.elbow_loop(joint)
        cyc = list(lp.cycle)  # (joint, body after)
        k = next(n for n, (i, _) in enumerate(cyc) if i == joint)
        body_after = cyc[k][1]
        body_before = cyc[k - 1][1]
        next_joint = cyc[(k + 1) % len(cyc)][0]
        prev_joint = cyc[k - 1][0]
        j = self.kin.joints[joint]
        C = self.point(j["a"][0], j["a"][1], q)
        P_before = self._joint_point_on(prev_joint, body_before, q)
        P_after = self._joint_point_on(next_joint, body_after, q)
        if j["a"][0] == body_before:
            return P_before, P_after, C
        return P_after, P_before, C

    def reflect_guess(self, joint: int, q):
        """`q` with the two bodies of `joint` mirrored across the line between their other joints."""
        A, B, C = self._elbow_points(joint, q)
        phi = math.atan2(B[1] - A[1], B[0] - A[0])
        q = np.array(q, dtype=float)
        j = self.kin.joints[joint]
        for side in (j["a"], j["b"]):
            body = side[0]
            i = self.kin.coord_index.get(f"{body}_theta")
            if i is None:
                continue
            # mirror the body's orientation across the line: theta' = 2 phi - theta
            # (positions follow from Newton)
            q[i] = 2 * phi - q[i]
        return q

    def singular_values(self, q, cols=None):
        J = self.jac(q)
        if cols is not None:
            J = J[:, cols]
        if J.size == 0:
            return np.zeros(0)
        return np.linalg.svd(J, compute_uv=False)

    def sweep(self, q_ref, coord: int, held, *, n: int = 72, span: float = 2 * math.pi,
              locate: bool = True) -> SweepResult:
        """Assemble along ``q[coord] = q_ref[coord] + s``, ``s`` in ``[0, span]``, by continuation.

        `held` are the other coordinate indices kept at their `q_ref` values; the
        rest are solved. Where assembly fails, the limit is located by bisection.
        """
        held = set(int(h) for h in held) | {int(coord)}
        free = [i for i in range(self.n) if i not in held]
        q = np.array(q_ref, dtype=float)
        x0 = q[coord]
        vals, qs = [x0], [q.copy()]
        steps = np.linspace(0.0, span, n + 1)[1:]
        prev_s = 0.0
        for s in steps:
            qn = q.copy()
            qn[coord] = x0 + s
            qn, _res, ok = self.continue_from(q, qn, free)
            if not ok:
                limit = None
                if locate:
                    lo, hi = prev_s, s
                    qlo = q
                    for _ in range(40):
                        mid = 0.5 * (lo + hi)
                        qm = qlo.copy()
                        qm[coord] = x0 + mid
                        qm, _r, okm = self.continue_from(qlo, qm, free)
                        if okm:
                            lo, qlo = mid, qm
                        else:
                            hi = mid
                    limit = x0 + lo
                    vals.append(x0 + lo)
                    qs.append(qlo)
                return SweepResult(np.array(vals), np.array(qs), False, limit)
            q = qn
            prev_s = s
            vals.append(x0 + s)
            qs.append(q.copy())
        return SweepResult(np.array(vals), np.array(qs), True, None)

    def continue_from(self, q_prev, q_new, free, max_iter=30):
        """Newton on the `free` coordinates from the previous solution (a continuation step)."""
        tol = 1e-12 * self.length_scale
        q = q_new.copy()
        free = np.asarray(free, dtype=np.int64)
        if free.size == 0 or self.n_rows == 0:
            r = self.phi(q) if self.n_rows else np.zeros(0)
            return q, float(np.max(np.abs(r))) if r.size else 0.0, True
        r = self.phi(q)
        best = float(np.max(np.abs(r)))
        for _ in range(max_iter):
            if best <= tol:
                break
            r, J = self.phi(q, jac=True)
            step, *_ = np.linalg.lstsq(J[:, free], -r, rcond=None)
            # limit the angular step: continuation must not jump to another branch
            big = np.max(np.abs(step))
            if big > 0.5:
                step *= 0.5 / big
            qn = q.copy()
            qn[free] += step
            rn = float(np.max(np.abs(self.phi(qn))))
            if not np.isfinite(rn):
                break
            q, best = qn, rn
        ok = best <= tol and np.max(np.abs(q[free] - q_prev[free])) < 1.0
        return q, best, ok


# ---------------------------------------------------------------------- choosing coordinates
@dataclass(frozen=True)
class CoordinateChoice:
    """The independent coordinates (states) and the dependent ones, and why.

    Attributes
    ----------
    independent, dependent : tuple of str
        Coordinate names.
    dof : int
        Degrees of freedom at the reference configuration (``n_coords - rank J``).
    grubler : int
        The structural count ``3 n_rotating + 2 n_translating - 2 n_joints``.
    conditioning : float
        Smallest ``sigma_min / sigma_max`` of the dependent block of ``J`` over
        the sweeps, where the mechanism itself is regular (1 without loops).
    notes : tuple of str
        What was tried and rejected, and any warning.
    """

    independent: tuple
    dependent: tuple
    dof: int
    grubler: int
    conditioning: float = 1.0
    notes: tuple = field(default_factory=tuple)


#: below this ``sigma_min / sigma_max`` a Jacobian block counts as singular
SINGULAR = 1e-7
#: the full Jacobian counts as regular above this ratio (its rank-th singular value)
REGULAR = 1e-4


def _ratio(sv, k=None):
    if sv.size == 0:
        return 1.0
    k = sv.size if k is None else k
    if k == 0:
        return 1.0
    if sv[0] == 0:
        return 0.0
    return float(sv[k - 1] / sv[0]) if k <= sv.size else 0.0


def _rank(sv, scale):
    return int(np.sum(sv > 1e-9 * max(scale, 1.0)))


def choose_coordinates(nk: NumericKinematics, q_ref, preference, *, grubler: int, forced=(),
                       sweep_n: int = 72, where=None, label: str = "the mechanism"
                       ) -> CoordinateChoice:
    """Choose the independent coordinates at the configuration `q_ref`.

    Rule (documented in docs/model-files.md):

    1. The number of degrees of freedom is ``n_coords - rank J(q_ref)``. A rank
       below the number of loop rows means redundant loops: a
       :class:`ModelError` names the first loop whose rows add nothing.
    2. Candidates are taken in the order of `preference` (drivers, floating-base
       positions, driven bodies, declaration order). Sets of ``dof`` candidates
       are tried in that (lexicographic) order; a set is admissible when the
       dependent block ``J_D`` is regular at `q_ref`.
    3. An admissible set is kept when, along a full revolution of each of its
       angles (the other independent coordinates held), ``J_D`` stays regular
       wherever the whole ``J`` is (a limit position of a driver, or
       ``sigma_min(J_D) / sigma_max(J_D) < SINGULAR`` there, rejects it).
       When none passes, the best set is kept and the reason is in ``notes``.
    `forced` coordinates (user drivers) are always independent.
    """
    n = nk.n
    q_ref = np.asarray(q_ref, dtype=float)
    scale = nk.length_scale
    names = [c.name for c in nk.kin.coordinates]
    if nk.n_rows == 0:
        return CoordinateChoice(tuple(names), (), n, grubler)
    sv = nk.singular_values(q_ref)
    r = _rank(sv, scale)
    if r < nk.n_rows:
        # the first loop whose rows add no rank
        J = nk.jac(q_ref)
        acc = np.zeros((0, n))
        rank = 0
        for k, lp in enumerate(nk.kin.loops):
            o, nr = nk.offsets[k], len(lp.rows)
            acc = np.vstack([acc, J[o:o + nr]])
            rk = _rank(np.linalg.svd(acc, compute_uv=False), scale)
            if rk < rank + nr:
                bodies = ", ".join(b for b in lp.bodies)
                loc = where(lp.joint) if where else f"joint `{lp.name}`"
                raise ModelError(
                    f"{loc}: over-constrained: the loop "
                    f"closed by joint `{lp.name}` (bodies {bodies}) repeats "
                    f"{rank + nr - rk} constraint(s) of the joints before it (Grübler count "
                    f"{grubler}, but the mechanism has {n - r} degree(s) of freedom at the "
                    f"assembled configuration); remove a joint of that loop, or turn a revolute "
                    f"joint of it into a prismatic one")
            rank = rk
    dof = n - r
    if dof <= 0:
        raise ModelError(
            f"{label}: the mechanism cannot move: Grübler count {grubler}, {dof} degrees of "
            f"freedom at the assembled configuration (a structure, not a mechanism); remove a "
            f"joint")
    pref = list(dict.fromkeys([*forced, *preference, *range(n)]))
    forced = [int(f) for f in forced]
    import itertools

    best = None
    notes = []
    tried = 0
    for combo in itertools.combinations(pref, dof):
        if not all(f in combo for f in forced):
            continue
        dep = [i for i in range(n) if i not in combo]
        svd = nk.singular_values(q_ref, dep)
        if _ratio(svd) < SINGULAR * 10:
            continue
        tried += 1
        score, reason = _sweep_score(nk, q_ref, combo, dep, sweep_n)
        label = ", ".join(names[i] for i in combo)
        if reason is None:
            return CoordinateChoice(tuple(names[i] for i in combo), tuple(names[i] for i in dep),
                                    dof, grubler, score, tuple(notes))
        notes.append(f"independent ({label}) rejected: {reason}")
        if best is None or score > best[0]:
            best = (score, combo, dep)
        if tried >= 40:
            break
    if best is None:
        raise ModelError(
            f"{label}: no choice of {dof} independent coordinate(s) leaves the loops solvable at the "
            f"assembled configuration (Grübler count {grubler}); check the joints of the loops "
            f"{', '.join(lp.name for lp in nk.kin.loops)}")
    score, combo, dep = best
    notes.append("no choice stays regular along full revolutions; kept the best conditioned one "
                 f"({', '.join(names[i] for i in combo)})")
    return CoordinateChoice(tuple(names[i] for i in combo), tuple(names[i] for i in dep), dof,
                            grubler, score, tuple(notes))


def _sweep_score(nk, q_ref, combo, dep, n):
    """Worst conditioning of ``J_D`` along full revolutions of the angles in `combo`."""
    names = [c.name for c in nk.kin.coordinates]
    worst = 1.0
    for c in combo:
        if nk.kin.coordinates[c].kind != "theta":
            continue
        held = [i for i in combo if i != c]
        for span in (2 * math.pi, -2 * math.pi):
            sw = nk.sweep(q_ref, c, held, n=n, span=span)
            for q in sw.q:
                full = nk.singular_values(q)
                if _ratio(full, nk.n_rows) < REGULAR:
                    continue  # the mechanism itself is singular here
                worst = min(worst, _ratio(nk.singular_values(q, dep)))
            if sw.complete:
                break
            qlim = sw.q[-1]
            full = nk.singular_values(qlim)
            if _ratio(full, nk.n_rows) >= REGULAR:
                return worst * 0.0, (f"`{names[c]}` cannot turn a full revolution: the "
                                     f"dependent coordinates lock at {names[c]} = "
                                     f"{sw.limit:.6g} rad, a regular configuration of the "
                                     f"mechanism")
    if worst < SINGULAR:
        return worst, f"the dependent block is singular along the sweep (conditioning {worst:.2g})"
    return worst, None


# ---------------------------------------------------------------------- symbolic solves
def block_cramer(A: sp.Matrix, b: sp.Matrix, what: str = "system"):
    """Solve ``A x = b`` symbolically by block-triangular Cramer's rule.

    The structure of `A` is permuted to block lower-triangular form (a perfect
    matching of rows to columns, then the strongly connected components of the
    dependency graph); each diagonal block is solved by fraction-free Cramer's
    rule in order. The denominators are the blocks' determinants, whose product
    is ``det A``: nothing else can vanish.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

    n = A.shape[0]
    if n == 0:
        return sp.zeros(0, 1)
    pattern = np.array([[1 if A[i, j] != 0 else 0 for j in range(n)] for i in range(n)])
    match = maximum_bipartite_matching(csr_matrix(pattern), perm_type="column")
    if np.any(match < 0):
        raise ModelError(f"{what}: structurally singular (no perfect matching)")
    col_of = {i: int(match[i]) for i in range(n)}
    row_of_col = {c: r for r, c in col_of.items()}
    # row i needs row k when A[i, col_of[k]] != 0
    adj = np.zeros((n, n), dtype=int)
    for i in range(n):
        for j in range(n):
            if pattern[i, j] and row_of_col[j] != i:
                adj[i, row_of_col[j]] = 1
    ncomp, labels = connected_components(csr_matrix(adj), directed=True, connection="strong")
    comp_rows = {c: [i for i in range(n) if labels[i] == c] for c in range(ncomp)}
    deps = {c: set() for c in range(ncomp)}
    for i in range(n):
        for k in range(n):
            if adj[i, k] and labels[i] != labels[k]:
                deps[labels[i]].add(labels[k])
    order, done = [], set()

    def visit(c):
        if c in done:
            return
        done.add(c)
        for d in sorted(deps[c]):
            visit(d)
        order.append(c)

    for c in range(ncomp):
        visit(c)
    x = [None] * n
    for c in order:
        rows = comp_rows[c]
        cols = [col_of[r] for r in rows]
        rhs = []
        for r in rows:
            v = b[r]
            for j in range(n):
                if j not in cols and pattern[r, j]:
                    v = v - A[r, j] * x[j]
            rhs.append(v)
        blk = sp.Matrix([[A[r, j] for j in cols] for r in rows])
        if len(rows) == 1:
            sol = [rhs[0] / blk[0, 0]]
        else:
            det = blk.det(method="bareiss")
            if det == 0:
                raise ModelError(f"{what}: a block of the system is singular")
            adj_b = blk.adjugate(method="bareiss")
            sol = [sum(adj_b[i, k] * rhs[k] for k in range(len(rows))) / det
                   for i in range(len(rows))]
        for j, v in zip(cols, sol):
            x[j] = v
    return sp.Matrix(x)
