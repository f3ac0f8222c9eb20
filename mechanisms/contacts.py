"""Unilateral parts of a mechanism: a point against a ground line, and a massless spring leg.

Both push and never pull, both engage and release, and both are meant to run in a hybrid
phase (:mod:`mechanisms.hybrid_file`), whose guards locate the switches exactly:

- :class:`UnilateralContact`: a point of a body against the ground line through
  ``(0, height)`` at ``slope`` (rad, descending in +x for a positive slope). With the
  penetration ``d = -gap`` (``gap`` the point's signed height above the line) the normal
  force is ``k d + c d'`` (or a ``law`` in ``q = d`` and ``f = d'``), applied only while
  ``d > 0`` and the force is positive (so it never pulls), and only while the parameter
  ``<name>_on`` is 1 (hybrid modes set it). The events ``<name>_touchdown`` (the gap falling
  through 0) and ``<name>_liftoff`` (the unclipped normal force falling through 0: contact
  ends when the **force** reaches zero, not the penetration) are the guards. Friction
  (tangential, along the line) is one of ``"none"``, ``"coulomb"`` (regularised,
  ``-mu F_n tanh(v_t / slip_speed)``) or ``"stick"`` (a spring-damper
  ``-(k_t (s - s0) + c_t s')`` to the stick point ``s0 = <name>_anchor``, the point's
  position along the line, set at touchdown by the transition's reset).
- :class:`SpringLeg`: a massless telescopic spring leg hinged at a body point ``P``. In
  flight it is held at ``angle`` (from the horizontal, the foot ahead of ``P`` in +x and
  below it), its foot at ``P + rest (cos angle, -sin angle)``; ``<name>_touchdown`` is that
  foot reaching the ground line, falling. In stance the foot is a fixed pivot at
  ``(<name>_foot_x, <name>_foot_y)`` (set at touchdown by the reset) and the leg pushes
  ``P`` away from it with ``-law(L - rest) - c L'`` (linear: ``k (rest - L) - c L'``),
  clipped at zero; ``<name>_liftoff`` is that force falling through 0 (without damping:
  the leg back at its rest length, lengthening). ``<name>_on`` (default 0: a leg is
  placed by a touchdown) engages it.

Every force is an effort source on the point's velocity ports: no extra state. The
:class:`~mechanisms.mechanism.Mechanism` calls the functions here (parameters, names,
graph elements, outputs, events, energy roles); the parts' fields are documented in
``docs/model-files.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from bondgraph import Se
from bondgraph.errors import ModelError
from bondgraph.expressions import contract_str
from bondgraph.graph import LAW_SYMBOLS

__all__ = ["UnilateralContact", "SpringLeg", "FRICTION", "touchdown_resets"]

#: the tangential laws of a unilateral contact
FRICTION = ("none", "coulomb", "stick")


@dataclass(frozen=True)
class UnilateralContact:
    """A point against a ground line: compliant normal force that never pulls, optional friction.

    Parameters
    ----------
    point : str
        ``"body.P"``.
    height, slope : number or str
        The ground line through ``(0, height)`` at angle ``slope`` (rad) below the +x axis.
    stiffness, damping : number or str
        ``F_n = stiffness d + damping d'`` (N), ``d`` the penetration (m).
    law : str, optional
        Instead of `stiffness` and `damping`: ``F_n`` as an expression of ``q`` (the
        penetration) and ``f`` (its rate), e.g. Hunt-Crossley ``k*q**1.5*(1 + c*f)``.
    friction : {"none", "coulomb", "stick"}
    mu, slip_speed : number or str
        Coulomb: ``F_t = -mu F_n tanh(v_t / slip_speed)``.
    tangential_stiffness, tangential_damping : number or str
        Stick: ``F_t = -(k_t (s - <name>_anchor) + c_t s')``.
    name : str, optional
        Default ``contact<i>``.
    """

    point: str
    height: Any = 0.0
    slope: Any = 0.0
    stiffness: Any = None
    damping: Any = 0.0
    law: Any = None
    friction: str = "none"
    mu: Any = None
    slip_speed: Any = None
    tangential_stiffness: Any = None
    tangential_damping: Any = 0.0
    name: str | None = None
    path: str = ""


@dataclass(frozen=True)
class SpringLeg:
    """A massless spring leg at a body point: held at `angle` in flight, a pivot in stance.

    Parameters
    ----------
    point : str
        ``"body.P"``, where the leg is hinged.
    rest : number or str
        Rest length (m).
    stiffness : number or str
        Linear: the leg pushes with ``stiffness (rest - L)``.
    law : str, optional
        Instead of `stiffness`: the force the leg resists a stretch ``q = L - rest`` with
        (it pushes with ``-law(q)``).
    damping : number or str
        Along the leg: ``-damping L'``.
    angle : number or str
        The angle of attack in flight (rad), from the horizontal, the foot ahead in +x;
        an expression of parameters.
    height, slope : number or str
        The ground line the foot lands on (as for :class:`UnilateralContact`).
    name : str, optional
        Default ``leg<i>``.
    """

    point: str
    rest: Any = None
    stiffness: Any = None
    law: Any = None
    damping: Any = 0.0
    angle: Any = None
    height: Any = 0.0
    slope: Any = 0.0
    name: str | None = None
    path: str = ""


# ---------------------------------------------------------------------- structure
def part_names(mech) -> list:
    """``[(name, path, what), ...]``: every name the parts add (parameters, outputs, events)."""
    out = []
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        out += [(f"{nm}_gap", c.path, "an output"), (f"{nm}_normal_force", c.path, "an output"),
                (f"{nm}_touchdown", c.path, "an event"), (f"{nm}_liftoff", c.path, "an event")]
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        out += [(f"{nm}_length", leg.path, "an output"), (f"{nm}_force", leg.path, "an output"),
                (f"{nm}_touchdown", leg.path, "an event"), (f"{nm}_liftoff", leg.path, "an event")]
    return out


def part_parameters(mech) -> dict:
    """``{name: (default, unit, doc, path)}`` of the parameters the parts add."""
    out = {}
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        out[f"{nm}_on"] = (1.0, "", f"1 while contact {nm!r} is engaged (hybrid modes set it)",
                           c.path)
        if c.friction == "stick":
            out[f"{nm}_anchor"] = (0.0, "m", f"stick point of contact {nm!r} along its ground "
                                   "line (set at touchdown)", c.path)
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        out[f"{nm}_on"] = (0.0, "", f"1 while spring leg {nm!r} is in stance (hybrid modes set "
                           "it)", leg.path)
        out[f"{nm}_foot_x"] = (0.0, "m", f"x of spring leg {nm!r}'s foot (set at touchdown)",
                               leg.path)
        out[f"{nm}_foot_y"] = (0.0, "m", f"y of spring leg {nm!r}'s foot (set at touchdown)",
                               leg.path)
    return out


def validate(mech) -> None:
    """Every reference and every choice of fields (a ModelError naming file, field and line)."""
    for c in mech.unilateral_contacts:
        mech._ref(c.point, f"{c.path}.point", ground=False)
        if (c.stiffness is None) == (c.law is None):
            raise mech._err(c.path, "give exactly one of `stiffness` (with `damping`) or `law` "
                            "(the normal force in q, the penetration, and f, its rate)")
        if c.law is not None and c.damping not in (None, 0, 0.0):
            raise mech._err(f"{c.path}.damping", "a `law` gives the whole normal force; put the "
                            "damping into it (its rate is f)")
        if c.friction not in FRICTION:
            raise mech._err(f"{c.path}.friction", f"unknown friction {c.friction!r}; use "
                            f"{', '.join(repr(f) for f in FRICTION)}")
        need = {"coulomb": ("mu", "slip_speed"), "stick": ("tangential_stiffness",)}
        allowed = {"coulomb": ("mu", "slip_speed"),
                   "stick": ("tangential_stiffness", "tangential_damping")}
        for f in need.get(c.friction, ()):
            if getattr(c, f) is None:
                raise mech._err(c.path, f"friction {c.friction!r} needs `{f}`")
        for f in ("mu", "slip_speed", "tangential_stiffness", "tangential_damping"):
            v = getattr(c, f)
            if f not in allowed.get(c.friction, ()) and v not in (None, 0, 0.0):
                owner = "coulomb" if f in ("mu", "slip_speed") else "stick"
                raise mech._err(f"{c.path}.{f}", f"`{f}` belongs to friction {owner!r}, but "
                                f"this contact's friction is {c.friction!r}")
    for leg in mech.spring_legs:
        mech._ref(leg.point, f"{leg.path}.point", ground=False)
        if leg.rest is None:
            raise mech._err(leg.path, "a spring leg needs `rest` (its rest length, m)")
        if leg.angle is None:
            raise mech._err(leg.path, "a spring leg needs `angle` (its angle of attack in "
                            "flight, rad from the horizontal, the foot ahead in +x)")
        if (leg.stiffness is None) == (leg.law is None):
            raise mech._err(leg.path, "give exactly one of `stiffness` or `law`")


def attached(mech) -> list:
    """The points the parts act at (``"body.P"``)."""
    return [c.point for c in mech.unilateral_contacts] + [leg.point for leg in mech.spring_legs]


# ---------------------------------------------------------------------- geometry
def _line(mech, part, pn):
    h = mech._parse(part.height, pn, f"{part.path}.height")
    s = mech._parse(part.slope, pn, f"{part.path}.slope")
    return h, sp.sin(s), sp.cos(s)


def _contact(mech, c, nm, ns):
    """Gap, its rate, tangential position and rate, raw and applied normal force, gate."""
    pn = mech._param_names()
    h, sn, cs = _line(mech, c, pn)
    (px, py), (vx, vy) = mech._pos(c.point, ns), mech._vel(c.point, ns)
    gap = sn * px + cs * (py - h)
    gap_rate = sn * vx + cs * vy
    s = cs * px - sn * (py - h)
    s_rate = cs * vx - sn * vy
    d, dd = -gap, -gap_rate
    if c.law is not None:
        law = mech._parse(c.law, dict(pn, q=LAW_SYMBOLS["q"], f=LAW_SYMBOLS["f"]), f"{c.path}.law")
        raw = law.xreplace({LAW_SYMBOLS["q"]: d, LAW_SYMBOLS["f"]: dd})
        k = cdamp = None
    else:
        k = mech._parse(c.stiffness, pn, f"{c.path}.stiffness")
        cdamp = mech._parse(c.damping if c.damping is not None else 0, pn, f"{c.path}.damping")
        raw = k * d + cdamp * dd
    on = sp.Symbol(f"{nm}_on", real=True)
    gate = sp.And(sp.StrictGreaterThan(d, 0), sp.StrictGreaterThan(raw, 0))
    return dict(gap=gap, gap_rate=gap_rate, s=s, s_rate=s_rate, d=d, dd=dd, raw=raw, k=k,
                c=cdamp, on=on, gate=gate, n=(sn, cs), t=(cs, -sn))


def _gated(on, gate, expr):
    return on * sp.Piecewise((expr, gate), (0, True))


def _leg(mech, leg, nm, ns):
    """Length, its rate, raw and applied force, unit vector, flight foot height."""
    pn = mech._param_names()
    rest = mech._parse(leg.rest, pn, f"{leg.path}.rest")
    ang = mech._parse(leg.angle, pn, f"{leg.path}.angle")
    h, sn, cs = _line(mech, leg, pn)
    (px, py), (vx, vy) = mech._pos(leg.point, ns), mech._vel(leg.point, ns)
    fx, fy = sp.Symbol(f"{nm}_foot_x", real=True), sp.Symbol(f"{nm}_foot_y", real=True)
    rx, ry = px - fx, py - fy
    L = sp.sqrt(rx ** 2 + ry ** 2)
    Ld = (rx * vx + ry * vy) / L
    if leg.law is not None:
        law = mech._parse(leg.law, dict(pn, q=LAW_SYMBOLS["q"]), f"{leg.path}.law")
        spring = -law.xreplace({LAW_SYMBOLS["q"]: L - rest})
        k = None
    else:
        k = mech._parse(leg.stiffness, pn, f"{leg.path}.stiffness")
        spring = k * (rest - L)
    c = mech._parse(leg.damping if leg.damping is not None else 0, pn, f"{leg.path}.damping")
    raw = spring - c * Ld
    on = sp.Symbol(f"{nm}_on", real=True)
    gate = sp.StrictGreaterThan(raw, 0)
    foot = (px + rest * sp.cos(ang), py - rest * sp.sin(ang))
    foot_gap = sn * foot[0] + cs * (foot[1] - h)
    return dict(L=L, Ld=Ld, raw=raw, spring=spring, damper=-c * Ld, k=k, rest=rest, on=on,
                gate=gate, u=(rx / L, ry / L), foot=foot, foot_gap=foot_gap, c=c)


def check_expressions(mech) -> None:
    """Parse every expression of the parts (errors name the file, field and line)."""
    ns = mech._quantities()
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        _contact(mech, c, nm, ns)
        pn = mech._param_names()
        for f in ("mu", "slip_speed", "tangential_stiffness", "tangential_damping"):
            v = getattr(c, f)
            if v is not None:
                mech._parse(v, pn, f"{c.path}.{f}")
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        _leg(mech, leg, nm, ns)


def _friction(mech, c, nm, geo):
    """``(elastic, dissipative)`` tangential force (along ``t``), before the gate."""
    pn = mech._param_names()
    if c.friction == "coulomb":
        mu = mech._parse(c.mu, pn, f"{c.path}.mu")
        vs = mech._parse(c.slip_speed, pn, f"{c.path}.slip_speed")
        return sp.S(0), -mu * geo["raw"] * sp.tanh(geo["s_rate"] / vs)
    if c.friction == "stick":
        kt = mech._parse(c.tangential_stiffness, pn, f"{c.path}.tangential_stiffness")
        ct = mech._parse(c.tangential_damping if c.tangential_damping is not None else 0, pn,
                         f"{c.path}.tangential_damping")
        a = sp.Symbol(f"{nm}_anchor", real=True)
        return -kt * (geo["s"] - a), -ct * geo["s_rate"]
    return sp.S(0), sp.S(0)


def _forces(mech, c, nm, geo):
    """``{suffix: (fx, fy)}`` of the contact's effort sources (world frame)."""
    (nx, ny), (tx, ty) = geo["n"], geo["t"]
    t_el, t_diss = _friction(mech, c, nm, geo)
    on, gate = geo["on"], geo["gate"]
    if geo["k"] is None:  # a law: one pair of sources
        fn = _gated(on, gate, geo["raw"])
        ft = _gated(on, gate, t_el + t_diss)
        return {"": (fn * nx + ft * tx, fn * ny + ft * ty)}
    el_n = _gated(on, gate, geo["k"] * geo["d"])
    el_t = _gated(on, gate, t_el)
    di_n = _gated(on, gate, geo["c"] * geo["dd"])
    di_t = _gated(on, gate, t_diss)
    out = {"_k": (el_n * nx + el_t * tx, el_n * ny + el_t * ty),
           "_c": (di_n * nx + di_t * tx, di_n * ny + di_t * ty)}
    return out


def build(mech, g, ns, port) -> None:
    """Add the parts' effort sources to the graph `g` (`ns`: the graph's names)."""
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        geo = _contact(mech, c, nm, ns)
        for suffix, f in _forces(mech, c, nm, geo).items():
            _add(g, f"{nm}{suffix}", f, c.point, port)
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        geo = _leg(mech, leg, nm, ns)
        ux, uy = geo["u"]
        if geo["k"] is None:
            f = _gated(geo["on"], geo["gate"], geo["raw"])
            _add(g, nm, (f * ux, f * uy), leg.point, port)
        else:
            fk = _gated(geo["on"], geo["gate"], geo["spring"])
            _add(g, f"{nm}_k", (fk * ux, fk * uy), leg.point, port)
            if geo["c"] != 0:
                fc = _gated(geo["on"], geo["gate"], geo["damper"])
                _add(g, f"{nm}_c", (fc * ux, fc * uy), leg.point, port)


def _add(g, name, f, ref, port):
    # both axes always get a source, so that a body held only by a part has both ports bonded
    for ax, fa in zip("xy", f):
        g.add(Se(f"{name}_{ax}", fa))
        g.bond(f"{name}_{ax}", port(ref, ax))


# ---------------------------------------------------------------------- names, outputs, events
def names(mech, ns) -> list:
    """``[(name, fn, what)]``: quantities usable in expressions (`fn` builds it lazily)."""
    out = []
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        out.append((f"{nm}_gap", lambda c=c, nm=nm: _contact(mech, c, nm, ns)["gap"],
                    f"contact {nm!r}'s gap"))
        out.append((f"{nm}_normal_force", lambda c=c, nm=nm: _normal(mech, c, nm, ns),
                    f"contact {nm!r}'s normal force"))
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        out.append((f"{nm}_length", lambda leg=leg, nm=nm: _leg(mech, leg, nm, ns)["L"],
                    f"spring leg {nm!r}'s length"))
        out.append((f"{nm}_force", lambda leg=leg, nm=nm: _leg_force(mech, leg, nm, ns),
                    f"spring leg {nm!r}'s force"))
    return out


def _normal(mech, c, nm, ns):
    geo = _contact(mech, c, nm, ns)
    return _gated(geo["on"], geo["gate"], geo["raw"])


def _leg_force(mech, leg, nm, ns):
    geo = _leg(mech, leg, nm, ns)
    return _gated(geo["on"], geo["gate"], geo["raw"])


def outputs(mech, ns) -> dict:
    """``{name: expression}``: each contact's gap and normal force, each leg's length and force."""
    out = {}
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        out[f"{nm}_gap"] = _contact(mech, c, nm, ns)["gap"]
        out[f"{nm}_normal_force"] = _normal(mech, c, nm, ns)
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        out[f"{nm}_length"] = _leg(mech, leg, nm, ns)["L"]
        out[f"{nm}_force"] = _leg_force(mech, leg, nm, ns)
    return out


def units(mech) -> dict:
    out = {}
    for nm in mech._names_of["unilateral_contacts"]:
        out[f"{nm}_gap"], out[f"{nm}_normal_force"] = "m", "N"
    for nm in mech._names_of["spring_legs"]:
        out[f"{nm}_length"], out[f"{nm}_force"] = "m", "N"
    return out


def events(mech, ns) -> dict:
    """``{name: (expression, direction)}`` of the touchdown and lift-off events (not terminal)."""
    out = {}
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        geo = _contact(mech, c, nm, ns)
        out[f"{nm}_touchdown"] = (geo["gap"], -1)
        out[f"{nm}_liftoff"] = (geo["raw"], -1)
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        geo = _leg(mech, leg, nm, ns)
        out[f"{nm}_touchdown"] = (geo["foot_gap"], -1)
        out[f"{nm}_liftoff"] = (geo["raw"], -1)
    return out


def touchdown_resets(mech, ns) -> dict:
    """``{touchdown event: {parameter: expression}}``: what a touchdown sets (positions only).

    A stick contact's anchor (its point's position along the line), a spring leg's foot
    (the flight foot's position).
    """
    out = {}
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        if c.friction == "stick":
            out[f"{nm}_touchdown"] = {f"{nm}_anchor": _contact(mech, c, nm, ns)["s"]}
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        fx, fy = _leg(mech, leg, nm, ns)["foot"]
        out[f"{nm}_touchdown"] = {f"{nm}_foot_x": fx, f"{nm}_foot_y": fy}
    return out


def engaged_flags(mech) -> dict:
    """``{part name: its engaged parameter}`` of every unilateral part."""
    return {nm: f"{nm}_on" for nm in (*mech._names_of["unilateral_contacts"],
                                      *mech._names_of["spring_legs"])}


# ---------------------------------------------------------------------- energy
def energy_roles(mech, ns) -> tuple:
    """``(potentials, dissipative)`` of the parts, in the form of ``energy_roles``.

    A linear contact's elastic sources (``k d`` and a stick spring) store
    ``on * [engaged] * (k d^2 / 2 + k_t (s - s0)^2 / 2)``; its damping and friction sources are
    dissipative. A linear leg's spring stores ``on * [pushing] * k (rest - L)^2 / 2``, its damper
    dissipates. A part given by a `law` is counted as power in.
    """
    pots, diss = {}, {}
    for c, nm in zip(mech.unilateral_contacts, mech._names_of["unilateral_contacts"]):
        geo = _contact(mech, c, nm, ns)
        if geo["k"] is None:
            continue
        V = geo["k"] * geo["d"] ** 2 / 2
        if c.friction == "stick":
            pn = mech._param_names()
            kt = mech._parse(c.tangential_stiffness, pn, f"{c.path}.tangential_stiffness")
            V += kt * (geo["s"] - sp.Symbol(f"{nm}_anchor", real=True)) ** 2 / 2
        pots[nm] = ("elastic", contract_str(_gated(geo["on"], geo["gate"], V)),
                    (f"{nm}_k_x", f"{nm}_k_y"))
        diss[nm] = (f"{nm}_c_x", f"{nm}_c_y")
    for leg, nm in zip(mech.spring_legs, mech._names_of["spring_legs"]):
        geo = _leg(mech, leg, nm, ns)
        if geo["k"] is None:
            continue
        V = geo["k"] * (geo["rest"] - geo["L"]) ** 2 / 2
        pots[nm] = ("elastic", contract_str(_gated(geo["on"], geo["gate"], V)),
                    (f"{nm}_k_x", f"{nm}_k_y"))
        if geo["c"] != 0:
            diss[nm] = (f"{nm}_c_x", f"{nm}_c_y")
    return pots, diss


def check_unique(mech, used: dict) -> None:
    """Refuse part parameters whose names the file's parameters already use."""
    for k, (_d, _u, _doc, path) in part_parameters(mech).items():
        if k in used:
            raise ModelError(f"{mech._where(path)}: the part adds the parameter {k!r}, which "
                             f"`parameters.{k}` already defines; rename one")
