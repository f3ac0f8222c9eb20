"""What a model's geometry draws at every output time of a run (``bondleg animate``).

A model with geometry (:attr:`bondgraph.model.ModelSpec.geometry`) turns a run
into a :class:`Scene`: numbers only (world coordinates in m), so that the
drawing (matplotlib, the HTML player) knows nothing of the model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Scene", "Link", "Contact"]


@dataclass
class Link:
    """A body drawn as the polygon of its points (a bar when it has two).

    Attributes
    ----------
    name : str
    xy : ndarray, shape (n, k, 2)
        Its points at each of the n frames, in drawing order.
    closed : bool
        Draw the polygon closed and filled (three or more points not on one line).
    """

    name: str
    xy: np.ndarray
    closed: bool = False


@dataclass
class Contact:
    """A point held to a ground anchor (a spring-damper drawn between them).

    Attributes
    ----------
    name : str
    anchor, point : ndarray, shape (n, 2)
    active : ndarray of bool, shape (n,)
        Frames where the contact acts (the Linkage Leg's toe only in stance).
    """

    name: str
    anchor: np.ndarray
    point: np.ndarray
    active: np.ndarray


@dataclass
class Scene:
    """A mechanism at every output time of a run.

    Attributes
    ----------
    t : ndarray, shape (n,)
    phase : list of str, length n
        The phase of each frame.
    links : list of Link
    joints : ndarray, shape (n, J, 2)
        Revolute joints between moving bodies.
    pins : ndarray, shape (P, 2)
        Ground pins (fixed).
    pins_from : ndarray of int, shape (P,)
        The first frame of each pin: 0 for a fixed pin, the frame of the transition that
        placed it for a pin that transitions move (a walker's footprints appear step by step).
    masses : dict of str -> ndarray, shape (n, 2)
        Point masses drawn as discs (a robot body, a pendulum bob).
    contacts : list of Contact
    springs : list of (str, ndarray (n, 2), ndarray (n, 2))
        Springs and dampers between two points.
    points : dict of str -> ndarray, shape (n, 2)
        Every named point, traceable (``body.P``; ``P`` alone where unique).
    ground_y : float or None
        Height of the ground line, when the model has one.
    guides : list of (ndarray (2,), ndarray (2,))
        Fixed lines a point slides on (a prismatic joint on the ground), as two ends.
    """

    t: np.ndarray
    phase: list
    links: list = field(default_factory=list)
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    pins: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    pins_from: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    masses: dict = field(default_factory=dict)
    contacts: list = field(default_factory=list)
    springs: list = field(default_factory=list)
    points: dict = field(default_factory=dict)
    ground_y: float | None = None
    guides: list = field(default_factory=list)

    def __post_init__(self):
        n_pins = len(np.asarray(self.pins).reshape(-1, 2))
        if len(self.pins_from) != n_pins:  # a scene built without them: every pin from the start
            self.pins_from = np.zeros(n_pins, dtype=int)

    def pins_at(self, i: int) -> np.ndarray:
        """The pins shown at frame `i` (those placed by then), shape (P_i, 2)."""
        return np.asarray(self.pins).reshape(-1, 2)[np.asarray(self.pins_from) <= i]

    def bounds(self, pad: float = 0.08):
        """``(xmin, xmax, ymin, ymax)`` around everything drawn, padded by `pad` of the size."""
        parts = [lk.xy.reshape(-1, 2) for lk in self.links]
        parts += [np.asarray(v).reshape(-1, 2) for v in self.masses.values()]
        parts += [np.asarray(self.pins).reshape(-1, 2)]
        parts += [c.point for c in self.contacts] + [c.anchor[c.active] for c in self.contacts]
        xy = np.concatenate([p for p in parts if p.size] or [np.zeros((1, 2))])
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if not len(xy):
            xy = np.zeros((1, 2))
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        if self.ground_y is not None:
            lo[1] = min(lo[1], self.ground_y)
            hi[1] = max(hi[1], self.ground_y)
        span = float(max(hi - lo)) or 1.0
        return (lo[0] - pad * span, hi[0] + pad * span, lo[1] - pad * span, hi[1] + pad * span)
