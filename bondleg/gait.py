"""Periodic gaits of any model with a hybrid phase: return map, fixed point, Floquet multipliers.

``bondleg gait`` and :meth:`bondleg.runtime.Model.gait` build a :class:`gaits.ReturnMap` from a
model's hybrid phase and hand it to :mod:`gaits` (Newton, multipliers, continuation, stability
maps)::

    setup = setup_gait(model, section="apex", hold=[("energy", None)])
    result = analyse(setup, vary=[("alpha", np.linspace(1.15, 1.21, 13))])
    result.points, result.stable_ranges(), result.write_csv("gait.csv")

The stride is :meth:`codegen.hybrid.CompiledHybrid.strides` (a batch of runs, compiled, no
Python between modes) through :class:`HybridStride`, a module-level callable that pickles with
its compiled model, so stability maps run on the sweep executors.

The section's coordinates
-------------------------
The map works on the state at the section crossing. What it cannot change is removed:

- **cyclic coordinates** (``--ignore``; default: the model's declaration, else found): a
  coordinate ``c`` is cyclic when shifting it shifts the next crossing by the same amount and
  changes nothing else (the horizontal position of a runner);
- **the section's own coordinates**: the crossings from the initial state and from states
  perturbed along every coordinate all lie on the section; a coordinate that takes one value
  at all of them is fixed by it (``body_vy = 0`` at an apex), and where none is, the crossings
  must lie on a plane (``th_st + th_sw = 2 gamma`` at a heel strike), which is held by
  eliminating the coordinate that weighs most in it;
- **held outputs** (``--hold energy[:body_vx]``): kept at the initial state's value by
  eliminating one coordinate (the model's declaration, else the one that carries the largest
  share of the output, ``|x_c dh/dx_c|``); a held output must be conserved by the stride.

Each removed direction is a trivial multiplier, named in the results: 0 for the section, 1 for
a cyclic coordinate and for a held quantity.

Declared sections
-----------------
A model may declare its sections (``[sections.NAME]`` of a model file,
:class:`bondgraph.model.Section` in ``ModelSpec.sections``): the event crossed, the coordinates
it fixes, the cyclic ones ignored, ``relation`` (outputs held at 0, each eliminating a state:
the heel-strike plane of a walker, the closure of a loop), ``holds`` (the state a held output
eliminates) and ``conserved`` (outputs whose multiplier 1 is trivial when not held).
``--section NAME`` (or ``section=``) takes the declaration of that name, and with no section
given the declaration whose event is the phase's section; its choices are then used instead of
being found (``--detect``, ``declared=False``, finds them from the strides anyway). An ignored
coordinate is checked on the probe strides: cyclic (its shift shifts the next crossing by the
same amount: multiplier 1) or forgotten (the stride does not depend on it, such as a spring's
deflection reset at touchdown: multiplier 0); a declared one that is neither is refused.
When the section fixes a coordinate, its relations are constraints of the state (a closed
loop) rather than the section, and give no multiplier.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from bondgraph.errors import ModelError

from .gait_stride import DEFAULT_ATOL, DEFAULT_RTOL, HybridStride, LinearForm, SectionOutput

__all__ = ["DEFAULT_RTOL", "DEFAULT_ATOL", "HybridStride", "SectionOutput", "LinearForm",
           "GaitSetup", "GaitResult", "setup_gait", "analyse", "gait", "declared_section",
           "parse_vary", "make_executor"]


def make_executor(workers):
    """The executor of a stability map's chunks (the one place executors are imported from)."""
    from reduction.executors import make_executor as _make

    return _make(workers, backend="processes") if workers else _make(None)


