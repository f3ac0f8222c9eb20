"""Hybrid phases and Poincare sections of a mechanism: the ``[hybrid]`` and ``[sections]`` tables.

A hybrid phase is a directed graph of modes (cycles allowed). Each mode is a choice of
parameter values (``params``; ``engaged`` switches the unilateral parts of
:mod:`mechanisms.contacts` on and off) and the events watched in it; each transition
leaves a mode on a guard event, sets new values (``reset``: expressions of the state just
before the event), may derive a plastic impact (``impact``, :mod:`mechanisms.impacts`),
may exchange the roles of two bodies (``swap``: a walker's legs), and enters its target
mode. A touchdown of a unilateral part sets its stick point or foot by itself.

:func:`hybrid_phases` maps them onto :class:`bondgraph.model.Hybrid` (expressions in the
derived system's names, checked here against the mechanism so that errors name the file,
field and line), :func:`sections` onto :class:`bondgraph.model.Section`. The format is in
``docs/model-files.md``; reading it never runs code (every expression goes through
:func:`bondgraph.expressions.parse_expression`).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.expressions import check_identifier, contract_str
from bondgraph.model import Guard, Hybrid, LinearReset, Mode, Section

from . import contacts
from .impacts import plastic_impact

__all__ = ["ModeDef", "TransitionDef", "ImpactDef", "HybridDef", "SectionDef", "SCHEMA",
           "read", "validate", "hybrid_phases", "sections", "state_names", "system_expression"]

#: the fields of the hybrid tables (kind, description), as model_file.SCHEMA
SCHEMA = {
    "hybrid": {
        "doc": ("str", "one line"), "initial_mode": ("str", "the mode a run starts in"),
        "section": ("str", "the default section event of strides"),
        "t_max": ("expr", "the longest a run lasts (s)"), "dt": ("expr", "output step (s)"),
        "x0": ("str", "the initial state a run starts from"),
        "modes": ("table", "mode name -> mode"), "transitions": ("array", "transitions"),
    },
    "mode": {
        "params": ("table", "parameter -> number, set on entering the mode"),
        "engaged": ("list", "unilateral parts engaged in this mode (the others off)"),
        "events": ("any", "events watched besides the guards: [names] or {name = {...}}"),
        "final": ("bool", "the run may stay in it"), "doc": ("str", "one line"),
    },
    "transition": {
        "name": ("str", "its name"), "from": ("str", "source mode"), "to": ("str", "target mode"),
        "event": ("str", "the guard event"), "reset": ("table", "name -> expression"),
        "impact": ("table", "a plastic impact"), "swap": ("list", "pairs of bodies"),
        "doc": ("str", "one line"),
    },
    "impact": {
        "point": ("str", "the striking point \"body.P\""),
        "release": ("str", "a revolute joint to the ground freed for the impact"),
        "slope": ("expr", "the ground line's angle (rad)"),
        "friction": ("str", "\"stick\" (default) or \"frictionless\""),
    },
    "section": {
        "phase": ("str", "the hybrid phase"), "event": ("str", "the event crossed"),
        "fixed": ("table", "state -> value fixed by the section"),
        "ignore": ("list", "cyclic states"), "relation": ("table", "output -> state it eliminates"),
        "holds": ("table", "output -> state a held value eliminates"),
        "conserved": ("list", "outputs the strides conserve"), "doc": ("str", "one line"),
    },
}


@dataclass(frozen=True)
class ModeDef:
    name: str
    params: dict = field(default_factory=dict)
    engaged: tuple | None = None
    events: dict = field(default_factory=dict)
    final: bool = False
    doc: str = ""
    path: str = ""


@dataclass(frozen=True)
class ImpactDef:
    point: str
    release: str | None = None
    slope: Any = 0.0
    friction: str = "stick"
    path: str = ""


@dataclass(frozen=True)
class TransitionDef:
    source: str
    target: str
    event: str
    reset: dict = field(default_factory=dict)
    impact: ImpactDef | None = None
    swap: tuple = ()
    name: str = ""
    doc: str = ""
    path: str = ""


@dataclass(frozen=True)
class HybridDef:
    name: str
    modes: tuple
    transitions: tuple = ()
    initial_mode: str | None = None
    section: str | None = None
    t_max: Any = 10.0
    dt: Any = None
    x0: str = "default"
    doc: str = ""
    path: str = ""


@dataclass(frozen=True)
class SectionDef:
    name: str
    phase: str
    event: str | None = None
    fixed: dict = field(default_factory=dict)
    ignore: tuple = ()
    relation: dict = field(default_factory=dict)
    holds: dict = field(default_factory=dict)
    conserved: tuple = ()
    doc: str = ""
    path: str = ""


# ---------------------------------------------------------------------- reading (TOML)
def _fields(rd, d, kind, path):
    """model_file._Reader.fields over this module's SCHEMA (kind "any" is not checked)."""
    if not isinstance(d, dict):
        raise rd.err(path, "expected a table")
    schema = SCHEMA[kind]
    for k, v in d.items():
        if k not in schema:
            close = difflib.get_close_matches(k, list(schema), n=2)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise rd.err(f"{path}.{k}", f"unknown field{hint}; the fields here are: "
                         f"{', '.join(schema)}")
        if schema[k][0] != "any":
            rd.check(v, schema[k][0], f"{path}.{k}")
    return d


