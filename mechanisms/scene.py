"""A planar mechanism's geometry for ``bondleg animate``: its bodies, joints, pins and contacts.

:class:`MechanismGeometry` evaluates the mechanism's position level
(:class:`mechanisms.kinematics.NumericKinematics`) at every row of a run: each
body is the polygon of its points in the order the model declares them, each
revolute joint between two bodies a joint, each joint to the ground a pin, each
contact a spring-damper from its anchor (the point minus the contact's state)
to the point, each point spring or damper a line. A model with contacts gets a
ground line at the height of their anchors.

In a hybrid run the parameters that transitions reset (a walker's stance foot, a
spring leg's foot) are followed: after every transition of the run, its reset's
parameter values are evaluated at the state just before the event and the target
mode's values applied, so that each segment is drawn with its own values. A spring
leg is drawn from its hinge point to its foot: held at its angle of attack while off,
to the foot where it landed while engaged; unilateral parts get the ground line at
their height.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.expressions import parse_expression
from bondgraph.scene import Contact, Link, Scene

__all__ = ["MechanismGeometry"]


def _collinear(xy: np.ndarray) -> bool:
    """Whether the points of a polygon (k, 2) lie on one line (a bar, drawn open)."""
    if len(xy) < 3:
        return True
    d = xy - xy[0]
    scale = float(np.max(np.abs(d))) or 1.0
    return bool(np.all(np.abs(d[:, 0] * d[-1, 1] - d[:, 1] * d[-1, 0]) <= 1e-9 * scale ** 2)
                and np.linalg.matrix_rank(d, tol=1e-9 * scale) <= 1)


class MechanismGeometry:
    """The geometry of a :class:`~mechanisms.mechanism.Mechanism` at given parameter values.

    Parameters
    ----------
    mech : Mechanism
    values : dict
        The run's parameter values (names the mechanism does not know are ignored).
    """

    def __init__(self, mech, values: dict):
        self.mech = mech
        known = set(mech.param_defaults)
        self.values = {k: float(v) for k, v in dict(values).items() if k in known}
        self.nk = mech.numeric(self.values)

    def segment_values(self, run) -> list:
        """``[(t_start, values)]``: the parameter values from each transition of `run` on.

        The first entry (``t_start = -inf``) holds the run's values with its initial mode's;
        each transition adds the values after its reset (parameters only; evaluated at the
        state just before the event) and its target mode's.
        """
        from .hybrid_file import hybrid_phases

        vals = dict(self.values)
        ph = hybrid_phases(self.mech).get(run.phase) if getattr(run, "transitions", ()) else None
        if ph is None:
            return [(-np.inf, vals)]
        modes = {m.name: m for m in ph.modes}
        guards = {g.label: g for g in ph.transitions}
        first = modes.get(run.segments[int(run.segment[0])]) if len(run.segment) else None
        if first is not None:
            vals.update({k: float(v) for k, v in first.params.items() if k in vals})
        out = [(-np.inf, dict(vals))]
        states = list(run.state_names)
        for tr in run.transitions:
            g = guards.get(tr.name)
            new = dict(vals)
            if g is not None:
                num = {**vals, **dict(zip(states, map(float, tr.x_before)))}
                names = {k: sp.Symbol(k, real=True) for k in num}
                subs = {names[k]: v for k, v in num.items()}
                for k, e in g.reset.items():
                    if k in vals:
                        expr = parse_expression(e, names, what=f"reset of {k!r}")
                        new[k] = float(expr.xreplace(subs))
            tgt = modes.get(tr.target)
            if tgt is not None:
                new.update({k: float(v) for k, v in tgt.params.items() if k in new})
            vals = new
            out.append((float(tr.t), dict(vals)))
        return out

    def scene(self, run) -> Scene:
        """The mechanism at every row of `run` (a :class:`bondleg.runtime.Run`)."""
        mech, nk = self.mech, self.nk
        kin = mech.kinematics
        idx = {n: i for i, n in enumerate(run.state_names)}
        missing = [c.name for c in kin.coordinates if c.name not in idx]
        if missing:
            raise ModelError(f"model {run.model!r}: the run has no state(s) {', '.join(missing)} "
                             "to place the bodies")
        q = run.x[:, [idx[c.name] for c in kin.coordinates]]
        n = len(run.t)
        segs = self.segment_values(run)
        starts = np.array([t0 for t0, _ in segs])
        # the segment of each row: the last transition at or before its time
        row_seg = np.searchsorted(starts, np.asarray(run.t), side="right") - 1 if n else \
            np.zeros(0, dtype=int)
        nks = [nk if i == 0 and segs[0][1] == self.values else mech.numeric(v)
               for i, (_, v) in enumerate(segs)]

        def track(body, point):
            if not n:
                return np.zeros((0, 2))
            return np.array([nks[k].point(body, point, qi) for k, qi in zip(row_seg, q)])

        points, links = {}, []
        for b in mech.bodies:
            names = list(b.points)
            xy = np.stack([track(b.name, p) for p in names], axis=1) if names else np.zeros((n, 0, 2))
            for k, p in enumerate(names):
                points[f"{b.name}.{p}"] = xy[:, k]
            if len(names) == 1:
                continue  # a point mass: drawn as a disc
            closed = len(names) >= 3 and not _collinear(xy[0])
            if len(names) >= 3 and not closed:  # a bar with points along it: draw end to end
                order = np.argsort(xy[0] @ (xy[0, -1] - xy[0, 0] if n else np.ones(2)))
                xy = xy[:, order]
            links.append(Link(b.name, xy, closed))
        masses = {b.name: points[f"{b.name}.{next(iter(b.points))}"] for b in mech.bodies
                  if len(b.points) == 1}
        q_any = q[0] if n else np.zeros(len(kin.coordinates))
        for p in mech.ground:  # fixed within a segment; a reset may move them
            at = [np.asarray(k.point("ground", p, q_any), float) for k in nks]
            points[f"ground.{p}"] = (np.array([at[k] for k in row_seg]) if n
                                     else np.zeros((0, 2)))
        short: dict = {}
        for name in list(points):
            short.setdefault(name.split(".")[1], []).append(name)
        for p, full in short.items():
            if len(full) == 1 or len({tuple(np.round(points[f][0], 12)) for f in full}) == 1:
                points.setdefault(p, points[full[0]])
        joints, pins, pins_from, guides = [], [], [], []
        for j in mech.joints:
            a_body, b_body = j.a.split(".")[0], j.b.split(".")[0]
            ground = "ground" in (a_body, b_body)
            if j.type == "revolute":
                if ground:
                    ref = j.a if a_body == "ground" else j.b
                    if not n:
                        pins.append(np.zeros(2))
                        pins_from.append(0)
                        continue
                    # a pin that transitions move (a walker's stance foot): one per place,
                    # its footprints (each from the frame it is placed), and the ground line
                    # through them
                    where, first = np.unique(np.round(points[ref], 12), axis=0,
                                             return_index=True)
                    order = np.argsort(first, kind="stable")
                    where, first = where[order], first[order]
                    pins.extend(where)
                    pins_from.extend(int(f) for f in first)
                    if len(where) >= 2:
                        where = where[np.lexsort((where[:, 1], where[:, 0]))]
                        span = where[-1] - where[0]
                        guides.append((where[0] - 0.2 * span, where[-1] + 0.2 * span))
                else:
                    joints.append(points[j.a])
            elif ground and n:  # prismatic on the ground: its guide line over the travel
                guides.append(_guide(points[j.a], getattr(j, "axis", (1.0, 0.0))))
        contacts = []
        for c, nm in zip(mech.contacts, mech._names_of["contacts"]):
            pt = points[c.point]
            qx, qy = f"q_{nm}_x", f"q_{nm}_y"
            if qx in idx and qy in idx:
                anchor = pt - run.x[:, [idx[qx], idx[qy]]]
                contacts.append(Contact(nm, anchor, pt, np.ones(n, dtype=bool)))
        springs = []
        for part, kind in ((mech.springs, "springs"), (mech.dampers, "dampers")):
            for s, nm in zip(part, mech._names_of[kind]):
                if s.between is not None:
                    springs.append((nm, points[s.between[0]], points[s.between[1]]))
        ground_y = None
        if contacts and n:
            ground_y = float(min(np.min(c.anchor[:, 1]) for c in contacts))
        heights = self._unilateral(run, points, segs, row_seg, contacts)
        if heights and n:
            ground_y = min(heights + ([ground_y] if ground_y is not None else []))
        phases = [run.segments[int(k)] for k in run.segment]
        return Scene(t=run.t, phase=phases, links=links,
                     joints=np.stack(joints, axis=1) if joints else np.zeros((n, 0, 2)),
                     pins=np.array(pins).reshape(-1, 2),
                     pins_from=np.array(pins_from, dtype=int), masses=masses, contacts=contacts,
                     springs=springs, points=points, ground_y=ground_y, guides=guides)

    def _unilateral(self, run, points, segs, row_seg, contacts) -> list:
        """Append each spring leg (hinge to foot) to `contacts`; the parts' ground heights."""
        mech = self.mech
        n = len(run.t)
        heights = []

        def value(raw, vals, path):
            return mech._value(raw, mech.param_values(vals), path)

        for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
            hinge = points[leg.point]
            foot = np.empty((n, 2))
            for k, (_t0, vals) in enumerate(segs):
                rows = row_seg == k
                if not np.any(rows):
                    continue
                if vals.get(f"{nm}_on", 0.0) >= 0.5:
                    foot[rows] = (vals.get(f"{nm}_foot_x", 0.0), vals.get(f"{nm}_foot_y", 0.0))
                else:
                    rest = value(leg.rest, vals, f"{leg.path}.rest")
                    ang = value(leg.angle, vals, f"{leg.path}.angle")
                    foot[rows] = hinge[rows] + rest * np.array([np.cos(ang), -np.sin(ang)])
            contacts.append(Contact(nm, foot, hinge, np.ones(n, dtype=bool)))
            heights.append(value(leg.height, segs[0][1], f"{leg.path}.height"))
        for c in mech.unilateral_contacts:
            heights.append(value(c.height, segs[0][1], f"{c.path}.height"))
        return heights


def _guide(moving: np.ndarray, axis) -> tuple:
    """The two ends of a ground guide: the travel of `moving` (shape (n, 2)) along its line,
    padded by 15 % of the travel (at least 0.05) at each end along the line, not across it.
    The line is the travel's own direction, or `axis` when the point does not move."""
    c = moving.mean(axis=0)
    d = moving - c
    if np.ptp(d) > 1e-12:  # the travel's principal direction
        u = np.linalg.svd(d, full_matrices=False)[2][0]
    else:  # a point at rest: the joint's axis when it is a number (else along x)
        try:
            u = np.array([float(axis[0]), float(axis[1])])
        except (TypeError, ValueError, IndexError):
            u = np.array([1.0, 0.0])
        u = u / (np.hypot(*u) or 1.0)
    s = d @ u
    lo, hi = float(s.min()), float(s.max())
    pad = 0.15 * max(hi - lo, 0.05)
    return (c + (lo - pad) * u, c + (hi + pad) * u)