# ----------------------------------------------------------------------------- setup
@dataclass(frozen=True, repr=False, eq=False)
class GaitSetup:
    """A model's return map, ready for :func:`analyse`.

    Attributes
    ----------
    model : bondleg.runtime.Model
    phase, section : str
    rmap : gaits.ReturnMap
    stride : HybridStride
    fixed : dict
        Section coordinate -> the value the section fixes.
    relation : tuple or None
        ``(coordinate eliminated, weights w)`` of a found section that is a plane ``w . x = c``;
        ``(coordinate eliminated, output)`` of a declared relation.
    ignore : tuple of str
    holds : tuple of (output, coordinate)
    trivial : tuple of (multiplier, label)
        The trivial multipliers of the directions removed.
    notes : tuple of str
        What was chosen and why (printed by the command).
    values : dict
        The parameter values of the run (names -> value).
    parameter_set : str
    declared : bool
        Whether the model's declared section chose the coordinates (else they were found).
    constraints : tuple of (output, coordinate)
        Outputs of the state held at 0 besides the section (a loop's closure), each giving
        the coordinate eliminated; they remove no direction of the map's state space.
    multipliers : str
        How the fixed points' multipliers are taken (:func:`setup_gait`).
    """

    model: object
    phase: str
    section: str
    rmap: object
    stride: HybridStride
    fixed: dict
    relation: tuple | None
    ignore: tuple
    holds: tuple
    trivial: tuple
    notes: tuple
    values: dict
    parameter_set: str
    declared: bool = False
    constraints: tuple = ()
    multipliers: str = "differences"

    def __repr__(self) -> str:
        return (f"GaitSetup({self.model.name!r}, phase {self.phase!r}, section "
                f"{self.section!r}, {self.rmap!r})")

    def trivial_text(self) -> str:
        return ", ".join(f"{v:g} ({lab})" for v, lab in self.trivial)


def _hybrid_phase(model, phase):
    from bondgraph.model import Hybrid

    spec = model.spec
    names = [n for n, ph in spec.phases.items() if isinstance(ph, Hybrid)]
    if phase is None:
        ph = spec.phase(None)
        if isinstance(ph, Hybrid):
            return ph
        if not names:
            raise ModelError(f"model {model.name!r} has no hybrid phase (modes, transitions "
                             "and a section); a gait needs one (docs/hybrid.md)")
        return spec.phases[names[0]]
    ph = spec.phase(phase)
    if not isinstance(ph, Hybrid):
        raise ModelError(f"phase {ph.name!r} of {model.name!r} is not a hybrid phase: a gait "
                         "needs modes and a section; "
                         + (f"its hybrid phases: {', '.join(names)}" if names
                            else "the model has none"))
    return ph


def _section_name(cm, name: str) -> str:
    if name in cm.event_names:
        return name
    alt = name.replace("-", "_")
    if alt in cm.event_names:
        return alt
    raise ModelError(f"`--section {name}`: not an event of {cm.name!r}; its events: "
                     f"{', '.join(cm.event_names) or '(none)'}")


def _state(cm, name: str, flag: str) -> str:
    if name not in cm.state_index:
        import difflib

        close = difflib.get_close_matches(name, cm.state_names, n=2)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ModelError(f"`{flag}`: `{name}` is not a state of {cm.name!r}{hint}; states: "
                         f"{', '.join(cm.state_names)}")
    return name


def _probe(stride, x, p):
    """Strides from `x` and from `x` shifted along every coordinate (one batch)."""
    n = x.size
    d = 1e-3 * np.maximum(1.0, np.abs(x))
    X = np.repeat(x[None, :], n + 1, axis=0)
    X[1 + np.arange(n), np.arange(n)] += d
    Xn, T, st = stride(X, np.repeat(p[None, :], n + 1, axis=0))
    return X, Xn, T, st, d



def _events_of_failed_stride(model, phase, params, zero, overrides, names, x_init,
                             t_max) -> str:
    """The events a failed stride met, named with their times (``fall at 0.8148 s``), from one
    ordinary run of the phase from the same state; empty when that run cannot say."""
    try:
        run = model.simulate(phase, params, zero=zero, overrides=overrides,
                             x0=dict(zip(names, (float(v) for v in x_init))),
                             t_end=None if t_max is None else float(t_max))
    except Exception:  # noqa: BLE001 - only a better message is at stake; the error stands
        return ""
    evs = getattr(run, "t_events", None) or {}
    return "; ".join(f"{k} at {float(v[0]):.6g} s" for k, v in evs.items() if len(v))