def _strs(rd, v, path):
    for i, x in enumerate(v):
        rd.check(x, "str", f"{path}[{i}]")
    return tuple(v)


def read(rd, doc: dict) -> tuple:
    """``(hybrid defs, section defs)`` from a model file's ``hybrid`` and ``sections`` tables.

    `rd` is the model-file reader (``check``, ``err``); only the shape of every field is
    checked here, the names when the mechanism is built (:func:`validate`).
    """
    hybrids = []
    for name, h in doc.get("hybrid", {}).items():
        path = f"hybrid.{name}"
        _fields(rd, h, "hybrid", path)
        modes = []
        for mname, m in h.get("modes", {}).items():
            mp = f"{path}.modes.{mname}"
            _fields(rd, m, "mode", mp)
            for k, v in m.get("params", {}).items():
                rd.check(v, "expr", f"{mp}.params.{k}")
                if isinstance(v, str):
                    raise rd.err(f"{mp}.params.{k}", "a mode sets plain numbers (flags, gains); "
                                 "write the expression into the part, multiplied by a flag the "
                                 "mode sets")
            ev = m.get("events", {})
            if isinstance(ev, list):
                ev = {e: {} for e in _strs(rd, ev, f"{mp}.events")}
            elif isinstance(ev, dict):
                for e, opts in ev.items():
                    rd.check(opts, "table", f"{mp}.events.{e}")
                    for k, x in opts.items():
                        if k not in ("terminal", "direction"):
                            raise rd.err(f"{mp}.events.{e}.{k}", "unknown field; the fields "
                                         "here are: terminal, direction")
                        rd.check(x, "bool" if k == "terminal" else "int",
                                 f"{mp}.events.{e}.{k}")
            else:
                raise rd.err(f"{mp}.events", "expected an array of event names or a table "
                             "{ event = { terminal, direction } }")
            engaged = m.get("engaged")
            modes.append(ModeDef(mname, dict(m.get("params", {})),
                                 None if engaged is None else _strs(rd, engaged, f"{mp}.engaged"),
                                 {k: dict(v) for k, v in ev.items()}, m.get("final", False),
                                 m.get("doc", ""), mp))
        if not modes:
            raise rd.err(path, "a hybrid phase needs at least one mode ([hybrid.NAME.modes.MODE])")
        trans = []
        for i, t in enumerate(h.get("transitions", [])):
            tp = f"{path}.transitions[{i}]"
            _fields(rd, t, "transition", tp)
            for req in ("from", "to", "event"):
                if req not in t:
                    raise rd.err(tp, f"a transition needs `{req}`")
            for k, v in t.get("reset", {}).items():
                rd.check(v, "expr", f"{tp}.reset.{k}")
            impact = None
            if "impact" in t:
                ip = f"{tp}.impact"
                _fields(rd, t["impact"], "impact", ip)
                if "point" not in t["impact"]:
                    raise rd.err(ip, "an impact needs `point` (the striking point \"body.P\")")
                impact = ImpactDef(t["impact"]["point"], t["impact"].get("release"),
                                   t["impact"].get("slope", 0.0),
                                   t["impact"].get("friction", "stick"), ip)
            swap = []
            for k, pair in enumerate(t.get("swap", [])):
                if not (isinstance(pair, list) and len(pair) == 2):
                    raise rd.err(f"{tp}.swap[{k}]", "expected a pair of bodies [\"a\", \"b\"]")
                swap.append(_strs(rd, pair, f"{tp}.swap[{k}]"))
            trans.append(TransitionDef(t["from"], t["to"], t["event"], dict(t.get("reset", {})),
                                       impact, tuple(swap), t.get("name", ""), t.get("doc", ""),
                                       tp))
        hybrids.append(HybridDef(name, tuple(modes), tuple(trans), h.get("initial_mode"),
                                 h.get("section"), h.get("t_max", 10.0), h.get("dt"),
                                 h.get("x0", "default"), h.get("doc", ""), path))
    secs = []
    for name, s in doc.get("sections", {}).items():
        path = f"sections.{name}"
        _fields(rd, s, "section", path)
        if "phase" not in s:
            raise rd.err(path, "a section needs `phase` (the hybrid phase it cuts)")
        for k, v in s.get("fixed", {}).items():
            rd.check(v, "expr", f"{path}.fixed.{k}")
        for key in ("relation", "holds"):
            for k, v in s.get(key, {}).items():
                rd.check(v, "str", f"{path}.{key}.{k}")
        secs.append(SectionDef(name, s["phase"], s.get("event"), dict(s.get("fixed", {})),
                               _strs(rd, s.get("ignore", []), f"{path}.ignore"),
                               dict(s.get("relation", {})), dict(s.get("holds", {})),
                               _strs(rd, s.get("conserved", []), f"{path}.conserved"),
                               s.get("doc", ""), path))
    return tuple(hybrids), tuple(secs)


