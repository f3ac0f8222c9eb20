"""Parameter sweeps of any model: grids, Latin hypercube and Sobol' samples, zeroed subsets.

A sweep is the product of three designs over one phase of one model::

    runs = grid points  x  sample points  x  element subsets
    grid:    --vary m2=0.2:1.5:50          50 values (linear; ``:log`` geometric; or a,b,c)
    sample:  --sample sobol:1024 --range k_knee=1500:3000 --range m3=0.2:0.6
             (scipy.stats.qmc, scrambled, seeded; lhs:N or random:N too)
    subsets: --subsets m1,m2,m3 --levels 0-3   every subset of those removable
             elements with 0..3 of them zeroed

Each run's values are formed and checked exactly as for ``bondleg simulate``
(:meth:`bondleg.runtime.Model.prepare`: parameter set < phase < zeroed
elements < ``--set`` < the run's own values, then bounds and relations); a run
whose values fail the checks is recorded with status
:data:`reduction.psweep.STATUS_INVALID` and the reason, and is not simulated.
The metrics of each run (:mod:`reduction.psweep`): status, message, method,
end time, final state, first time and count of every event, min and max of the
test quantities, and the cost against the baseline run (the phase with the
parameter set, ``--set`` and ``--zero`` alone)::

    J = sum_k sum_j (y_j(t_k) - y_base,j(t_k))^2     on the grid points both runs reached

Chunks of runs go to an executor (:mod:`reduction.executors`); a worker
rebuilds the model from its reference (a built-in name or a ``file.py:fn``
builder, which must exist at the same path on every worker) around the
compiled model it was sent, so nothing is derived per chunk. Results are bit
for bit the same on every executor and chunking.

Finished chunks are stored under ``<out>.parts/`` with a resume key that hashes
every input (the model's source, the parameter set's values, every design point,
tolerances, grid, versions): an interrupted sweep resumes, a changed input
starts afresh.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import pickle
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from bondgraph.errors import ModelError
from bondgraph.files import atomic_write
from bondgraph.model import Hybrid, PhaseSequence
from sweep import design as _design
from sweep.design import (
    MAX_RUNS,
    Axis,
    Sample,
    memory_bytes,
    parse_levels,
    parse_range,
    parse_sample,
    parse_vary,
)
from sweep.engine import map_ranges, simulate_metrics, todo_ranges
from sweep.errors import SweepError
from sweep.executors import InProcessExecutor, chunk_size_for
from sweep.metrics import (
    STATUS_INVALID,
    MetricPlan,
    empty_metrics,
    merge_metrics,
    metric_columns,
    take_metrics,
)
from sweep.table import write_table

from .models import resolve_spec
from .runtime import Model, load_model, package_digest
from .sweep_parts import load_parts, lock, parts_dir, store_part
from .sweep_rows import prepare_rows

__all__ = ["SweepSpec", "Axis", "Sample", "parse_vary", "parse_range", "parse_sample",
           "parse_levels", "plan", "run", "SweepOutcome", "write_table", "MAX_RUNS"]

_FORMAT = "bondleg.sweep/1"


@dataclass(frozen=True)
class SweepSpec:
    """Everything a sweep is (what ``bondleg sweep`` parses its flags into).

    Attributes
    ----------
    model : str
        What ``--model`` takes.
    phase, params : str or None
    sets : dict
        Fixed overrides (``--set``).
    zero : tuple of str
        Elements zeroed in every run (``--zero``).
    options : dict
        Phase options.
    axes : tuple of Axis
    sample : Sample or None
    subsets : tuple of str
        Removable elements whose subsets are swept.
    levels : tuple of int
        Subset sizes.
    test, extrema : tuple of str
        Quantities of the cost and of the extrema (empty: the model's default).
    scale : float
        Factor on the test quantities in the cost.
    t_end, dt, rtol, atol : float or None
    method : str
    max_steps : int
    x0 : dict
        Fixed initial values of states (``--x0``); a design name ``x0.<state>`` varies one.
    initial : str or None
        The parameter set's named initial state to start from (``--initial``).
    """

    model: str
    phase: str | None = None
    params: str | None = None
    sets: dict = field(default_factory=dict)
    zero: tuple = ()
    options: dict = field(default_factory=dict)
    axes: tuple = ()
    sample: Sample | None = None
    subsets: tuple = ()
    levels: tuple = ()
    test: tuple = ()
    extrema: tuple = ()
    scale: float = 1.0
    t_end: float | None = None
    dt: float | None = None
    rtol: float | None = None
    atol: float | None = None
    method: str = "dopri5"
    max_steps: int = 1_000_000
    x0: dict = field(default_factory=dict)
    initial: str | None = None


# ------------------------------------------------------------------------------ the plan
@dataclass(frozen=True)
class Plan:
    """A checked sweep: the design, the baseline, what each worker needs."""

    spec: SweepSpec
    model: object = field(repr=False)
    phase: str
    varied: tuple  # names of the design columns
    design: np.ndarray  # (n_points, n_varied)
    subsets: tuple  # tuple of tuples of element names
    n_runs: int
    task: object = field(repr=False)
    key: str = ""
    baseline: dict = field(default_factory=dict)

    def point_of(self, run: int) -> int:
        return run // len(self.subsets)

    def subset_of(self, run: int) -> int:
        return run % len(self.subsets)


def _default_test(model) -> tuple:
    cm = model.compiled()
    spec = model.spec
    known = set(cm.state_names) | set(cm.output_names)
    plot = tuple(q for q in spec.plot if q in known)
    if plot:
        return plot
    named = tuple(k for k in spec.outputs if k in cm.output_names)
    return named or tuple(cm.state_names)


def model_reference(model) -> str:
    """What rebuilds `model` in another process: its built-in name or its file reference."""
    return model.spec.name if model.spec.source == "built-in" else str(model.spec.source)


def _check_names(model, spec: SweepSpec) -> None:
    cm = model.compiled()
    unused = set(cm.spec.get("unused_params", ()))
    seen = {}
    for flag, names in (("--set", list(spec.sets)), ("--x0", [f"x0.{k}" for k in spec.x0]),
                        ("--vary", [a.name for a in spec.axes]),
                        ("--range", [r[0] for r in (spec.sample.ranges if spec.sample else ())])):
        for n in names:
            if n in seen:
                what = "initial state" if n.startswith("x0.") else "parameter"
                raise ModelError(f"{what} `{n}` is given by both `{seen[n]}` and `{flag}`; "
                                 f"give each {what} once")
            seen[n] = flag
            if n.startswith("x0."):
                if n[3:] not in cm.state_index:
                    close = difflib.get_close_matches(n[3:], cm.state_names, n=3)
                    hint = f" (did you mean {', '.join('x0.' + c for c in close)}?)" if close else ""
                    raise ModelError(f"`{flag}`: model {model.name!r} has no state `{n[3:]}`{hint}; "
                                     f"its states: {', '.join(cm.state_names)}")
                continue
            if n not in cm.param_index:
                close = difflib.get_close_matches(n, cm.param_names, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise ModelError(f"`{flag}`: model {model.name!r} has no parameter `{n}`{hint}; "
                                 f"its parameters: {', '.join(cm.param_names)}")
            if n in unused:
                raise ModelError(f"`{flag}`: parameter `{n}` of model {model.name!r} does not "
                                 "enter the equations (nothing uses it); varying it changes nothing")
    removable = model.spec.removable
    for flag, names in (("--zero", spec.zero), ("--subsets", spec.subsets)):
        for z in names:
            if z not in removable:
                avail = ", ".join(removable) or "(none: this model declares no removable elements)"
                raise ModelError(f"`{flag}`: {z!r} is not a removable element of model "
                                 f"{model.name!r}; removable: {avail}")
    both = set(spec.zero) & set(spec.subsets)
    if both:
        raise ModelError(f"`--zero` and `--subsets` both name {sorted(both)}; an element is either "
                         "always zeroed or swept")
    if len(set(spec.subsets)) != len(spec.subsets):
        raise ModelError("`--subsets`: an element is given twice")


def _design_size(spec: SweepSpec) -> tuple:
    """``(names, n_points)`` of the grid x sample product (the subsets are crossed later)."""
    names = [a.name for a in spec.axes]
    n_grid = math.prod(len(a.values) for a in spec.axes) if spec.axes else 1
    n_sample = spec.sample.n if spec.sample else 1
    if spec.sample:
        names += [r[0] for r in spec.sample.ranges]
    return tuple(names), n_grid * n_sample


def plan(model, spec: SweepSpec) -> Plan:
    """Check `spec` against `model` and build the design; nothing is simulated but the baseline.

    Raises
    ------
    ModelError
        Unknown or duplicated names, empty ranges, unknown subsets or levels, a sweep
        too large for this machine's memory, or a baseline run that fails.
    """
    model = load_model(model)
    ph = model.spec.phase(spec.phase)
    if isinstance(ph, Hybrid):
        raise ModelError(f"`--phase {ph.name}` is a hybrid phase; `bondleg sweep` runs plain "
                         "phases (sweep hybrid runs with CompiledModel.strides or `bondleg gait`)")
    if isinstance(ph, PhaseSequence):
        raise ModelError(f"`--phase {ph.name}` is a phase sequence; a sweep runs one phase at a "
                         f"time: sweep {' and '.join(repr(p) for p in ph.phases)} separately")
    if spec.sample is not None and not spec.sample.ranges:
        raise ModelError("`--sample` needs at least one `--range NAME=LO:HI` to sample")
    _check_names(model, spec)
    cm = model.compiled()
    names, n_points = _design_size(spec)
    subsets = _design.subsets(spec.subsets, spec.levels)
    n_runs = n_points * len(subsets)
    test = tuple(spec.test) or _default_test(model)
    extrema = tuple(spec.extrema) or test
    n_cols = (2 * cm.n_params + cm.n_states + 2 * len(cm.event_names) + 2 * len(extrema)
              + len(names) + 14)
    need = n_runs * (n_cols * 8 + 64)
    mem = memory_bytes()
    if n_runs > MAX_RUNS or need > mem // 4:
        raise ModelError(
            f"the sweep has {n_runs:,} runs ({n_points:,} parameter points x {len(subsets)} "
            f"subsets); its table would take about {need / 2**30:.3g} GiB, more than a quarter "
            f"of this machine's memory ({mem / 2**30:.3g} GiB)" if need > mem // 4 else
            f"the sweep has {n_runs:,} runs, more than {MAX_RUNS:,}; split it into several sweeps")
    # the design points, now that their size is known to fit
    design = _design.points(spec.axes, spec.sample)
    # the baseline: the phase with the parameter set, --set and --zero alone
    base = model.prepare(ph.name, spec.params, zero=spec.zero, overrides=spec.sets, x0=spec.x0,
                         t_end=spec.t_end, dt=spec.dt, rtol=spec.rtol, atol=spec.atol,
                         outputs="all", options=spec.options, initial=spec.initial)
    try:
        mplan = MetricPlan.build(cm, test, extrema, spec.scale)
    except SweepError as err:  # a test or extrema name is unknown
        raise ModelError(f"`--test`/`--extrema`: {err}") from None
    opts = dict(rtol=base["rtol"], atol=base["atol"], method=spec.method,
                retry_method="rosenbrock23" if spec.method == "dopri5" else None,
                max_steps=spec.max_steps)
    t0 = time.perf_counter()
    ref = simulate_metrics(cm, mplan, base["p"][None, :], base["x0"], base["t_eval"], u=base["u"],
                           events=base["events"], keep_trajectories=True, **opts)
    t_run = time.perf_counter() - t0
    if ref["status"][0] < 0:
        raise ModelError(f"the baseline run (model {model.name!r}, phase {ph.name!r}, without "
                         f"the sweep's values) failed: {ref['messages'][0]}; fix the parameters, "
                         "tolerances or duration before sweeping")
    k = int(ref["n_out"][0])
    mplan = mplan.with_reference(ref["Y"][0], k, float(ref["t_end"][0]))
    pset = base["parameter_set"]
    task = _Task(ref=model_reference(model), model_key=model.source_key(), compiled=cm,
                 pset=_portable(pset, spec.params), phase=ph.name, sets=dict(spec.sets),
                 zero=tuple(spec.zero), options=dict(spec.options), t_end=spec.t_end, dt=spec.dt,
                 rtol=base["rtol"], atol=base["atol"], varied=names, subsets=tuple(subsets),
                 plan=mplan, opts=opts, x0=dict(spec.x0), initial=spec.initial)
    _register_model(task, model)
    key = _resume_key(model, spec, task, design)
    baseline = {"t_end": float(ref["t_end"][0]), "n_out": k, "status": int(ref["status"][0]),
                "message": ref["messages"][0], "seconds": t_run,
                "final": dict(zip(cm.state_names, ref["final"][0].tolist())),
                "test": list(mplan.test_names)}
    return Plan(spec=spec, model=model, phase=ph.name, varied=names, design=design,
                subsets=tuple(subsets), n_runs=n_runs, task=task, key=key, baseline=baseline)


def _pset_payload(pset) -> dict:
    return {"name": pset.name, "values": dict(pset.values),
            "phase_values": {k: dict(v) for k, v in pset.phase_values.items()},
            # a mechanism's initial states are assembled from the parameter values (a
            # function of them): the model's source and the design, both in the key, fix them
            "initial_states": {k: dict(v) if isinstance(v, Mapping) else "assembled"
                               for k, v in pset.initial_states.items()},
            "durations": dict(pset.durations)}


def _resume_key(model, spec: SweepSpec, task, design: np.ndarray) -> str:
    d = asdict(spec)
    d.pop("sample", None)
    d["axes"] = [[a.name, list(a.values)] for a in spec.axes]
    pset = _task_pset(task, model)
    payload = {
        "format": _FORMAT, "spec": d, "model": model.source_key(), "kernel": task.compiled.key,
        "parameter_set": _pset_payload(pset), "packages": package_digest(),
        "design": hashlib.sha256(np.ascontiguousarray(design).tobytes()).hexdigest(),
        "design_shape": list(design.shape), "varied": list(task.varied),
        "subsets": [list(s) for s in task.subsets], "reference": hashlib.sha256(
            task.plan.reference["Y"].tobytes()).hexdigest(),
        "test": list(task.plan.test_names), "extrema": list(task.plan.extrema_names),
        "opts": task.opts, "tolerances": [task.rtol, task.atol],
        "sample": None if spec.sample is None else [spec.sample.kind, spec.sample.n,
                                                   [list(r) for r in spec.sample.ranges],
                                                   spec.sample.seed],
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=repr).encode()).hexdigest()


# ------------------------------------------------------------------------------ the workers
@dataclass(frozen=True)
class _Task:
    """What every chunk shares (pickled once per worker; the compiled model as its source)."""

    ref: str
    model_key: str
    compiled: object
    pset: object
    phase: str
    sets: dict
    zero: tuple
    options: dict
    t_end: float | None
    dt: float | None
    rtol: float
    atol: float
    varied: tuple
    subsets: tuple
    plan: object
    opts: dict
    x0: dict = field(default_factory=dict)
    initial: str | None = None


@dataclass(frozen=True)
class _RowTask:
    """What :mod:`bondleg.sweep_rows` reads of a task, with its parameter set resolved here."""

    phase: str
    pset_obj: object
    sets: dict
    x0: dict
    varied: tuple
    options: dict
    t_end: float | None
    dt: float | None
    rtol: float
    atol: float
    initial: str | None


@dataclass(frozen=True)
class _PsetRef:
    """A parameter set that does not pickle (a mechanism's, whose initial states are
    assembled by functions of the parameter values), sent as the reference it came from."""

    ref: object


def _portable(pset, ref):
    try:
        pickle.dumps(pset)
    except Exception:  # local functions, open handles: the worker resolves the reference
        return _PsetRef(ref)
    return pset


def _task_pset(task, model):
    """The task's parameter set in this process (resolved here when sent by reference)."""
    return model.parameter_set(task.pset.ref) if isinstance(task.pset, _PsetRef) else task.pset


_WORKER_MODELS: dict = {}


def _register_model(task: _Task, model) -> None:
    _WORKER_MODELS[(task.model_key, task.compiled.key)] = model


def _worker_model(task: _Task):
    """The Model in this process: rebuilt once from its reference around the compiled model."""
    key = (task.model_key, task.compiled.key)
    m = _WORKER_MODELS.get(key)
    if m is None:
        m = Model(resolve_spec(task.ref), compiled=task.compiled)
        if m.source_key() != task.model_key:
            raise ModelError(f"model {task.ref!r} on this worker differs from the one the sweep "
                             "was planned with (another version of the package or of the model "
                             "file); install the same version on every worker")
        if len(_WORKER_MODELS) > 8:
            _WORKER_MODELS.clear()
        _WORKER_MODELS[key] = m
    return m


def _chunk(task: _Task, chunk) -> dict:
    """One chunk of runs: their values formed and checked (together, per subset), the valid
    ones simulated and reduced to metrics, the invalid ones recorded with their reasons."""
    rows, subset_idx = chunk
    model = _worker_model(task)
    cm = task.compiled
    rt = _RowTask(task.phase, _task_pset(task, model), task.sets, task.x0, task.varied,
                  task.options, task.t_end, task.dt, task.rtol, task.atol, task.initial)
    n = len(subset_idx)
    P = np.full((n, cm.n_params), np.nan)
    X0 = np.zeros((n, cm.n_states))
    invalid: dict = {}
    groups: dict = {}
    for s_i in np.unique(subset_idx):
        zero = task.zero + tuple(task.subsets[int(s_i)])
        prepare_rows(model, rt, rows, zero, np.nonzero(subset_idx == s_i)[0], P, X0, invalid,
                     groups)
    parts, order = [], []
    if invalid:
        idx = sorted(invalid)
        parts.append(empty_metrics(task.plan, len(idx), [f"invalid parameters: {invalid[i]}"
                                                         for i in idx], STATUS_INVALID))
        order.extend(idx)
    for g in groups.values():
        idx = sorted(g["rows"])
        m = simulate_metrics(cm, task.plan, P[idx], X0[idx], g["t_eval"], u=g["u"],
                             events=g["events"], **task.opts)
        parts.append(m)
        order.extend(idx)
    if not parts:
        out = empty_metrics(task.plan, 0, [])
    else:
        merged = merge_metrics(parts)
        inv = np.argsort(np.array(order, dtype=np.int64), kind="stable")
        out = take_metrics(merged, inv)
        out["n_simulations"] = merged["n_simulations"]
    out["P"] = P
    return out


# ------------------------------------------------------------------------------ running
@dataclass(frozen=True, repr=False)
class SweepOutcome:
    """A finished sweep: its table columns and how it went."""

    plan: Plan
    columns: dict
    n_runs: int
    n_failed: int
    n_invalid: int
    n_simulations: int
    n_resumed: int
    wall_time: float
    executor: str
    chunk_size: int

    def __repr__(self) -> str:
        return (f"SweepOutcome({self.n_runs} runs, {self.n_invalid} invalid, {self.n_failed} "
                f"failed, {self.n_resumed} resumed, {self.executor}, {self.wall_time:.3g} s)")


def run(model, spec: SweepSpec, *, out=None, executor=None, chunk_size: int | None = None,
        resume: bool = True, progress=None) -> SweepOutcome:
    """Plan and run a sweep; with `out`, store finished chunks beside it to resume.

    Parameters
    ----------
    model : str or Model
    spec : SweepSpec
    out : path, optional
        The table the caller will write (``write_table``); its ``.parts`` directory
        holds the finished chunks.
    executor : reduction.executors.Executor, optional
        Default: in this process.
    chunk_size : int, optional
        Runs per chunk (default :func:`reduction.executors.chunk_size_for`).
    resume : bool
        Reuse finished chunks stored under the same resume key.
    progress : callable (done, total), optional
    """
    if out is not None:
        with lock(out):
            return _run(model, spec, out, executor, chunk_size, resume, progress)
    return _run(model, spec, out, executor, chunk_size, resume, progress)


def _run(model, spec, out, executor, chunk_size, resume, progress) -> SweepOutcome:
    t0 = time.perf_counter()
    p = plan(model, spec)
    ex = executor if executor is not None else InProcessExecutor()
    n = p.n_runs
    if chunk_size is None:
        chunk_size = chunk_size_for(n, ex, p.baseline["seconds"])
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise ModelError(f"`--chunk-size {chunk_size}`: must be at least 1")
    pdir = parts_dir(out) if out is not None else None
    stored = load_parts(pdir, p.key, n) if (pdir is not None and resume) else {}
    covered = np.zeros(n, dtype=bool)
    for a, b in stored:
        covered[a:b] = True
    if pdir is not None:
        if not resume:  # --fresh: no part of an earlier run stays
            load_parts(pdir, "", n)
        atomic_write(pdir / "key.txt", p.key + "\n", fsync=True)
    todo = todo_ranges(n, chunk_size, covered)
    n_sub = len(p.subsets)

    def chunk_of(a, b):
        runs = np.arange(a, b)
        return (p.design[runs // n_sub], (runs % n_sub).astype(np.int64))

    n_resumed = int(covered.sum())
    if progress is not None:  # the bar starts with the runs, not when the first chunk is back
        progress(n_resumed, n)

    def finished(rng, m):
        if pdir is not None:
            store_part(pdir, p.key, rng[0], rng[1], m)

    results = map_ranges(ex, _chunk, p.task, todo, chunk_of, on_result=finished,
                         progress=progress, done=n_resumed, total=n)
    pieces = dict(stored)
    pieces.update({rng: m for rng, m in zip(todo, results)})
    keys = sorted(pieces)
    merged = merge_metrics([pieces[k] for k in keys])
    P = np.concatenate([pieces[k]["P"] for k in keys], axis=0)
    n_sims = int(sum(m["n_simulations"] for m in results))
    cm = p.task.compiled
    runs = np.arange(n)
    cols = {"run": runs, "point": runs // n_sub}
    if spec.subsets:
        cols["removed"] = np.array(["+".join(p.subsets[i]) for i in runs % n_sub], dtype=object)
        cols["level"] = np.array([len(p.subsets[i]) for i in runs % n_sub], dtype=np.int64)
    for j, name in enumerate(p.varied):
        cols[name] = p.design[runs // n_sub, j]
    cols.update(metric_columns(merged, cm.state_names, cm.event_names, p.task.plan.extrema_names))
    for j, name in enumerate(cm.param_names):
        cols[f"p.{name}"] = P[:, j]
    status = merged["status"]
    return SweepOutcome(plan=p, columns=cols, n_runs=n,
                        n_failed=int(np.sum((status < 0) & (status != STATUS_INVALID))),
                        n_invalid=int(np.sum(status == STATUS_INVALID)), n_simulations=n_sims,
                        n_resumed=n_resumed, wall_time=time.perf_counter() - t0,
                        executor=ex.describe(), chunk_size=chunk_size)