def setup_gait(model, phase=None, *, section=None, ignore=None, hold=(), params=None,
               overrides=None, x0=None, initial=None, zero=(), options=None, rtol=None,
               atol=None, method="dopri5", max_steps=1_000_000, t_max=None,
               strides: int = 1, declared: bool = True,
               multipliers: str = "differences") -> GaitSetup:
    """The return map of a model's hybrid phase on a section (module docstring).

    Parameters
    ----------
    model : bondleg.runtime.Model
        A loaded model (:func:`bondleg.load_model`); :meth:`Model.gait` calls this.
    phase : str, optional
        Default: the default phase if hybrid, else the first hybrid phase.
    section : str, optional
        A declared section's name, or an event (default: the declaration whose event is the
        phase's section, else the phase's section event).
    ignore : sequence of str, optional
        Cyclic coordinates; None: the model's declaration, else those found; ``()``: none.
    hold : sequence of (output, coordinate or None)
        Outputs held at the initial state's value, each by eliminating a coordinate.
    params, overrides, x0, initial, zero, options
        As in :meth:`bondleg.runtime.Model.simulate` (``--params``, ``--set``, ``--x0``, ...).
    rtol, atol : float, optional
        The strides' tolerances (default :data:`DEFAULT_RTOL`, :data:`DEFAULT_ATOL`).
    method, max_steps : str, int
    t_max : float, optional
        The longest a stride may last (default the phase's ``t_max``).
    strides : int
        Section crossings per map step (2: the map of a period-two gait).
    declared : bool
        Use the model's declared section (module docstring); False: find its coordinates
        from the strides (``--detect``).
    multipliers : {"differences", "variational"}
        The converged fixed points' Jacobian (``--multipliers``): Richardson-extrapolated
        central differences of strides (default), or the stride's variational equations
        with the saltation of every transition
        (:func:`codegen.hybrid_jacobian.stride_jacobian`: more accurate, about a millisecond
        more per fixed point; in this process only, one crossing per map step, and a section
        that is no transition's guard). Newton iterates with the differences either way.

    Returns
    -------
    GaitSetup

    Raises
    ------
    ModelError
        On a name that the model does not have, a phase that is not hybrid, an output that
        is not conserved, or an initial state whose stride fails.
    """
    from gaits import Hold, ReturnMap

    if not hasattr(model, "compiled"):
        raise TypeError(f"setup_gait takes a loaded model (bondleg.load_model(name) or "
                        f"Model.gait), not {type(model).__name__}")
    if phase is None and section is not None and declared:
        phase = next((s.phase for s in getattr(model.spec, "sections", {}).values()
                      if s.name.replace("_", "-") == str(section).replace("_", "-")), None)
    ph = _hybrid_phase(model, phase)
    if options:
        raise ModelError(f"hybrid phase {ph.name!r} offers no options; got {sorted(options)}")
    strides = int(strides)
    if strides < 1:
        raise ModelError(f"`--strides {strides}`: a map step is at least one stride")
    cm = model.compiled()
    decl = declared_section(model.spec, ph, section) if declared else None
    if decl is not None:
        sec = _section_name(cm, decl.event)
    else:
        sec = section if section is not None else ph.section
        if sec is None:
            raise ModelError(f"hybrid phase {ph.name!r} of {model.name!r} names no section; "
                             f"give `--section EVENT` (events: {', '.join(cm.event_names)})")
        sec = _section_name(cm, sec)
    pset = model.parameter_set(params)
    values = model.values(ph.name, pset, zero=zero, overrides=overrides)
    p = cm.params(**values)
    x_init = model.initial_state(ph.name, pset, x0=x0, values=values, initial=initial)
    hy = model.hybrid(ph.name)
    rtol = DEFAULT_RTOL if rtol is None else float(rtol)
    atol = DEFAULT_ATOL if atol is None else float(atol)
    stride = HybridStride(hy, sec, n=strides, t_max=t_max, rtol=rtol, atol=atol, method=method,
                          max_steps=max_steps)
    notes = []
    names = cm.state_names
    n = len(names)
    where = f"section {decl.name!r} of {model.name!r}" if decl is not None else ""
    # ------------------------------------------------------------------ one probe batch
    X, Xn, T, st, d = _probe(stride, x_init, p)
    if st[0] != 0:
        why = stride.message(st[0]).rstrip(".")
        events = _events_of_failed_stride(model, ph.name, params, zero, overrides, names, x_init,
                                          t_max)
        raise ModelError(f"the stride from the initial state of {model.name!r} ({_fmt(names, x_init)}) "
                         f"fails: {why}{' (' + events + ')' if events else ''}; give an initial "
                         "state on a gait (--x0, --initial)")
    ok = st == 0
    # ------------------------------------------------------------------ cyclic coordinates
    if ignore is None and decl is not None:
        ignore = tuple(_state(cm, c, f"{where}: `ignore`") for c in decl.ignore)
        from_decl = True
    else:
        from_decl = False
    ignore_kind = {}
    if ignore is None:
        found = []
        for c in range(n):
            if ok[1 + c] and _shift_kind(Xn, T, d, c) == "cyclic":
                found.append(names[c])
                ignore_kind[names[c]] = "cyclic"
        ignore = tuple(found)
        if found:
            notes.append(f"ignoring {', '.join(found)}: the stride is invariant under shifts "
                         f"of {'it' if len(found) == 1 else 'them'} (--ignore to choose)")
    else:
        ignore = tuple(_state(cm, c, f"--ignore {c}") for c in ignore)
        for c in ignore:
            i = names.index(c)
            kind = _shift_kind(Xn, T, d, i, 1e-2) if ok[1 + i] else None
            if kind is None and from_decl:
                raise ModelError(f"{where}: `ignore` names {c!r}, but the stride depends on "
                                 "it (it is neither cyclic nor forgotten by the stride); "
                                 "remove it from `ignore`")
            ignore_kind[c] = kind or "cyclic"
    ign = {names.index(c) for c in ignore}
    # ------------------------------------------------------------------ the section's coordinates
    rows = [0] + [1 + c for c in range(n) if ok[1 + c] and c not in ign]
    C = Xn[rows]
    relation = None
    constraints = []
    holds_user = []
    for out_name, coord in hold:
        if out_name not in cm.output_names:
            outs = ", ".join(cm.output_names) or "(none)"
            raise ModelError(f"`--hold {out_name}`: not an output of {model.name!r}; outputs: "
                             f"{outs}")
        if coord is None and decl is not None:
            coord = decl.holds.get(out_name)
        if coord is not None:
            _state(cm, coord, f"--hold {out_name}:{coord}")
        holds_user.append((out_name, coord))
    if decl is not None:
        fixed = {_state(cm, k, f"{where}: `fixed`"): float(v) for k, v in decl.fixed.items()}
        rel = [(o, _state(cm, c, f"{where}: `relation`")) for o, c in decl.relation.items()]
        for o, _c in rel:
            if o not in cm.output_names:
                raise ModelError(f"{where}: `relation` names {o!r}, which is not an output")
        if not fixed and rel:
            # one event cuts one direction: the first relation is the section itself
            relation = rel[0]
            rel = rel[1:]
        constraints = rel
        bad = [k for k, v in fixed.items()
               if any(abs(C[r, names.index(k)] - v) > 1e-8 * max(1.0, abs(v))
                      for r in range(C.shape[0]))]
        if bad:
            raise ModelError(f"{where}: `fixed` gives {', '.join(bad)}, but the crossings of "
                             f"{sec!r} do not keep {'it' if len(bad) == 1 else 'them'} at "
                             "the value given; correct `fixed`")
        taken = set(ignore) | set(fixed) | {c for _o, c in rel}
        if relation is not None:
            taken.add(relation[1])
    else:
        fixed = _found_fixed(C, names, ign, model.spec.events.get(sec))
        taken = set(ignore) | set(fixed)
        if not fixed:
            relation = _found_plane(C, d, rows, names, ign, holds_user, sec)
            taken.add(relation[0])
            w = relation[1]
            notes.append(f"the section {sec!r} is the plane "
                         + " ".join(f"{w[c]:+.6g} {names[c]}" for c in range(n)
                                    if abs(w[c]) > 1e-9)
                         + f" = {float(C[0] @ w):.10g}; {relation[0]} follows from it")
    # the reference state on the section: the initial state if it is on it, else its crossing
    x_ref = x_init.copy()
    on = all(abs(x_init[names.index(k)] - v) <= 1e-9 * max(1.0, abs(v)) for k, v in fixed.items())
    if relation is not None and decl is None:
        w = relation[1]
        on = on and abs((x_init - Xn[0]) @ w) <= 1e-9 * max(1.0, abs(Xn[0] @ w))
    elif relation is not None:
        g = SectionOutput(hy, relation[0])(x_init[None], p[None])[0]
        on = on and abs(g) <= 1e-9
    if not on:
        x_ref = Xn[0].copy()
        notes.append("the initial state is not on the section: starting from its first "
                     f"crossing {_fmt(names, x_ref)}")
    # ------------------------------------------------------------------ holds
    hold_objs, holds = [], []
    for out_name, coord in holds_user:
        fn = SectionOutput(hy, out_name)
        if coord is None:
            coord = _pick_hold(fn, x_ref, p, names, taken)
            if coord is None:
                raise ModelError(f"`--hold {out_name}`: the output does not depend on any "
                                 "coordinate left in the map")
            notes.append(f"holding {out_name} by {coord} (the coordinate that carries most "
                         f"of it; --hold {out_name}:STATE to choose)")
        if coord in taken:
            raise ModelError(f"`--hold {out_name}:{coord}`: {coord} is already "
                             + ("ignored" if coord in ignore else "fixed by the section"
                                if coord in fixed else "eliminated")
                             + "; hold it by another coordinate")
        _check_conserved(fn, out_name, X, Xn, st, p)
        taken.add(coord)
        hold_objs.append(Hold(out_name, fn, coord))
        holds.append((out_name, coord))
    if relation is not None and decl is None:
        hold_objs.append(Hold(f"section {sec}", LinearForm(relation[1]), relation[0],
                              value=float(Xn[0] @ relation[1]), bounds=(-math.inf, math.inf)))
    elif relation is not None:
        hold_objs.append(Hold(relation[0], SectionOutput(hy, relation[0]), relation[1],
                              value=0.0, bounds=(-math.inf, math.inf)))
        relation = (relation[1], relation[0])
    for o, c in constraints:
        hold_objs.append(Hold(o, SectionOutput(hy, o), c, value=0.0,
                              bounds=(-math.inf, math.inf)))
    if constraints:
        notes.append("the state's constraints " + ", ".join(f"{o} = 0" for o, _c in constraints)
                     + " give " + ", ".join(c for _o, c in constraints))
    conserved = {}
    if decl is not None:
        held = {o for o, _c in holds}
        for o in decl.conserved:
            if o not in held:
                conserved[o] = SectionOutput(hy, o)
    trivial = ([(0.0, f"{k}: the section {sec}") for k in fixed]
               + ([(0.0, f"{relation[0]}: the section {sec}")] if relation else [])
               + [(1.0 if ignore_kind.get(c) == "cyclic" else 0.0,
                   f"{c}: cyclic" if ignore_kind.get(c) == "cyclic"
                   else f"{c}: forgotten by the stride") for c in ignore]
               + [(1.0, f"{o}: held") for o, _c in holds]
               + [(1.0, f"{o}: conserved") for o in conserved])
    left = [c for c in names if c not in taken]
    if not left:
        raise ModelError("no coordinate is left for the map: every state is fixed by the "
                         "section, ignored or held")
    mult_jac = _multiplier_jacobian(model, hy, stride, multipliers)
    rmap = ReturnMap(stride, names, x_ref, section=fixed, ignore=ignore, hold=tuple(hold_objs),
                     conserved=conserved, param_names=cm.param_names, params=p,
                     messages=stride.message, stride_tol=max(rtol, 1e-13),
                     multiplier_jacobian=mult_jac)
    name = decl.name if decl is not None else sec
    return GaitSetup(model, ph.name, name, rmap, stride, fixed, relation, tuple(ignore),
                     tuple(holds), tuple(trivial), tuple(notes),
                     dict(zip(cm.param_names, map(float, p))), pset.name,
                     decl is not None, tuple(constraints), multipliers)


