"""A planar mechanism's geometry for ``bondleg animate``: its bodies, joints, pins and contacts.

:class:`MechanismGeometry` evaluates the mechanism's position level
(:class:`mechanisms.kinematics.NumericKinematics`) at every row of a run: each
body is the polygon of its points in the order the model declares them, each
revolute joint between two bodies a joint, each joint to the ground a pin, each
contact a spring-damper from its anchor (the point minus the contact's state)
to the point, each point spring or damper a line. A model with contacts gets a
ground line at the height of their anchors.
"""

from __future__ import annotations

import numpy as np

from bondgraph.errors import ModelError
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
        self.nk = mech.numeric({k: float(v) for k, v in dict(values).items() if k in known})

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

        def track(body, point):
            return np.array([nk.point(body, point, qi) for qi in q]) if n else np.zeros((0, 2))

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
        for p in mech.ground:
            points[f"ground.{p}"] = np.broadcast_to(nk.point("ground", p, q[0] if n else
                                                             np.zeros(len(kin.coordinates))),
                                                    (n, 2)).copy()
        short: dict = {}
        for name in list(points):
            short.setdefault(name.split(".")[1], []).append(name)
        for p, full in short.items():
            if len(full) == 1 or len({tuple(np.round(points[f][0], 12)) for f in full}) == 1:
                points.setdefault(p, points[full[0]])
        joints, pins, guides = [], [], []
        for j in mech.joints:
            a_body, b_body = j.a.split(".")[0], j.b.split(".")[0]
            ground = "ground" in (a_body, b_body)
            if j.type == "revolute":
                if ground:
                    ref = j.a if a_body == "ground" else j.b
                    pins.append(points[ref][0] if n else np.zeros(2))
                else:
                    joints.append(points[j.a])
            elif ground and n:  # prismatic on the ground: its guide line over the travel
                moving = points[j.a]
                lo, hi = moving.min(axis=0), moving.max(axis=0)
                span = max(float(np.max(hi - lo)), 0.05)
                guides.append((lo - 0.15 * span, hi + 0.15 * span))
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
        phases = [run.segments[int(k)] for k in run.segment]
        return Scene(t=run.t, phase=phases, links=links,
                     joints=np.stack(joints, axis=1) if joints else np.zeros((n, 0, 2)),
                     pins=np.array(pins).reshape(-1, 2), masses=masses, contacts=contacts,
                     springs=springs, points=points, ground_y=ground_y, guides=guides)
