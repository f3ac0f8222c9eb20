"""The spring-loaded inverted pendulum (SLIP) in stance, as a bond graph.

The stance-phase equivalent of the Linkage Leg (docs/reconstruction.md, section 6): the
robot body, a point mass ``m`` at ``(x, y)`` in gravity, and a massless linear
leg spring of stiffness ``k`` and rest length ``L0`` from the mass to a fixed
toe anchor ``(xt, yt)``. In Cartesian coordinates::

    L = sqrt((x - xt)^2 + (y - yt)^2)
    m vx' = -k (L - L0) (x - xt) / L
    m vy' = -k (L - L0) (y - yt) / L - m g
    x' = vx,  y' = vy

The bond graph (power from the body into the spring)::

    Se gravity --> 1 body.vy --> I body.my
    1 body.vx --> I body.mx
    1 body.vx --> MTF leg_x ((x - xt)/L) --\\
                                            0 leg_force --> 1 leg_rate --> C spring (k)
    1 body.vy --> MTF leg_y ((y - yt)/L) --/

The two MTFs map the body velocity to the leg-length rate
``Ldot = ((x - xt) vx + (y - yt) vy) / L``, summed on the 0-junction (whose
common effort is the spring force) into the 1-junction ``leg_rate``. The C
integrates ``Ldot``: its state ``q_spring`` is the deflection ``L - L0``
(start it at ``L(x0, y0) - L0``; it stays equal to ``L - L0`` along a
solution), and its effort ``k q_spring`` comes back through the MTFs as the
force ``-k (L - L0) (x - xt, y - yt) / L`` on the mass: a compressed spring
(``q_spring < 0``) pushes the mass away from the anchor. The positions ``x``
and ``y`` are displacements (integrals of the body's velocity junctions).

States, in order: ``body_vx, body_vy, q_spring, x, y``.
Parameters: ``m, k, L0, g, xt, yt``.

Default parameters
------------------
``m = 10`` kg
    The robot body ``mrobot`` (docs/reconstruction.md, section 3).
``L0 = 0.997438`` m
    The hip-to-toe distance at touchdown. With the Linkage Leg geometry the
    toe is ``toe - hip = (a1 + a5) u(th1) + a4 u(th1 + th2)``, so with
    ``r1 = a1 + a5 = 0.95`` and ``r2 = a4 = 0.56``::

        L(th2)^2 = r1^2 + r2^2 + 2 r1 r2 cos(th2)

    and at the touchdown knee angle ``th2 = -102 deg``, ``L = 0.997438`` m.
    (The requested toe offset (0.2, -0.977) m has length 0.997261 m; the leg
    model solves th1 so that the toe lies along that offset with the length
    the knee angle gives, and so does :func:`slip_initial_state`.)
``k = 8083.4`` N/m
    The knee spring ``k_knee = 38.4 N m/deg = 2200.16 N m/rad`` seen through the
    leg geometry: equating the spring energies ``k_knee dth2^2 / 2 =
    k dL^2 / 2`` for a small knee rotation gives ``k = k_knee / (dL/dth2)^2``
    with ``dL/dth2 = -r1 r2 sin(th2) / L = 0.521713`` m/rad at touchdown. The
    toe-ground spring of the leg model (10^4 N/m per axis) is in series with
    it and is left out here (it would soften the leg to about 4470 N/m); fit
    ``k`` against the leg if that matters.
``g = 9.81`` m/s^2; ``xt = yt = 0``
    The toe anchor at the origin, as in the Linkage Leg's stance frame.

Phases
------
Stance ends at lift-off, when the spring force returns to zero: ``L - L0``
crosses zero upwards, i.e. ``q_spring`` crosses zero rising
(:func:`liftoff_event`). In flight the leg is massless and held at a fixed
angle; the body is ballistic until the toe reaches the ground
(:func:`flight_to_touchdown`, :func:`touchdown_event`).

Examples
--------
>>> from bondgraph import derive
>>> system = derive(build_slip())
>>> system.state_names
('body_vx', 'body_vy', 'q_spring', 'x', 'y')
"""

from __future__ import annotations

import math

import numpy as np

from bondgraph import MTF, BondGraph, C, One, Zero
from bondgraph.errors import ModelError
from mechanisms.rigid_body import point_mass

__all__ = [
    "build_slip",
    "leg_length",
    "leg_stiffness",
    "slip_initial_state",
    "liftoff_event",
    "touchdown_event",
    "flight_to_touchdown",
    "touchdown_state",
    "energy",
    "STATE_NAMES",
    "DEFAULTS",
    "R_THIGH_FOOT",
    "R_TIBIA",
    "K_KNEE",
    "TH2_TOUCHDOWN",
    "TOE_DIRECTION",
]