#: the ways a fixed point's multipliers are taken (``--multipliers``)
MULTIPLIERS = ("differences", "variational")


def _multiplier_jacobian(model, hy, stride, multipliers):
    """None (differences), or the compiled stride Jacobian of ``multipliers="variational"``."""
    if multipliers not in MULTIPLIERS:
        raise ModelError(f"`--multipliers {multipliers}`: choose one of "
                         f"{', '.join(MULTIPLIERS)}")
    if multipliers == "differences":
        return None
    if stride.n != 1:
        raise ModelError(f"`--multipliers variational` takes one section crossing per map "
                         f"step; this map takes {stride.n} (`--strides`): use differences")
    guards = [t.name for t in hy.hybrid.transitions if t.event == stride.section]
    if guards:  # checked before the derivative kernels are compiled
        raise ModelError(f"`--multipliers variational` does not apply to section "
                         f"{stride.section!r} of {model.name!r}: it is also the guard of "
                         f"transition {guards[0]!r} (the variational stride needs a section "
                         "inside a mode, such as an apex); use differences")
    from codegen.errors import CodegenError
    from codegen.hybrid_jacobian import stride_jacobian

    try:
        return stride_jacobian(hy, model.system(), events=model.event_specs(),
                               section=stride.section, t_max=stride.t_max, rtol=stride.rtol,
                               atol=stride.atol, method=stride.method,
                               max_steps=stride.max_steps)
    except CodegenError as e:
        raise ModelError(f"`--multipliers variational` does not apply to section "
                         f"{stride.section!r} of {model.name!r}: {e}") from None