# ---------------------------------------------------------------------- names
def state_names(mech) -> tuple:
    """The derived system's state names, without deriving: rates of the independent
    coordinates, spring and contact deflections, every coordinate."""
    kin = mech.kinematics
    ind = set(mech.coordinate_choice.independent)
    rates = tuple(c.rate for c in kin.coordinates if c.name in ind)
    return rates + tuple(mech._c_states()) + tuple(c.name for c in kin.coordinates)


def _rate_map(mech) -> dict:
    """``<coordinate>_dot`` symbol -> the rate state, for the independent coordinates."""
    kin = mech.kinematics
    ind = set(mech.coordinate_choice.independent)
    return {sp.Symbol(f"{c.name}_dot", real=True): sp.Symbol(c.rate, real=True)
            for c in kin.coordinates if c.name in ind}


def system_expression(mech, raw, path: str, *, what: str = "expression"):
    """An expression in the mechanism's names, as sympy in the derived system's states and
    parameters (no rates: velocities of independent coordinates are their rate states)."""
    e = mech._parse(raw, mech._quantities(rates=True), path, what)
    return _no_rates(mech, e, path)


def _no_rates(mech, e, path):
    e = sp.sympify(e, strict=True).xreplace(_rate_map(mech))
    left = sorted(s.name for s in e.free_symbols if s.name.endswith("_dot"))
    if left:
        raise mech._err(path, f"needs the rate(s) {', '.join(left)} of dependent coordinates "
                        "(a closed loop's), which a reset cannot use; write it in the "
                        "independent coordinates and their rates")
    return e


# ---------------------------------------------------------------------- validation
def _events(mech) -> set:
    return {e.name for e in mech.event_list} | {
        n for n, _p, what in contacts.part_names(mech) if what == "an event"}


