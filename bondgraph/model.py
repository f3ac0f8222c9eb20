"""One description for every model: graph, parameter sets, initial states, phases, events, outputs.

A :class:`ModelSpec` is data (plus, for models written in Python, a few hooks).
Every built-in model, every model file and the Linkage Leg is one, and the
command line (``simulate``, ``sweep``, ``compile``, ``draw``, ``equations``,
``study``) takes any of them. Nothing here derives or compiles; the graph is
built only when asked for (:attr:`ModelSpec.build`), so reading a spec needs
neither sympy nor numba.

The pieces::

    ModelSpec
      build()            -> BondGraph           the model's bond graph
      parameter_sets     name -> ParameterSet   named values of the graph parameters,
                                                per-phase values and named initial states
      phases             name -> Phase | PhaseSequence
      events             name -> EventDef       compiled into the kernels
      outputs            name -> expression     the quantities that matter (th1, loop gap, ...)
      removable          name -> parameters     elements that `--zero` can set to 0
      bounds             parameter -> Bound     physical ranges checked for every value

How a run's parameter values are formed, in this order (later wins)::

    graph defaults < parameter set values < phase.params < set.phase_values[phase]
      < zeroed elements (0) < explicit overrides (--set)

and then checked once (:meth:`ModelSpec.check_values`): bounds, then the
model's own relations (:attr:`ModelSpec.relations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from .errors import ModelError

__all__ = [
    "Bound",
    "EventDef",
    "ParameterSet",
    "Phase",
    "PhaseSequence",
    "Transition",
    "Mode",
    "Guard",
    "LinearReset",
    "Hybrid",
    "Section",
    "ModelSpec",
]


@dataclass(frozen=True)
class Bound:
    """A physical range of a parameter: ``low <= v <= high`` (``<`` where strict).

    Attributes
    ----------
    low, high : float or None
        None: unbounded on that side.
    strict_low, strict_high : bool
    why : str
        What the parameter is, for the message (``"a length"``, ``"a mass"``).
    """

    low: float | None = None
    high: float | None = None
    strict_low: bool = False
    strict_high: bool = False
    why: str = ""

    def problem(self, name: str, value: float) -> str | None:
        """The message if ``value`` is outside the range, else None."""
        if not math.isfinite(value):
            return f"`{name}` = {value!r}: must be a finite number"
        lo, hi = self.low, self.high
        bad_lo = lo is not None and (value <= lo if self.strict_low else value < lo)
        bad_hi = hi is not None and (value >= hi if self.strict_high else value > hi)
        if not (bad_lo or bad_hi):
            return None
        parts = []
        if lo is not None:
            parts.append(f"{'>' if self.strict_low else '>='} {lo:g}")
        if hi is not None:
            parts.append(f"{'<' if self.strict_high else '<='} {hi:g}")
        what = f" ({self.why})" if self.why else ""
        return f"`{name}` = {value!r}: must be {' and '.join(parts)}{what}"


#: Common ranges.
NONNEGATIVE = Bound(0.0, why="a mass, inertia, stiffness or damping cannot be negative")
POSITIVE = Bound(0.0, strict_low=True, why="a length must be positive")


@dataclass(frozen=True)
class EventDef:
    """An event function ``g(x, u, p, t) = 0``, compiled into the model's kernels.

    Attributes
    ----------
    expr : str
        In the state, input, parameter, output and rate names and ``t``
        (parsed by :func:`bondgraph.expressions.parse_expression`).
    terminal : bool
        Default: stop at the first root.
    direction : int
        -1 falling, +1 rising, 0 both.
    doc : str
    """

    expr: str
    terminal: bool = False
    direction: int = 0
    doc: str = ""

    def __post_init__(self):
        if self.direction not in (-1, 0, 1):
            raise ModelError(f"event: `direction` must be -1, 0 or +1, got {self.direction!r}")


@dataclass(frozen=True)
class ParameterSet:
    """Named values of a model's parameters, and its named initial states.

    Attributes
    ----------
    name : str
    values : mapping of str -> float
        Graph parameters set by this set (the rest keep their graph defaults).
    phase_values : mapping of str -> mapping of str -> float
        Per phase, values that override `values` in that phase (a stance knee
        spring, a swing hip gain).
    initial_states : mapping of str -> mapping of str -> float
        Named initial states: state name -> value (unlisted states start at 0).
    source : str
        Where it came from: a file path, or ``"built-in"``.
    doc : str
    """

    name: str
    values: Mapping[str, float] = field(default_factory=dict)
    phase_values: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    initial_states: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    source: str = "built-in"
    doc: str = ""
    #: per phase, a default duration (s) that overrides the phase's own
    durations: Mapping[str, float] = field(default_factory=dict)
    #: the model-specific object the set was read into (e.g. LegParameters), for hooks
    data: Any = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Phase:
    """One phase: a parameter choice, the events that run, how it ends, where it starts.

    Attributes
    ----------
    name : str
    doc : str
    params : mapping of str -> float
        Parameter values this phase sets (before the parameter set's own
        ``phase_values`` for it).
    events : mapping of str -> mapping, or None
        The events active in this phase, each ``{"terminal": bool, "direction": int}``
        (missing keys keep the event's defaults); events not listed are off.
        None: every event of the model with its defaults.
    t_end : float or None
        Default duration (s). With a terminal event, the longest it may last.
        None: the caller must give it.
    dt : float or None
        Default output step (s); None: ``t_end / 1000``.
    x0 : str
        The name of the parameter set's initial state this phase starts from.
    options : mapping of str -> tuple of str
        Choices the phase offers (``--option NAME=VALUE``), each with its
        allowed values, the first the default; the `prepare` hook reads them
        from ``context["options"]``.
    prepare : callable, optional
        Hook for models written in Python: ``prepare(context) -> (values, u)``
        given a :class:`dict` context (``values``, ``zero``, ``parameter_set``,
        ``overrides``, ``model``, ``phase``, ``rtol``, ``atol``); returns the
        parameter values to use and an input table (``(times, values)`` or None).
        The Linkage Leg's swing uses it for the hip-torque replay.
    """

    name: str
    doc: str = ""
    params: Mapping[str, float] = field(default_factory=dict)
    events: Mapping[str, Mapping] | None = None
    t_end: float | None = None
    dt: float | None = None
    x0: str = "default"
    options: Mapping[str, tuple] = field(default_factory=dict)
    prepare: Callable | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Transition:
    """What happens between two phases of a sequence: on `event`, set `reset`, then go on."""

    event: str
    reset: Mapping[str, float] = field(default_factory=dict)
    doc: str = ""


@dataclass(frozen=True)
class PhaseSequence:
    """Phases run one after another, each ended by the event of its transition.

    ``phases[k]`` runs until ``transitions[k].event``; its state at the event,
    with ``transitions[k].reset`` applied, starts ``phases[k + 1]``. Time runs on.
    """

    name: str
    phases: tuple
    transitions: tuple
    doc: str = ""
    t_max: float = 10.0

    def __post_init__(self):
        if len(self.transitions) != len(self.phases) - 1:
            raise ModelError(
                f"phase sequence {self.name!r}: {len(self.phases)} phases need "
                f"{len(self.phases) - 1} transitions, got {len(self.transitions)}")


@dataclass(frozen=True)
class Mode:
    """One mode of a :class:`Hybrid` phase: parameter values and the events active in it.

    Every mode runs the same compiled kernels; modes differ only through parameters
    (a contact-engaged flag, a leg-held flag), so switching never recompiles.

    Attributes
    ----------
    name : str
    params : mapping of str -> float
        Parameter values the mode sets (applied on entering it, after the reset).
    events : mapping of str -> mapping
        Events active in the mode besides its guards, each ``{"terminal": bool,
        "direction": -1|0|1}`` (missing keys keep the event's defaults); a guard
        listed here takes its ``direction`` from here. A terminal event that
        guards no transition ends the run (status ``EVENT``, e.g. a fall).
    final : bool
        The mode needs no outgoing transition: the run stays in it until the end.
    doc : str
    """

    name: str
    params: Mapping[str, float] = field(default_factory=dict)
    events: Mapping[str, Mapping] = field(default_factory=dict)
    final: bool = False
    doc: str = ""


@dataclass(frozen=True)
class LinearReset:
    """A reset by a small linear solve ``A(x, p) z = b(x, p)`` (e.g. a plastic impact).

    ``A`` and ``b`` are expressions of the state, parameters and ``t`` just
    before the event; ``z`` is solved in compiled code (LU with partial
    pivoting; a pivot below 1e-12 times the largest entry is status
    ``SINGULAR_IMPACT``). Unknowns that are state names become the new state;
    the others are auxiliary (impulses, multipliers).

    Attributes
    ----------
    unknowns : tuple of str
        ``z``, in order: state names or new auxiliary names.
    A : tuple of tuple of str
        ``len(unknowns) x len(unknowns)`` expressions.
    b : tuple of str
        ``len(unknowns)`` expressions.
    nonnegative : tuple of str
        Unknowns that must come out >= 0 (an impulse must push); a negative one
        ends the run with status ``IMPULSE_SIGN`` naming it.
    doc : str
    """

    unknowns: tuple
    A: tuple
    b: tuple
    nonnegative: tuple = ()
    doc: str = ""


@dataclass(frozen=True)
class Guard:
    """A transition of a :class:`Hybrid` phase: on `event` in `source`, reset, go to `target`.

    Attributes
    ----------
    source, event, target : str
        The event must be terminal there (it is made so in `source`).
    reset : mapping of str -> str or float
        State or parameter name -> expression of the state, parameters and ``t``
        just before the event (and the model's outputs that need no rates). All
        are evaluated first, then applied together.
    solve : LinearReset, optional
        Further new values from a linear solve (evaluated at the same point).
    name : str
        Default ``"<source>-><target>"``.
    doc : str
    """

    source: str
    event: str
    target: str
    reset: Mapping[str, Any] = field(default_factory=dict)
    solve: LinearReset | None = None
    name: str = ""
    doc: str = ""

    @property
    def label(self) -> str:
        return self.name or f"{self.source}->{self.target}"


@dataclass(frozen=True)
class Hybrid:
    """A hybrid phase: modes, the transitions between them (a directed graph, cycles allowed).

    Run by one compiled driver with no Python between modes (see docs/hybrid.md).

    Attributes
    ----------
    name : str
    modes : tuple of Mode
    transitions : tuple of Guard
    initial_mode : str, optional
        Default: the first mode.
    t_max : float
        Default duration (s): the longest a run lasts.
    section : str, optional
        The default section event for ``strides`` (a Poincare section, e.g. apex).
    doc : str
    x0 : str
        The parameter set's initial state the run starts from.
    dt : float, optional
        Default output step.
    """

    name: str
    modes: tuple
    transitions: tuple = ()
    initial_mode: str | None = None
    t_max: float = 10.0
    section: str | None = None
    doc: str = ""
    x0: str = "default"
    dt: float | None = None

    def __post_init__(self):
        where = f"hybrid phase {self.name!r}"
        problems = []
        names = [m.name for m in self.modes]
        if not names:
            raise ModelError(f"{where}: give at least one mode")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            problems.append(f"mode name(s) {dup} given twice")
        if self.initial_mode is not None and self.initial_mode not in names:
            problems.append(f"initial mode {self.initial_mode!r} is not a mode; modes: "
                            f"{', '.join(names)}")
        seen = set()
        for tr in self.transitions:
            for role, m in (("source", tr.source), ("target", tr.target)):
                if m not in names:
                    problems.append(f"transition {tr.label!r}: {role} {m!r} is not a mode; "
                                    f"modes: {', '.join(names)}")
            if (tr.source, tr.event) in seen:
                problems.append(f"two transitions leave mode {tr.source!r} on event "
                                f"{tr.event!r}; give each (mode, event) one transition")
            seen.add((tr.source, tr.event))
        labels = [tr.label for tr in self.transitions]
        dup = sorted({n for n in labels if labels.count(n) > 1})
        if dup:
            problems.append(f"transition name(s) {dup} given twice; name them (Guard.name)")
        for m in self.modes:
            if not m.final and not any(tr.source == m.name for tr in self.transitions):
                problems.append(f"mode {m.name!r} has no outgoing transition; add one or "
                                "declare it final (Mode(..., final=True))")
        if not (isinstance(self.t_max, (int, float)) and math.isfinite(self.t_max)
                and self.t_max > 0):
            problems.append(f"`t_max` must be a positive number of seconds, got {self.t_max!r}")
        _raise(where, problems)

    @property
    def mode_names(self) -> tuple:
        return tuple(m.name for m in self.modes)

    @property
    def first_mode(self) -> str:
        return self.initial_mode or self.modes[0].name

    def check(self, *, states, params, events, outputs=()) -> None:
        """Check every name against a model; one ModelError listing every problem.

        Parameters
        ----------
        states, params, events, outputs : collection of str
        """
        where = f"hybrid phase {self.name!r}"
        states, params, events = set(states), set(params), set(events)
        problems = []
        if self.section is not None and self.section not in events:
            problems.append(f"section {self.section!r} is not an event of the model; events: "
                            f"{', '.join(sorted(events)) or '(none)'}")
        for m in self.modes:
            bad = [e for e in m.events if e not in events]
            if bad:
                problems.append(f"mode {m.name!r} uses unknown event(s) {bad}")
            bad = [k for k in m.params if k not in params]
            if bad:
                problems.append(f"mode {m.name!r} sets unknown parameter(s) {bad}")
        modes = {m.name: m for m in self.modes}
        for tr in self.transitions:
            w = f"transition {tr.label!r}"
            if tr.event not in events:
                problems.append(f"{w}: guard event {tr.event!r} is not an event of the model; "
                                f"events: {', '.join(sorted(events)) or '(none)'}")
            for k in tr.reset:
                if k not in states and k not in params:
                    problems.append(f"{w} resets {k!r}, which is neither a state nor a "
                                    "parameter")
                elif k in params and tr.target in modes and k in modes[tr.target].params:
                    problems.append(f"{w} resets parameter {k!r}, which its target mode "
                                    f"{tr.target!r} sets to a constant: the reset would be lost")
            ls = tr.solve
            if ls is None:
                continue
            m = len(ls.unknowns)
            if m == 0 or len(set(ls.unknowns)) != m:
                problems.append(f"{w}: the linear reset needs distinct unknowns, got "
                                f"{list(ls.unknowns)}")
            if len(ls.A) != m or any(len(row) != m for row in ls.A):
                problems.append(f"{w}: the linear reset's `A` must be {m} x {m} (one row and "
                                "column per unknown)")
            if len(ls.b) != m:
                problems.append(f"{w}: the linear reset's `b` must have {m} entries")
            for z in ls.unknowns:
                if z in params:
                    problems.append(f"{w}: unknown {z!r} of the linear reset is a parameter")
                if z in tr.reset:
                    problems.append(f"{w}: {z!r} is both reset and solved for")
                if z not in states and (z in events or z in outputs):
                    problems.append(f"{w}: auxiliary unknown {z!r} clashes with a model name")
            bad = [z for z in ls.nonnegative if z not in ls.unknowns]
            if bad:
                problems.append(f"{w}: `nonnegative` names {bad}, which are not unknowns")
        _raise(where, problems)


@dataclass(frozen=True)
class Section:
    """A Poincare section of a hybrid phase and what a return map on it removes (gait metadata).

    Read by gait analysis (``bondleg gait --section NAME``); nothing here runs.

    Attributes
    ----------
    name : str
        The section's name (``"apex"``, ``"heel-strike"``); any text.
    phase : str
        The hybrid phase whose strides cross it.
    event : str
        The event crossed once per stride (for a guard, the state after its reset).
    fixed : mapping of str -> float
        States the section fixes (``{"body_vy": 0.0}`` at an apex): not map coordinates.
    ignore : tuple of str
        Cyclic states the map ignores (``("body_x",)``), carried at the reference value.
    relation : mapping of str -> str
        Outputs that are zero on the section, each with the state it eliminates
        (``{"heel_strike_gap": "swing_theta"}``): always held at 0.
    holds : mapping of str -> str
        Conserved outputs that a map may hold (``--hold energy``), each with the state
        a held value eliminates (``{"energy": "body_vx"}``).
    conserved : tuple of str
        Outputs the strides conserve (their multiplier 1 is trivial when not held).
    doc : str
    """

    name: str
    phase: str
    event: str
    fixed: Mapping[str, float] = field(default_factory=dict)
    ignore: tuple = ()
    relation: Mapping[str, str] = field(default_factory=dict)
    holds: Mapping[str, str] = field(default_factory=dict)
    conserved: tuple = ()
    doc: str = ""


def _raise(where: str, problems: list) -> None:
    if len(problems) == 1:
        raise ModelError(f"{where}: {problems[0]}")
    if problems:
        raise ModelError(f"{where}: {len(problems)} problems:\n"
                         + "\n".join(f"  - {p}" for p in problems))


@dataclass(frozen=True)
class ModelSpec:
    """A model: its bond graph and everything a run needs besides the equations.

    Attributes
    ----------
    name : str
        The name ``--model`` takes for a built-in (``"linkage-leg"``).
    description : str
    build : callable () -> BondGraph
        Builds the graph (called only when the equations are needed).
    source : str
        ``"built-in"``, or the model file / Python builder it was read from.
    parameter_sets : mapping of str -> ParameterSet
        At least one; the first is the default unless `default_parameter_set` says.
    default_parameter_set : str or None
    load_parameter_set : callable (path) -> ParameterSet, optional
        Reads a parameter file of this model's own format (the Linkage Leg's JSON).
    phases : mapping of str -> Phase, PhaseSequence or Hybrid
        At least one; the first is the default unless `default_phase` says.
    default_phase : str or None
    events : mapping of str -> EventDef
    outputs : mapping of str -> str
        Named expressions (of states, parameters, inputs, rates, ``t``) added to
        the compiled outputs and written beside the states (``th1``, ``th2``,
        a loop's closure gap).
    removable : mapping of str -> tuple of str
        Elements ``--zero`` may remove, each the parameters set to 0.
    bounds : mapping of str -> Bound
        Physical ranges of parameters, checked for every value however it was set.
    relations : callable (values) -> list of str, optional
        Further checks across parameters (a parallelogram's equal sides); each
        returned string is a problem.
    state_check : callable (x: dict, values: dict) -> list of str, optional
        Checks an initial state (a closed chain's loop gap); each string is a problem.
    assemble : callable (x: dict, values: dict, given: set) -> dict, optional
        Completes an initial state from the coordinates given (`given`: the
        states the user set) so that the constraints hold.
    plot : tuple of str
        Outputs or states to plot by default (``simulate --plot``), grouped by unit.
    units : mapping of str -> str
        Units of states and outputs, for plot labels and exports.
    tolerances : (float, float) or None
        The model's default ``(rtol, atol)`` (None: 1e-6 and 1e-9).
    transform : callable (DerivedSystem) -> DerivedSystem, optional
        Applied to the derived equations before they are compiled (a closed
        chain's drift hold adds its correction this way).
    key : str
        Extra text that identifies this model's content (a file's hash), for caches.
    energy : mapping or callable () -> mapping, optional
        The roles of sources in the energy outputs (:mod:`bondgraph.energy`):
        ``{"potentials": {label: (kind, expression, elements)}, "dissipative":
        {label: elements}}``, e.g. a body's weight as ``("gravity", "m*g*y",
        ("body.gravity",))``; the expressions in the derived system's names.
    geometry : callable (values) -> object with ``scene(run)``, optional
        What ``bondleg animate`` draws (:mod:`bondgraph.scene`): given the run's
        parameter values, an object whose ``scene(run)`` gives the bodies, joints,
        pins, contacts and points at every output time. None: nothing to draw.
    parameter_set_pattern : str
        How a short name of a parameter set reads in full (``"case{}"``: ``3`` is ``case3``);
        empty: names are taken as they are.
    diagnose : callable (x: dict, values: dict) -> list of str, optional
        When a run fails at its very start, the model's own expressions that are not
        finite there, each named (its file, field and line), for the message.
    rebuilt : bool
        True for a model made by running code on every load (a Python builder):
        the code's own text does not identify its equations (it may import other
        modules), so nothing is looked up by source; `key` is then a digest of
        what the code built, or empty (derived every time). Its kernels are still
        found by the content of the derived equations.
    sections : mapping of str -> Section
        Named Poincare sections of the hybrid phases, with the coordinates a return map
        removes (gait metadata, see :class:`Section`).
    """

    name: str
    description: str
    build: Callable
    source: str = "built-in"
    parameter_sets: Mapping[str, ParameterSet] = field(default_factory=dict)
    default_parameter_set: str | None = None
    load_parameter_set: Callable | None = field(default=None, compare=False, repr=False)
    phases: Mapping[str, Any] = field(default_factory=dict)
    default_phase: str | None = None
    events: Mapping[str, EventDef] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)
    removable: Mapping[str, tuple] = field(default_factory=dict)
    bounds: Mapping[str, Bound] = field(default_factory=dict)
    relations: Callable | None = field(default=None, compare=False, repr=False)
    state_check: Callable | None = field(default=None, compare=False, repr=False)
    assemble: Callable | None = field(default=None, compare=False, repr=False)
    plot: tuple = ()
    units: Mapping[str, str] = field(default_factory=dict)
    tolerances: tuple | None = None
    transform: Callable | None = field(default=None, compare=False, repr=False)
    key: str = ""
    energy: Any = field(default=None, compare=False, repr=False)
    geometry: Callable | None = field(default=None, compare=False, repr=False)
    rebuilt: bool = False
    diagnose: Callable | None = field(default=None, compare=False, repr=False)
    parameter_set_pattern: str = ""
    sections: Mapping[str, Section] = field(default_factory=dict)

    def __post_init__(self):
        if not self.parameter_sets:
            object.__setattr__(self, "parameter_sets",
                               {"default": ParameterSet("default", initial_states={"default": {}})})
        if not self.phases:
            object.__setattr__(self, "phases", {"default": Phase("default")})
        for ph in self.phases.values():
            if isinstance(ph, Hybrid):
                used = {tr.event for tr in ph.transitions}
                used |= {e for m in ph.modes for e in m.events}
                if ph.section is not None:
                    used.add(ph.section)
                bad = sorted(e for e in used if e not in self.events)
                if bad:
                    raise ModelError(
                        f"model {self.name!r}: hybrid phase {ph.name!r} uses unknown event(s) "
                        f"{bad}; events: {sorted(self.events) or '(none)'}")
            elif isinstance(ph, PhaseSequence):
                for sub in ph.phases:
                    if sub not in self.phases or isinstance(self.phases[sub], PhaseSequence):
                        raise ModelError(
                            f"model {self.name!r}: sequence {ph.name!r} runs {sub!r}, which is "
                            f"not a phase of the model")
                for tr in ph.transitions:
                    if tr.event not in self.events:
                        raise ModelError(
                            f"model {self.name!r}: sequence {ph.name!r} waits for event "
                            f"{tr.event!r}, which the model does not define")
            elif ph.events:
                bad = [e for e in ph.events if e not in self.events]
                if bad:
                    raise ModelError(
                        f"model {self.name!r}: phase {ph.name!r} uses unknown event(s) {bad}; "
                        f"events: {sorted(self.events) or '(none)'}")
        for name, sec in self.sections.items():
            ph = self.phases.get(sec.phase)
            if not isinstance(ph, Hybrid):
                raise ModelError(f"model {self.name!r}: section {name!r} is on phase "
                                 f"{sec.phase!r}, which is not a hybrid phase of the model")
            if sec.event not in self.events:
                raise ModelError(f"model {self.name!r}: section {name!r} crosses event "
                                 f"{sec.event!r}, which the model does not define")

    # ------------------------------------------------------------------ lookups
    def phase(self, name: str | None):
        """The phase (or sequence) `name`, default when None; a clear error otherwise."""
        if name is None:
            name = self.default_phase or next(iter(self.phases))
        if name not in self.phases:
            import difflib

            close = difflib.get_close_matches(str(name), list(self.phases), n=2)
            hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
            raise ModelError(
                f"model {self.name!r} has no phase {name!r}{hint}; its phases: "
                f"{', '.join(self.phases)}")
        return self.phases[name]

    def parameter_set(self, ref=None) -> ParameterSet:
        """A named parameter set, a short name the model expands (``parameter_set_pattern``,
        e.g. ``"set{}"`` reads ``2`` as ``set2``), or a parameter file path."""
        if isinstance(ref, ParameterSet):
            return ref
        if ref is None:
            ref = self.default_parameter_set or next(iter(self.parameter_sets))
        ref = str(ref)
        if ref in self.parameter_sets:
            return self.parameter_sets[ref]
        if self.parameter_set_pattern:
            long = self.parameter_set_pattern.format(ref)
            if long in self.parameter_sets:
                return self.parameter_sets[long]
        looks_like_file = ref.endswith((".json", ".toml")) or "/" in ref
        if looks_like_file:
            if self.load_parameter_set is None:
                raise ModelError(
                    f"model {self.name!r} reads no parameter files; its parameter sets: "
                    f"{', '.join(self.parameter_sets)}; change values with --set NAME=VALUE")
            return self.load_parameter_set(ref)
        raise ModelError(
            f"model {self.name!r} has no parameter set {ref!r}; its sets: "
            f"{', '.join(self.parameter_sets)}"
            + ("; or give a parameter file path" if self.load_parameter_set else ""))

    # ------------------------------------------------------------------ checks
    def check_values(self, values: Mapping[str, float], *, where: str = "") -> None:
        """Bounds, then relations; raise one ModelError listing every problem."""
        problems = []
        for name, b in self.bounds.items():
            if name in values:
                p = b.problem(name, float(values[name]))
                if p:
                    problems.append(p)
        for name, v in values.items():
            if not math.isfinite(float(v)) and name not in self.bounds:
                problems.append(f"`{name}` = {v!r}: must be a finite number")
        if not problems and self.relations is not None:
            problems.extend(self.relations(dict(values)))
        if problems:
            head = f"model {self.name!r}{' (' + where + ')' if where else ''}: "
            if len(problems) == 1:
                raise ModelError(head + problems[0])
            raise ModelError(head + f"{len(problems)} problems:\n" +
                             "\n".join(f"  - {p}" for p in problems))