def declared_section(spec, phase, name=None):
    """The :class:`bondgraph.model.Section` a model declares for `phase` and `name`, or None.

    `name` is a section's name (``"heel-strike"``; ``-`` and ``_`` alike) or None: then the
    section whose event is the phase's own section event, if the model declares one.
    """
    secs = [s for s in getattr(spec, "sections", {}).values() if s.phase == phase.name]
    if name is None:
        if phase.section is None:
            return secs[0] if len(secs) == 1 else None
        return next((s for s in secs if s.event == phase.section), None)
    key = str(name).replace("_", "-")
    return next((s for s in secs if s.name.replace("_", "-") == key), None)


def _shift_kind(Xn, T, d, c, tol=1e-5):
    """How the stride answers a shift of coordinate `c` (probe row ``1 + c``).

    ``"cyclic"``: the next crossing shifts by the same amount and nothing else changes;
    ``"forgotten"``: nothing changes at all (the stride does not depend on it); else None.
    `tol` is the slope (change over shift) counted as none: 1e-5 to find them, 1e-2 to check
    a declared one (a stride sensitive to its own rounding must not refuse a true one).
    """
    diff = Xn[1 + c] - Xn[0]
    if abs(T[1 + c] - T[0]) > tol * d[c] * max(1.0, T[0]):
        return None
    shift = diff.copy()
    shift[c] -= d[c]
    off = {"cyclic": np.max(np.abs(shift)), "forgotten": np.max(np.abs(diff))}
    kind = min(off, key=off.get)
    return kind if off[kind] <= tol * d[c] else None