def validate(mech) -> None:
    """Check every name of the hybrid phases and sections against the mechanism."""
    if not mech.hybrid_defs and not mech.section_defs:
        return
    events = _events(mech)
    params = set(mech.param_defaults)
    states = set(state_names(mech))
    parts = contacts.engaged_flags(mech)
    bodies = {b.name: b for b in mech.bodies}
    names = [h.name for h in mech.hybrid_defs]
    for h in mech.hybrid_defs:
        try:
            check_identifier(h.name, "hybrid phase")
        except ModelError as err:
            raise mech._err(h.path, str(err)) from None
        if h.name == "default" or names.count(h.name) > 1:
            raise mech._err(h.path, f"the phase name {h.name!r} is taken; rename it")
        modes = {m.name: m for m in h.modes}
        for m in h.modes:
            for k in m.params:
                if k not in params:
                    raise mech._err(f"{m.path}.params.{k}", f"unknown parameter {k!r}"
                                    f"{_suggest(k, params)}")
            for p in m.engaged or ():
                if p not in parts:
                    raise mech._err(f"{m.path}.engaged", f"{p!r} is not a unilateral contact or "
                                    f"spring leg; they are: {', '.join(parts) or '(none)'}")
            for e in m.events:
                if e not in events:
                    raise mech._err(f"{m.path}.events.{e}", f"unknown event {e!r}"
                                    f"{_suggest(e, events)}; events: {', '.join(sorted(events))}")
        if h.initial_mode is not None and h.initial_mode not in modes:
            raise mech._err(f"{h.path}.initial_mode", f"no mode {h.initial_mode!r}; modes: "
                            f"{', '.join(modes)}")
        if h.section is not None and h.section not in events:
            raise mech._err(f"{h.path}.section", f"unknown event {h.section!r}"
                            f"{_suggest(h.section, events)}")
        if h.x0 not in mech.initial_state_names:
            raise mech._err(f"{h.path}.x0", f"no initial state {h.x0!r}; initial states: "
                            f"{', '.join(mech.initial_state_names)}")
        for t in h.transitions:
            for role, m in (("from", t.source), ("to", t.target)):
                if m not in modes:
                    raise mech._err(f"{t.path}.{role}", f"no mode {m!r}{_suggest(m, modes)}; "
                                    f"modes: {', '.join(modes)}")
            if t.event not in events:
                raise mech._err(f"{t.path}.event", f"unknown event {t.event!r}"
                                f"{_suggest(t.event, events)}; events: {', '.join(sorted(events))}")
            for k, v in t.reset.items():
                if k not in states and k not in params:
                    raise mech._err(f"{t.path}.reset.{k}", f"{k!r} is neither a state nor a "
                                    f"parameter{_suggest(k, states | params)}")
                system_expression(mech, v, f"{t.path}.reset.{k}")
            for k, (a, b) in enumerate(t.swap):
                for x in (a, b):
                    if x not in bodies:
                        raise mech._err(f"{t.path}.swap[{k}]", f"no body {x!r}"
                                        f"{_suggest(x, bodies)}")
                if _pairs(mech, a) is None or len(_pairs(mech, a)) != len(_pairs(mech, b)):
                    raise mech._err(f"{t.path}.swap[{k}]", f"bodies {a!r} and {b!r} do not have "
                                    "the same coordinates; only bodies alike can swap")
            if t.impact is not None:
                _impact_reset(mech, t)  # derives it: errors name the impact's fields
    for s in mech.section_defs:
        hd = next((h for h in mech.hybrid_defs if h.name == s.phase), None)
        if hd is None:
            raise mech._err(f"{s.path}.phase", f"no hybrid phase {s.phase!r}; hybrid phases: "
                            f"{', '.join(names) or '(none)'}")
        ev = s.event or (s.name if s.name in events else hd.section)
        if ev is None or ev not in events:
            raise mech._err(f"{s.path}.event", f"give the event the section crosses (events: "
                            f"{', '.join(sorted(events))})")
        outs = set(mech.outputs())
        for k in (*s.fixed, *s.ignore, *s.relation.values(), *s.holds.values()):
            if k not in states:
                raise mech._err(s.path, f"{k!r} is not a state{_suggest(k, states)}; states: "
                                f"{', '.join(sorted(states))}")
        for k in (*s.relation, *s.holds, *s.conserved):
            if k not in outs:
                raise mech._err(s.path, f"{k!r} is not an output{_suggest(k, outs)}; outputs: "
                                f"{', '.join(sorted(outs))}")


def _suggest(name, known) -> str:
    close = difflib.get_close_matches(str(name), sorted(map(str, known)), n=2)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


def _pairs(mech, body) -> list | None:
    """``[(coordinate, rate), ...]`` of a body (angle; position if it is a floating root)."""
    return [(c.name, c.rate) for c in mech.kinematics.coordinates if c.body == body]


def _impact_reset(mech, t):
    imp = t.impact
    name = t.name or f"{t.source}->{t.target}"
    return plastic_impact(mech, imp.point, name=name, release=imp.release, slope=imp.slope,
                          friction=imp.friction, err=lambda f, msg: mech._err(
                              f"{imp.path}.{f}" if f else imp.path, msg))