#: a1 + a5: hip to toe along the thigh/foot direction (m)
R_THIGH_FOOT = 0.95
#: a4: the tibia (m)
R_TIBIA = 0.56
#: the knee spring of the paper: 38.4 N m/deg in N m/rad
K_KNEE = 38.4 * 180.0 / math.pi
#: the touchdown knee angle (rad)
TH2_TOUCHDOWN = math.radians(-102.0)
#: the requested toe offset from the hip at touchdown (m): 0.2 ahead, 0.977 below
TOE_DIRECTION = (0.2, -0.977)

STATE_NAMES = ("body_vx", "body_vy", "q_spring", "x", "y")


def leg_length(th2: float, r1: float = R_THIGH_FOOT, r2: float = R_TIBIA) -> float:
    """Hip-to-toe distance ``L(th2) = sqrt(r1^2 + r2^2 + 2 r1 r2 cos(th2))`` (m)."""
    return math.sqrt(r1 * r1 + r2 * r2 + 2.0 * r1 * r2 * math.cos(th2))


def leg_stiffness(k_knee: float = K_KNEE, th2: float = TH2_TOUCHDOWN, r1: float = R_THIGH_FOOT,
                  r2: float = R_TIBIA) -> float:
    """The knee spring seen along the leg: ``k_knee / (dL/dth2)^2`` (N/m).

    ``dL/dth2 = -r1 r2 sin(th2) / L(th2)``.

    Raises
    ------
    ModelError
        At a straight or folded knee (``sin(th2) = 0``), where the leg length is
        stationary in the knee angle and the knee spring gives no leg stiffness.
    """
    dl = -r1 * r2 * math.sin(th2) / leg_length(th2, r1, r2)
    if dl == 0.0:
        raise ModelError(
            f"leg_stiffness: dL/dth2 = 0 at th2 = {math.degrees(th2):g} deg (straight or folded "
            f"knee); the knee spring gives no leg stiffness there; pick a bent knee")
    return k_knee / (dl * dl)


DEFAULTS = {
    "m": 10.0,
    "k": leg_stiffness(),
    "L0": leg_length(TH2_TOUCHDOWN),
    "g": 9.81,
    "xt": 0.0,
    "yt": 0.0,
}


def build_slip(name: str = "slip") -> BondGraph:
    """The SLIP stance bond graph (see the module docstring for the graph and the defaults).

    Returns
    -------
    BondGraph
        States ``body_vx, body_vy, q_spring, x, y``; parameters ``m, k, L0, g, xt, yt``.
    """
    g = BondGraph(name, doc="spring-loaded inverted pendulum in stance (point mass on a leg spring)")
    units = {"m": "kg", "k": "N/m", "L0": "m", "g": "m/s^2", "xt": "m", "yt": "m"}
    docs = {
        "m": "body mass", "k": "leg spring stiffness", "L0": "leg rest length",
        "g": "gravity", "xt": "toe anchor x", "yt": "toe anchor y",
    }
    for k, v in DEFAULTS.items():
        g.param(k, v, doc=docs[k], unit=units[k])
    g.add_submodel(point_mass(translation="state", name="body"), "body", params={"m": "m", "g": "g"})
    g.displacement("x", of="body.vx", doc="body position x")
    g.displacement("y", of="body.vy", doc="body position y")
    L = "sqrt((x - xt)**2 + (y - yt)**2)"
    # Ldot = (x - xt)/L vx + (y - yt)/L vy
    g.add(MTF("leg_x", f"(x - xt)/{L}"), MTF("leg_y", f"(y - yt)/{L}"),
          Zero("leg_force"), One("leg_rate"), C("spring", stiffness="k"))
    g.bond("body.x", "leg_x")
    g.bond("body.y", "leg_y")
    g.bond("leg_x", "leg_force")
    g.bond("leg_y", "leg_force")
    g.bond("leg_force", "leg_rate")
    # q_spring' = Ldot, spring force k q_spring (q_spring = L - L0)
    g.bond("leg_rate", "spring")
    return g


def _params(p) -> dict:
    out = dict(DEFAULTS)
    if p is not None:
        unknown = sorted(set(p) - set(DEFAULTS))
        if unknown:
            raise ModelError(
                f"SLIP parameters: unknown {', '.join(repr(u) for u in unknown)}; "
                f"the SLIP has {', '.join(DEFAULTS)}")
        out.update({k: float(v) for k, v in p.items()})
    return out


def _index(state_names) -> dict:
    idx = {n: i for i, n in enumerate(state_names)}
    missing = [n for n in STATE_NAMES if n not in idx]
    if missing:
        raise ModelError(
            f"SLIP: states {missing} not among `state_names` {list(state_names)} "
            f"(is this the SLIP model?)")
    return idx