def _found_fixed(C, names, ign, event):
    """The coordinates that take one value at every crossing of the probe (section fixes)."""
    fixed = {}
    expr = getattr(event, "expr", "") or ""
    for c in range(len(names)):
        if c in ign:
            continue
        spread = np.max(C[:, c]) - np.min(C[:, c])
        if spread <= 1e-9 * max(1.0, abs(C[0, c])):
            v = float(C[0, c])
            if re.fullmatch(rf"\s*{re.escape(names[c])}\s*", expr) or abs(v) < 1e-12:
                v = 0.0 if abs(v) < 1e-9 else v
            fixed[names[c]] = v
    return fixed


def _found_plane(C, d, rows, names, ign, holds_user, sec):
    """``(coordinate eliminated, weights w)``: the plane the probe's crossings lie on."""
    n = len(names)
    cols = [c for c in range(n) if c not in ign]
    D = (C[1:] - C[0])[:, cols] / d[[r - 1 for r in rows[1:]]][:, None]
    if D.shape[0] < len(cols) - 1 or D.shape[0] == 0:
        raise ModelError(f"cannot find the coordinates the section {sec!r} fixes: too many "
                         "strides from states near the initial one failed")
    _U, s, Vt = np.linalg.svd(D)
    planar = s.size >= len(cols) and s[-1] <= 1e-6 * s[0]
    if not planar:
        raise ModelError(f"the section {sec!r} fixes no coordinate and its crossings do not "
                         "lie on a plane in the states: a curved section is not supported; "
                         "choose a section event that is a coordinate or a linear relation")
    w = np.zeros(n)
    w[cols] = Vt[-1]  # the normal: D w = 0 (D's columns are the states, unscaled)
    w /= np.max(np.abs(w))
    cand = [c for c in cols if abs(w[c]) >= 0.5 and names[c] not in {h[1] for h in holds_user}]
    if not cand:
        raise ModelError(f"the section {sec!r} relates states that are all held")
    return names[cand[-1]], w


