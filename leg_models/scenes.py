"""The geometry of the built-in models written in Python, for ``bondleg animate``.

The Linkage Leg (its five bodies from the hip position and the four body
angles; the toe-ground spring-damper in stance, from the toe's touchdown point),
the double pendulum, the point-mass pendulum and the SLIP (the body on its leg
spring from the toe anchor). Model files get theirs from
:mod:`mechanisms.scene`.
"""

from __future__ import annotations

import numpy as np

from bondgraph.scene import Contact, Link, Scene

__all__ = ["LinkageLegGeometry", "DoublePendulumGeometry", "PendulumGeometry", "SlipGeometry",
           "BUILTIN"]


def _u(a):
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def _cols(run, *names):
    idx = {n: i for i, n in enumerate(run.state_names)}
    return [run.x[:, idx[n]] for n in names]


def _phases(run):
    return [run.segments[int(k)] for k in run.segment]


class _Geometry:
    def __init__(self, values: dict):
        self.v = {k: float(x) for k, x in dict(values).items()}


class LinkageLegGeometry(_Geometry):
    """The Linkage Leg: thigh O0-O4-O1, tibia O1-O2, foot O5-O2-O3, tendon O4-O5, robot at O0."""

    def scene(self, run) -> Scene:
        v = self.v
        th, tib, foot, ten, hx, hy = _cols(run, "thigh_theta", "tibia_theta", "foot_theta",
                                           "tendon_theta", "hip_x", "hip_y")
        O0 = np.stack([hx, hy], axis=-1)
        O1 = O0 + v["a1"] * _u(th)
        O4 = O0 + v["a3"] * _u(th)
        O2 = O1 + v["a4"] * _u(tib)
        O5 = O4 + v["a8"] * _u(ten)
        O3 = O2 + v["a5"] * _u(foot)
        pts = {"O0": O0, "O1": O1, "O2": O2, "O3": O3, "O4": O4, "O5": O5}
        phases = _phases(run)
        # the ground model acts in stance, anchored where the toe touched down (q = toe - anchor)
        qx, qy = _cols(run, "q_ground_x", "q_ground_y")
        anchor = O3 - np.stack([qx, qy], axis=-1)
        active = np.array([p == "stance" for p in phases], dtype=bool)
        points = dict(pts)
        points.update({"hip": O0, "toe": O3, "knee": O1})
        return Scene(
            t=run.t, phase=phases,
            links=[Link("thigh", np.stack([O0, O4, O1], axis=1)),
                   Link("tibia", np.stack([O1, O2], axis=1)),
                   Link("foot", np.stack([O5, O2, O3], axis=1)),
                   Link("tendon", np.stack([O4, O5], axis=1))],
            joints=np.stack([O0, O1, O2, O4, O5], axis=1), pins=np.zeros((0, 2)),
            masses={"robot": O0}, contacts=[Contact("ground", anchor, O3, active)],
            points=points, ground_y=0.0)


class DoublePendulumGeometry(_Geometry):
    """Two links from the pivot at the origin."""

    def scene(self, run) -> Scene:
        v = self.v
        a1, a2 = _cols(run, "link1_theta", "link2_theta")
        O = np.zeros((len(run.t), 2))
        E = v["l1"] * _u(a1)
        T = E + v["l2"] * _u(a2)
        return Scene(t=run.t, phase=_phases(run),
                     links=[Link("link1", np.stack([O, E], axis=1)),
                            Link("link2", np.stack([E, T], axis=1))],
                     joints=E[:, None, :], pins=np.zeros((1, 2)),
                     points={"elbow": E, "tip": T, "link1.E": E, "link2.E": T})


class PendulumGeometry(_Geometry):
    """A massless rod from the pivot at the origin to the bob."""

    def scene(self, run) -> Scene:
        (th,) = _cols(run, "theta")
        bob = self.v["l"] * _u(th)
        O = np.zeros_like(bob)
        return Scene(t=run.t, phase=_phases(run), links=[Link("rod", np.stack([O, bob], axis=1))],
                     joints=np.zeros((len(run.t), 0, 2)), pins=np.zeros((1, 2)),
                     masses={"bob": bob}, points={"bob": bob})


class SlipGeometry(_Geometry):
    """The body on its massless leg spring, the toe at its anchor on the ground."""

    def scene(self, run) -> Scene:
        x, y = _cols(run, "x", "y")
        body = np.stack([x, y], axis=-1)
        toe = np.broadcast_to([self.v["xt"], self.v["yt"]], body.shape).copy()
        return Scene(t=run.t, phase=_phases(run), links=[],
                     joints=np.zeros((len(run.t), 0, 2)), pins=np.zeros((0, 2)),
                     masses={"body": body},
                     contacts=[Contact("leg spring", toe, body, np.ones(len(run.t), dtype=bool))],
                     points={"body": body, "toe": toe}, ground_y=float(self.v["yt"]))


BUILTIN = {"linkage-leg": LinkageLegGeometry, "double-pendulum": DoublePendulumGeometry,
           "pendulum": PendulumGeometry, "slip": SlipGeometry}