def slip_initial_state(state_names, body_velocity=(3.0, -3.13), body_position=None, p=None) -> np.ndarray:
    """The stance initial state vector, in `state_names` order.

    Parameters
    ----------
    state_names : sequence of str
        The derived system's state names (``sys.state_names``).
    body_velocity : (float, float)
        ``(vx, vy)`` at touchdown (m/s); default: the reconstruction's (3.0, -3.13).
    body_position : (float, float), optional
        ``(x, y)``; default: touchdown, the anchor at distance ``L0`` along the
        offset :data:`TOE_DIRECTION` (0.2 m ahead of, 0.977 m below the hip), so the
        spring starts at its rest length.
    p : dict, optional
        Parameter overrides (``L0``, ``xt``, ``yt`` are used).

    Returns
    -------
    ndarray, shape (n_states,)
        ``q_spring = L(x, y) - L0``.
    """
    idx = _index(state_names)
    pv = _params(p)
    if body_position is None:
        dx, dy = TOE_DIRECTION
        n = math.hypot(dx, dy)
        x = pv["xt"] - pv["L0"] * dx / n
        y = pv["yt"] - pv["L0"] * dy / n
    else:
        x, y = (float(v) for v in body_position)
    q = math.hypot(x - pv["xt"], y - pv["yt"]) - pv["L0"]
    vals = {"body_vx": float(body_velocity[0]), "body_vy": float(body_velocity[1]),
            "q_spring": q, "x": x, "y": y}
    x0 = np.zeros(len(state_names))
    for nm, v in vals.items():
        x0[idx[nm]] = v
    return x0


def liftoff_event() -> dict:
    """Lift-off: the spring force returns to zero, ``q_spring = L - L0`` crossing 0 rising.

    Returns the keyword arguments of ``codegen.EventSpec``:
    ``EventSpec(**liftoff_event())`` (leg models do not import codegen).
    """
    return {"name": "liftoff", "expr": "q_spring", "terminal": True, "direction": 1}


def touchdown_event(angle: float, ground: float = 0.0) -> dict:
    """Touchdown in flight: the toe ``y + L0 sin(angle)`` falls through `ground`.

    For a flight phase simulated on this graph with ``k = 0`` (the spring then
    exerts no force, and the body is ballistic). ``angle`` is the leg direction
    from the body to the toe, from the world x axis (rad); at the reference
    touchdown ``atan2(-0.977, 0.2)``, about -78.4 deg. Returns ``EventSpec`` kwargs.
    """
    return {"name": "touchdown", "expr": f"y + L0*({math.sin(angle)!r}) - ({float(ground)!r})",
            "terminal": True, "direction": -1}


def flight_to_touchdown(x, y, vx, vy, *, angle: float, L0: float = DEFAULTS["L0"],
                        g: float = DEFAULTS["g"], ground: float = 0.0):
    """Ballistic flight until the toe, held at `angle` from the body, reaches the ground.

    Solves ``y + vy t - g t^2 / 2 + L0 sin(angle) = ground`` for its later root.

    Returns
    -------
    t_td : float
        Flight time (s); 0 if the toe is already at the ground and falling.
    state : tuple (x, y, vx, vy)
        The body at touchdown.

    Raises
    ------
    ModelError
        If the toe never reaches the ground (it starts below it, or ``g <= 0``
        with the body rising).
    """
    h = y + L0 * math.sin(angle) - ground  # toe height above the ground
    if h < 0.0:
        raise ModelError(f"flight_to_touchdown: the toe starts {-h:g} m below the ground; "
                         f"start the flight with the toe above it")
    if g <= 0.0:
        if vy >= 0.0:
            raise ModelError(f"flight_to_touchdown: with g = {g:g} and vy = {vy:g} the toe never "
                             f"reaches the ground")
        t = -h / vy
    else:
        # g t^2/2 - vy t - h = 0, the larger root
        t = (vy + math.sqrt(vy * vy + 2.0 * g * h)) / g
    return t, (x + vx * t, y + vy * t - 0.5 * g * t * t, vx, vy - g * t)


def touchdown_state(state_names, flight_state, *, angle: float, p=None):
    """The stance initial state and anchor after touchdown at leg `angle`.

    Parameters
    ----------
    flight_state : (x, y, vx, vy) at touchdown (from :func:`flight_to_touchdown`).

    Returns
    -------
    x0 : ndarray, shape (n_states,)
    anchor : dict
        ``{"xt": ..., "yt": ...}``, the toe anchor to pass as parameters.
    """
    pv = _params(p)
    x, y, vx, vy = (float(v) for v in flight_state)
    anchor = {"xt": x + pv["L0"] * math.cos(angle), "yt": y + pv["L0"] * math.sin(angle)}
    pv.update(anchor)
    return slip_initial_state(state_names, (vx, vy), (x, y), pv), anchor


def energy(x, state_names, p=None) -> np.ndarray:
    """Kinetic + gravity + spring energy ``m |v|^2/2 + m g y + k q^2/2`` (J), shape ``x.shape[:-1]``."""
    idx = _index(state_names)
    pv = _params(p)
    x = np.asarray(x, dtype=float)
    vx, vy = x[..., idx["body_vx"]], x[..., idx["body_vy"]]
    q, y = x[..., idx["q_spring"]], x[..., idx["y"]]
    return 0.5 * pv["m"] * (vx * vx + vy * vy) + pv["m"] * pv["g"] * y + 0.5 * pv["k"] * q * q