def _check_conserved(fn, out_name, X, Xn, st, p):
    """Refuse to hold an output the stride does not conserve (initial and perturbed probes:
    a periodic orbit returns to its own value of anything, conserved or not)."""
    good = [r for r in range(X.shape[0]) if st[r] == 0]
    h = fn(np.vstack([X[good], Xn[good]]), np.repeat(p[None], 2 * len(good), axis=0))
    h0, h1 = h[:len(good)], h[len(good):]
    worst = int(np.argmax(np.abs(h1 - h0) / np.maximum(1.0, np.abs(h0))))
    if not (abs(h1[worst] - h0[worst]) <= 1e-6 * max(1.0, abs(h0[worst]))):
        raise ModelError(f"`--hold {out_name}`: the stride does not conserve {out_name} "
                         f"(from {h0[worst]:.10g} to {h1[worst]:.10g} over one stride "
                         + ("from the initial state" if good[worst] == 0 else
                            "from a state near the initial one")
                         + "); hold only a conserved output")


def _fmt(names, x) -> str:
    return ", ".join(f"{k}={v:.6g}" for k, v in zip(names, x))


def _pick_hold(fn, x, p, names, taken):
    """The coordinate that carries the largest share ``|x_c dh/dx_c|`` of an output."""
    free = [c for c, nm in enumerate(names) if nm not in taken]
    X = np.repeat(x[None, :], 2 * len(free), axis=0)
    h = 1e-6 * np.maximum(1.0, np.abs(x[free]))
    for k, c in enumerate(free):
        X[2 * k, c] += h[k]
        X[2 * k + 1, c] -= h[k]
    y = fn(X, np.repeat(p[None, :], X.shape[0], axis=0))
    grad = (y[0::2] - y[1::2]) / (2 * h)
    share = np.abs(grad * np.where(x[free] == 0, 1.0, x[free]))
    if not np.any(share > 0):
        return None
    return names[free[int(np.argmax(share))]]


# ----------------------------------------------------------------------------- analysis
def parse_vary(text: str):
    """``"alpha=1.15:1.21:13"`` -> ``("alpha", array of 13 values)``."""
    from .commands._common import number

    name, sep, rng = str(text).partition("=")
    name = name.strip()
    parts = rng.split(":")
    if not sep or not name or len(parts) != 3:
        raise ModelError(f"`--vary {text}`: expected NAME=START:STOP:N, e.g. "
                         "alpha=1.15:1.21:13")
    a = number(parts[0], f"`--vary {text}` START")
    b = number(parts[1], f"`--vary {text}` STOP")
    k = parts[2].strip()
    if not (k.isascii() and k.isdigit()) or not 1 <= int(k) <= 100_000:
        raise ModelError(f"`--vary {text}`: N must be a whole number from 1 to 100000")
    k = int(k)
    if k > 1 and a == b:
        raise ModelError(f"`--vary {text}`: START and STOP are equal; give N = 1 or a range")
    return name, np.linspace(a, b, k)


@dataclass(frozen=True, repr=False, eq=False)
class GaitResult:
    """What :func:`analyse` found.

    Attributes
    ----------
    setup : GaitSetup
    kind : {"point", "continuation", "map"}
    result : gaits.FixedPoint, gaits.Continuation or gaits.StabilityMap
    points : tuple of gaits.FixedPoint
        One per parameter point (grid order: rows of the first varied parameter).
    varied : tuple of str
    """

    setup: GaitSetup
    kind: str
    result: object
    points: tuple
    varied: tuple = field(default_factory=tuple)

    @property
    def n_converged(self) -> int:
        return sum(1 for fp in self.points if fp.ok)

    @property
    def n_stable(self) -> int:
        return sum(1 for fp in self.points if fp.stable)

    def stable_ranges(self) -> list:
        """A continuation's stable parameter ranges (refined ends), else ``[]``."""
        return self.result.stable_ranges() if self.kind == "continuation" else []

    def events(self) -> tuple:
        """A continuation's bifurcations (saddle-nodes, period doublings, ...)."""
        return tuple(self.result.events) if self.kind == "continuation" else ()

    def columns_and_rows(self):
        """The CSV's columns and rows (``gaits.table_rows`` plus the trivial multipliers)."""
        from gaits import table_columns, table_rows

        pts = list(self.points)
        cols = table_columns(pts, list(self.varied)) + ["trivial_multipliers"]
        rows = table_rows(pts, list(self.varied))
        triv = ";".join(f"{v:g}({lab})" for v, lab in self.setup.trivial)
        for fp, r in zip(pts, rows):
            r["trivial_multipliers"] = triv if fp.ok else ""
        return cols, rows

    def write_csv(self, path):
        """Write the table (one row per parameter point) atomically; returns the path."""
        import csv
        import io

        from bondgraph.files import atomic_output

        cols, rows = self.columns_and_rows()
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        with atomic_output(path, "w") as fh:
            fh.write(buf.getvalue())
        return path

    def figure(self, path=None, dpi: int = 150):
        """The stability map (two varied parameters) or the branch (one) as a figure.

        Saved to `path` atomically when given; returns the matplotlib Figure.
        """
        from .gait_plot import branch_figure, scale_and_label

        if self.kind == "point":
            raise ModelError("a figure needs --vary: one for the branch, two for the map")
        if self.kind == "continuation":
            return branch_figure(self, path, dpi=dpi)
        from gaits import plot_stability_map

        y, x = self.varied
        (fx, lx), (fy, ly) = scale_and_label(x), scale_and_label(y)
        fig = plot_stability_map(
            self.result, None, x=x, x_scale=fx, y_scale=fy, x_label=lx, y_label=ly, dpi=dpi,
            title=f"{self.setup.model.name}: stable gaits (section {self.setup.section})")
        if path is not None:
            from .plots import save_figure

            save_figure(fig, path, dpi=dpi)
        return fig