# ---------------------------------------------------------------------- conversion
def _guard(mech, t, touch):
    values = {}
    for k, v in t.reset.items():
        values[k] = ("expr", contract_str(system_expression(mech, v, f"{t.path}.reset.{k}")))
    for k, e in touch.get(t.event, {}).items():
        if k not in values:
            values[k] = ("expr", contract_str(_no_rates(mech, e, t.path)))
    solve = _impact_reset(mech, t) if t.impact is not None else None
    if solve is not None:
        for u in solve.unknowns:
            if u in values:
                raise mech._err(f"{t.path}.reset.{u}", f"{u!r} is set by the impact; do not "
                                "reset it too")
        rates = {r for _c, r in (p for b in mech.bodies for p in _pairs(mech, b.name))}
        for u in solve.unknowns:
            if u in rates:
                values[u] = ("unknown", u)
    for a, b in t.swap:
        for (ca, ra), (cb, rb) in zip(_pairs(mech, a), _pairs(mech, b)):
            for x, y in ((ca, cb), (ra, rb)):
                vx, vy = values.get(x, ("expr", x)), values.get(y, ("expr", y))
                values[x], values[y] = vy, vx
    reset = {k: v for k, (kind, v) in values.items() if kind == "expr" and v != k}
    if solve is not None:
        rename = {u: k for k, (kind, u) in values.items() if kind == "unknown"}
        solve = LinearReset(tuple(rename.get(u, u) for u in solve.unknowns), solve.A, solve.b,
                            tuple(rename.get(u, u) for u in solve.nonnegative), solve.doc)
    return Guard(t.source, t.event, t.target, reset=reset, solve=solve, name=t.name, doc=t.doc)


def hybrid_phases(mech) -> dict:
    """``{name: bondgraph.model.Hybrid}`` of the mechanism's hybrid phases."""
    if not mech.hybrid_defs:
        return {}
    touch = contacts.touchdown_resets(mech, mech._quantities(rates=True))
    flags = contacts.engaged_flags(mech)
    pv = mech.param_values()
    out = {}
    for h in mech.hybrid_defs:
        modes = []
        for m in h.modes:
            params = {}
            if m.engaged is not None:
                params.update({flag: 1.0 if part in m.engaged else 0.0
                               for part, flag in flags.items()})
            params.update({k: float(v) for k, v in m.params.items()})
            modes.append(Mode(m.name, params=params, events=dict(m.events), final=bool(m.final),
                              doc=m.doc))
        guards = tuple(_guard(mech, t, touch) for t in h.transitions)
        t_max = _number(mech, h.t_max, f"{h.path}.t_max", pv)
        dt = None if h.dt is None else _number(mech, h.dt, f"{h.path}.dt", pv)
        try:
            out[h.name] = Hybrid(h.name, tuple(modes), guards, initial_mode=h.initial_mode,
                                 t_max=t_max, section=h.section, doc=h.doc, x0=h.x0, dt=dt)
        except ModelError as err:
            raise mech._err(h.path, str(err)) from None
    return out


def _number(mech, raw, path, pv) -> float:
    e = mech._parse(raw, mech._param_names(), path)
    v = e.xreplace({sp.Symbol(k, real=True): x for k, x in pv.items()})
    try:
        v = float(v)
    except TypeError:
        raise mech._err(path, f"{raw!r} is not a number") from None
    if not v > 0:
        raise mech._err(path, f"must be a positive number of seconds, got {v!r}")
    return v


def sections(mech) -> dict:
    """``{name: bondgraph.model.Section}`` of the mechanism's sections."""
    events = _events(mech)
    out = {}
    pv = mech.param_values()
    for s in mech.section_defs:
        hd = next(h for h in mech.hybrid_defs if h.name == s.phase)
        ev = s.event or (s.name if s.name in events else hd.section)
        fixed = {k: float(mech._value(v, pv, f"{s.path}.fixed.{k}")) for k, v in s.fixed.items()}
        out[s.name] = Section(s.name, s.phase, ev, fixed=fixed, ignore=tuple(s.ignore),
                              relation=dict(s.relation), holds=dict(s.holds),
                              conserved=tuple(s.conserved), doc=s.doc)
    return out
