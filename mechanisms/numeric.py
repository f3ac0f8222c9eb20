"""Numbers for the position level of a mechanism (:class:`NumericKinematics`): ``Phi``, ``J``,
Newton assembly, elbows, sweeps of one coordinate; at fixed parameter values.

See :mod:`mechanisms.kinematics` for the coordinates, loops and constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from bondgraph.errors import ModelError

from .levmar import levenberg_marquardt

__all__ = ["NumericKinematics", "SweepResult"]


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
    """Numbers for :class:`~mechanisms.kinematics.Kinematics` at fixed parameter values: ``Phi``, ``J``, assembly, sweeps."""

    def __init__(self, kin, values: dict):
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

        Returns ``(q, residual, ok)``: Levenberg-Marquardt from `q0`
        (:func:`~mechanisms.levmar.levenberg_marquardt`), polished by
        Newton (least-squares steps) until ``|Phi| < tol`` (default
        ``1e-13 * length scale``) or no progress.
        """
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
            try:
                if self.n_rows >= free.size:
                    # MINPACK's algorithm without scipy.optimize, whose import (0.3-0.6 s)
                    # took longer than reading the model
                    q[free] = levenberg_marquardt(fun, jac, q[free],
                                                  max_nfev=200 * (free.size + 1))
                else:
                    # fewer loop rows than unknowns: which point of the solution set is
                    # found is scipy's trust-region choice
                    from scipy.optimize import least_squares

                    sol = least_squares(fun, q[free], jac=jac, method="trf", xtol=1e-15,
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

    def elbow(self, joint: int, q, loop=None) -> float:
        """``cross(B - A, C - A)`` of revolute joint `joint` on its first loop (> 0: elbow-up)."""
        A, B, C = self._elbow_points(joint, q, loop)
        return float((B[0] - A[0]) * (C[1] - A[1]) - (B[1] - A[1]) * (C[0] - A[0]))

    def elbow_loop(self, joint: int):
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