def analyse(setup: GaitSetup, vary=(), *, workers=None, progress=None, options=None,
            chunk_size=None) -> GaitResult:
    """Fixed point (no `vary`), continuation (one) or stability map (two).

    Parameters
    ----------
    setup : GaitSetup
    vary : sequence of (name, values)
    workers : int, optional
        Worker processes of a stability map (default: in this process).
    progress : callable (done, total), optional
        Cells finished, for a progress bar (maps) or points (continuation).
    options : gaits.NewtonOptions, optional
    """
    from gaits import continuation, find_fixed_point, stability_map

    rmap = setup.rmap
    vary = [(str(nm), np.asarray(v, dtype=float)) for nm, v in vary]
    for nm, _v in vary:
        if nm not in rmap.param_names:
            import difflib

            close = difflib.get_close_matches(nm, rmap.param_names, n=2)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ModelError(f"`--vary {nm}=...`: not a parameter of {setup.model.name!r}"
                             f"{hint}; parameters: {', '.join(rmap.param_names)}")
    if len(vary) > 2:
        raise ModelError("`--vary` at most twice (a continuation or a two-parameter map)")
    if len(vary) == 2 and vary[0][0] == vary[1][0]:
        raise ModelError(f"`--vary {vary[0][0]}` twice: vary two different parameters")
    if not vary:
        fp = find_fixed_point(rmap, options=options)
        return GaitResult(setup, "point", fp, (fp,))
    if len(vary) == 1:
        nm, vals = vary[0]
        if vals.size > 1 and not (np.all(np.diff(vals) > 0) or np.all(np.diff(vals) < 0)):
            raise ModelError(f"`--vary {nm}`: the values must increase or decrease")
        cont = continuation(rmap, nm, vals, options=options, progress=progress)
        return GaitResult(setup, "continuation", cont, tuple(cont.points), (nm,))
    if workers and setup.multipliers != "differences":
        raise ModelError(f"`--multipliers {setup.multipliers}` runs in this process only; "
                         "leave out `--workers` (or take the differences' multipliers)")
    ex = make_executor(workers)
    try:
        N = vary[0][1].size * vary[1][1].size
        parts = max(1, 4 * int(workers or 1))
        size = chunk_size or max(1, math.ceil(N / parts))

        def run_map(fn, shared, chunks):
            sizes = [len(c[0]) for c in chunks]
            return ex.map(fn, shared, chunks, sizes=sizes, progress=progress)

        smap = stability_map(rmap, vary[0], vary[1], map=run_map, chunk_size=size,
                             options=options)
    finally:
        ex.close()
    return GaitResult(setup, "map", smap, tuple(smap.points), (vary[0][0], vary[1][0]))


def gait(model, phase=None, *, vary=(), workers=None, progress=None, options=None,
         **setup_kw) -> GaitResult:
    """:func:`setup_gait` then :func:`analyse` (``Model.gait`` calls this)."""
    setup = setup_gait(model, phase, **setup_kw)
    return analyse(setup, vary, workers=workers, progress=progress, options=options)
