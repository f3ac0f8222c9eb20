"""A general parameter sweep on one compiled model: many parameter rows, a few numbers per run.

Each row ``i`` of a parameter matrix ``P`` (and of the initial states ``X0``)
is simulated on the time grid ``t_eval`` (batched, never recompiled; a failed
run is retried once with the stiff method) and reduced to metrics:

- ``status``, ``message``, ``method`` (the one reported), ``retried``, ``n_rhs``;
- ``t_end``: where it stopped (``t_eval[-1]``, a terminal event's time, or
  where it failed), and ``dt_end = t_end - t_end_ref``;
- ``final``: the state where the run ended: at a terminal event, the event's
  state; otherwise at the last output point reached;
- ``event_first``, ``event_count``: per event, the first time it occurred
  (NaN if never) and how often;
- ``min``, ``max``: extrema of chosen states and outputs over the output points;
- ``cost`` against a reference run (the baseline), on the test quantities y::

      J_i = sum_{k < n_common} sum_j ( s (y_ij(t_k) - y_ref,j(t_k)) )^2,
      n_common = min(n_out_i, n_out_ref)

  the rule of :func:`reduction.run_sweep` (``s`` converts units, e.g. 180/pi).

Every row is integrated on its own, so the metrics do not depend on how the
rows are chunked or where the chunks run (:mod:`reduction.executors`).
"""

from __future__ import annotations

import difflib
import math
import time
from dataclasses import dataclass, field

import numpy as np

from bondgraph.graph import sanitize
from codegen.status import Status, retry_mask

from .errors import ReductionError
from .sweep import STATUS_NONFINITE_TEST

__all__ = ["MetricPlan", "simulate_metrics", "run_parameter_sweep", "ParameterSweepResult",
           "STATUS_INVALID", "METRIC_KEYS"]

#: Status of a run whose parameters or initial state failed the model's checks (not simulated).
STATUS_INVALID = Status.INVALID_PARAMETERS

#: the per-run arrays :func:`simulate_metrics` returns
METRIC_KEYS = ("status", "n_out", "t_end", "n_rhs", "retried", "final", "event_first",
               "event_count", "min", "max", "cost", "dt_end", "n_common")


@dataclass(frozen=True)
class MetricPlan:
    """What is computed per run, resolved against one compiled model (picklable).

    Build it with :meth:`MetricPlan.build`.

    Attributes
    ----------
    test_names : tuple of str
        The quantities the cost compares (states, then outputs).
    extrema_names : tuple of str
        The quantities whose min and max are recorded.
    state_names, event_names : tuple of str
    scale : float
        Applied to the test quantities before differencing.
    reference : dict or None
        ``{"Y": (n_out_ref, n_test), "n_out": int, "t_end": float}``; None: no cost.
    """

    s_test: np.ndarray
    o_test: np.ndarray
    s_ext: np.ndarray
    o_ext: np.ndarray
    test_names: tuple
    extrema_names: tuple
    state_names: tuple
    event_names: tuple
    scale: float = 1.0
    reference: dict | None = field(default=None, compare=False)

    @property
    def need_outputs(self) -> bool:
        return bool(self.o_test.size or self.o_ext.size)

    @staticmethod
    def build(model, test=(), extrema=(), scale: float = 1.0) -> MetricPlan:
        """Resolve state and output names of `model` (a CompiledModel); clear errors otherwise."""
        def resolve(names, what):
            s_idx, o_idx = [], []
            outputs = {n: i for i, n in enumerate(model.output_names)}
            for n in ((names,) if isinstance(names, str) else tuple(names or ())):
                key = n if (n in model.state_index or n in outputs) else sanitize(n)
                if key in model.state_index:
                    s_idx.append(model.state_index[key])
                elif key in outputs:
                    o_idx.append(outputs[key])
                else:
                    known = list(model.state_names) + list(model.output_names)
                    close = difflib.get_close_matches(key, known, n=3)
                    hint = f" (did you mean {', '.join(close)}?)" if close else ""
                    raise ReductionError(f"{what}: model {model.name!r} has no state or output "
                                         f"{n!r}{hint}")
            names_out = (tuple(model.state_names[i] for i in s_idx)
                         + tuple(model.output_names[i] for i in o_idx))
            if len(set(names_out)) != len(names_out):
                raise ReductionError(f"{what}: a quantity is named twice ({', '.join(names_out)})")
            return np.array(s_idx, dtype=np.int64), np.array(o_idx, dtype=np.int64), names_out

        s_t, o_t, tn = resolve(test, "`test`")
        s_e, o_e, en = resolve(extrema, "`extrema`")
        scale = float(scale)
        if not (math.isfinite(scale) and scale > 0):
            raise ReductionError(f"`scale` must be a positive finite number, got {scale!r}")
        return MetricPlan(s_t, o_t, s_e, o_e, tn, en, tuple(model.state_names),
                          tuple(model.event_names), scale)

    def with_reference(self, Y: np.ndarray, n_out: int, t_end: float) -> MetricPlan:
        from dataclasses import replace

        return replace(self, reference={"Y": np.array(Y[:n_out], dtype=np.float64),
                                        "n_out": int(n_out), "t_end": float(t_end)})


def _pick(br, s_idx, o_idx):
    parts = []
    if s_idx.size:
        parts.append(br.x[:, :, s_idx])
    if o_idx.size:
        parts.append(br.y[:, :, o_idx])
    if not parts:
        return np.zeros(br.x.shape[:2] + (0,))
    return np.concatenate(parts, axis=2)


def _batch(model, X0: np.ndarray, te, P: np.ndarray, **kw):
    """``simulate_batch`` called the way the element sweep calls it, so that numba compiles
    the batch integrator once per machine.

    ``simulate_batch`` broadcasts ``x0`` and ``p`` to B rows; an array that already has B
    rows comes out as a read-only view, which numba compiles as another specialisation (tens
    of seconds for a small model). Here ``x0`` is one shared row when the rows agree, else a
    Fortran-ordered copy (copied again on the way, so writable), and a single run goes out
    as two identical rows (rows are integrated independently; the first is kept).
    """
    single = P.shape[0] == 1
    if single:
        P = np.repeat(P, 2, axis=0)
    if X0.shape[0] == 1 or np.all(X0 == X0[0]):
        x = np.array(X0[0])
    else:
        x = np.asfortranarray(X0)
    from codegen.interrupt import call

    br = call(model.simulate_batch, x, te, P, **kw)  # Ctrl-C stops it at once
    if not single:
        return br
    from types import SimpleNamespace

    return SimpleNamespace(
        x=br.x[:1], y=None if br.y is None else br.y[:1], status=br.status[:1],
        n_out=br.n_out[:1], t_reached=br.t_reached[:1], n_rhs=br.n_rhs[:1],
        t_events=br.t_events[:1], x_events=br.x_events[:1], messages=br.messages[:1])


def _one_pass(model, plan, X0, te, P, u, events, meth, opts, batch_size):
    n, ns, ne = P.shape[0], model.n_states, len(plan.event_names)
    r = {
        "status": np.zeros(n, dtype=np.int64), "n_out": np.zeros(n, dtype=np.int64),
        "t_reached": np.zeros(n), "n_rhs": np.zeros(n, dtype=np.int64),
        "final": np.full((n, ns), np.nan), "event_first": np.full((n, ne), np.nan),
        "event_count": np.zeros((n, ne), dtype=np.int64),
        "Y": np.full((n, te.size, len(plan.test_names)), np.nan),
        "E": np.full((n, te.size, len(plan.extrema_names)), np.nan),
    }
    msgs = [""] * n
    for a in range(0, n, batch_size):
        b = min(a + batch_size, n)
        br = _batch(model, X0[a:b], te, P[a:b], u=u, events=events,
                    outputs=plan.need_outputs, method=meth, **opts)
        r["status"][a:b] = br.status
        r["n_out"][a:b] = br.n_out
        r["t_reached"][a:b] = br.t_reached
        r["n_rhs"][a:b] = br.n_rhs
        r["Y"][a:b] = _pick(br, plan.s_test, plan.o_test)
        r["E"][a:b] = _pick(br, plan.s_ext, plan.o_ext)
        msgs[a:b] = list(br.messages)
        for j in range(b - a):
            k = int(br.n_out[j])
            if k:
                r["final"][a + j] = br.x[j, k - 1]
            last_t = -math.inf
            for e, name in enumerate(plan.event_names):
                times = br.t_events[j].get(name, ())
                r["event_count"][a + j, e] = len(times)
                if len(times):
                    r["event_first"][a + j, e] = float(times[0])
                    if br.status[j] == 1 and float(times[-1]) > last_t:
                        # ended by a terminal event: the final state is the state at the event
                        last_t = float(times[-1])
                        r["final"][a + j] = br.x_events[j][name][-1]
    for j in range(n):
        k = int(r["n_out"][j])
        if r["status"][j] >= 0 and not (np.all(np.isfinite(r["Y"][j, :k]))
                                        and np.all(np.isfinite(r["E"][j, :k]))):
            msgs[j] = (f"non-finite test or extrema quantity although the integrator reported "
                       f"status {int(r['status'][j])}")
            r["status"][j] = STATUS_NONFINITE_TEST
    return r, msgs


def simulate_metrics(model, plan: MetricPlan, P, X0, t_eval, *, u=None, events=None,
                     rtol=1e-6, atol=1e-9, method="dopri5", retry_method="rosenbrock23",
                     max_steps=1_000_000, max_step=None, batch_size=None,
                     keep_trajectories: bool = False) -> dict:
    """Simulate every row of `P` (and `X0`) and reduce each run to the metrics of `plan`.

    Parameters
    ----------
    model : codegen.CompiledModel
    plan : MetricPlan
    P : array_like, shape (n, n_params)
    X0 : array_like, shape (n, n_states) or (n_states,)
    t_eval : array_like, shape (n_t,)
    u, events, rtol, atol, max_steps, max_step
        As in ``simulate_batch`` (shared by every row).
    method, retry_method : str
        A failed run is integrated again with `retry_method` (None: no retry).
    batch_size : int, optional
        Rows per ``simulate_batch`` call (default: keeping its output below ~200 MB).
    keep_trajectories : bool
        Also return the test quantities ``"Y"`` (n, n_t, n_test), for the reference run.

    Returns
    -------
    dict
        The arrays of :data:`METRIC_KEYS` (one entry per row), ``"messages"`` and
        ``"methods"`` (lists of str) and ``"n_simulations"`` (retries included).
    """
    P = np.ascontiguousarray(P, dtype=np.float64)
    n = P.shape[0]
    te = np.ascontiguousarray(t_eval, dtype=np.float64)
    X0 = np.asarray(X0, dtype=np.float64)
    X0 = np.ascontiguousarray(np.broadcast_to(X0, (n, model.n_states)) if X0.ndim == 1 else X0)
    if batch_size is None:
        width = model.n_states + (model.n_outputs if plan.need_outputs else 0)
        batch_size = max(1, int(2e8 // (8 * te.size * max(width, 1))))
    opts = dict(rtol=rtol, atol=atol, max_steps=max_steps, max_step=max_step)
    r, msgs = _one_pass(model, plan, X0, te, P, u, events, method, opts, batch_size)
    methods = [method] * n
    retried = np.zeros(n, dtype=bool)
    n_sims = n
    failed = np.nonzero(retry_mask(r["status"]))[0]
    if failed.size and retry_method is not None and retry_method != method:
        r2, m2 = _one_pass(model, plan, X0[failed], te, P[failed], u, events, retry_method, opts,
                           batch_size)
        n_sims += failed.size
        for j, i in enumerate(failed):
            retried[i] = True
            first = msgs[i]
            for k in r:
                r[k][i] = r2[k][j]
            methods[i] = retry_method
            msgs[i] = (f"{m2[j]} ({method} failed first: {first})" if r2["status"][j] >= 0
                       else f"{method}: {first}; {retry_method}: {m2[j]}")
    status, n_out = r["status"], r["n_out"]
    t_end = np.where(status == 0, te[-1], r["t_reached"]).astype(float)
    ext_min = np.full((n, len(plan.extrema_names)), np.nan)
    ext_max = np.full((n, len(plan.extrema_names)), np.nan)
    cost = np.full(n, np.nan)
    n_common = np.zeros(n, dtype=np.int64)
    dt_end = np.full(n, np.nan)
    ref = plan.reference
    for i in range(n):
        k = int(n_out[i])
        if k and len(plan.extrema_names):
            ext_min[i] = np.min(r["E"][i, :k], axis=0)
            ext_max[i] = np.max(r["E"][i, :k], axis=0)
        if ref is not None:
            dt_end[i] = t_end[i] - ref["t_end"]
            if status[i] >= 0:
                c = min(k, ref["n_out"])
                n_common[i] = c
                d = plan.scale * (r["Y"][i, :c] - ref["Y"][:c])
                cost[i] = float(np.sum(d * d))
    out = {"status": status, "n_out": n_out, "t_end": t_end, "n_rhs": r["n_rhs"],
           "retried": retried, "final": r["final"], "event_first": r["event_first"],
           "event_count": r["event_count"], "min": ext_min, "max": ext_max, "cost": cost,
           "dt_end": dt_end, "n_common": n_common, "messages": msgs, "methods": methods,
           "n_simulations": n_sims}
    if keep_trajectories:
        out["Y"] = r["Y"]
    return out


def empty_metrics(plan: MetricPlan, n: int, messages, status: int = STATUS_INVALID) -> dict:
    """The metrics of `n` runs that were not simulated (every number NaN), with their reasons."""
    ns, ne, nx = len(plan.state_names), len(plan.event_names), len(plan.extrema_names)
    return {"status": np.full(n, status, dtype=np.int64), "n_out": np.zeros(n, dtype=np.int64),
            "t_end": np.full(n, np.nan), "n_rhs": np.zeros(n, dtype=np.int64),
            "retried": np.zeros(n, dtype=bool), "final": np.full((n, ns), np.nan),
            "event_first": np.full((n, ne), np.nan),
            "event_count": np.zeros((n, ne), dtype=np.int64), "min": np.full((n, nx), np.nan),
            "max": np.full((n, nx), np.nan), "cost": np.full(n, np.nan),
            "dt_end": np.full(n, np.nan), "n_common": np.zeros(n, dtype=np.int64),
            "messages": list(messages), "methods": [""] * n, "n_simulations": 0}


def merge_metrics(parts: list, order=None) -> dict:
    """Concatenate metric dicts (in the given order of parts)."""
    if order is not None:
        parts = [parts[i] for i in order]
    out = {}
    for k in METRIC_KEYS:
        out[k] = np.concatenate([p[k] for p in parts], axis=0)
    out["messages"] = [m for p in parts for m in p["messages"]]
    out["methods"] = [m for p in parts for m in p["methods"]]
    out["n_simulations"] = int(sum(p["n_simulations"] for p in parts))
    return out


def take_metrics(m: dict, idx) -> dict:
    """The rows `idx` of a metric dict."""
    idx = np.asarray(idx, dtype=np.int64)
    out = {k: m[k][idx] for k in METRIC_KEYS}
    out["messages"] = [m["messages"][i] for i in idx]
    out["methods"] = [m["methods"][i] for i in idx]
    out["n_simulations"] = 0
    return out


@dataclass(frozen=True, repr=False)
class ParameterSweepResult:
    """The outcome of :func:`run_parameter_sweep`: one entry per row of ``P``.

    Attributes
    ----------
    P : ndarray, shape (n, n_params)
    param_names, state_names, event_names, test_names, extrema_names : tuple of str
    metrics : dict
        The arrays of :data:`METRIC_KEYS`, plus ``messages`` and ``methods``.
    reference : dict
        The reference run's ``n_out`` and ``t_end``.
    wall_time : float
    n_simulations : int
    executor : str
    """

    P: np.ndarray
    param_names: tuple
    state_names: tuple
    event_names: tuple
    test_names: tuple
    extrema_names: tuple
    metrics: dict
    reference: dict
    wall_time: float
    n_simulations: int
    executor: str = "in-process"

    @property
    def status(self) -> np.ndarray:
        return self.metrics["status"]

    @property
    def cost(self) -> np.ndarray:
        return self.metrics["cost"]

    def __len__(self) -> int:
        return self.P.shape[0]

    def columns(self) -> dict:
        """The tidy table: column name -> one value per run (see :func:`metric_columns`)."""
        cols = {f"p.{n}": self.P[:, j] for j, n in enumerate(self.param_names)}
        cols.update(metric_columns(self.metrics, self.state_names, self.event_names,
                                   self.extrema_names))
        return cols

    def __repr__(self) -> str:
        n_fail = int(np.sum(self.status < 0))
        return (f"ParameterSweepResult({len(self)} runs, {n_fail} failed, "
                f"test={list(self.test_names)}, {self.executor}, wall {self.wall_time:.3g} s)")


def metric_columns(m: dict, state_names, event_names, extrema_names) -> dict:
    """Metric arrays as named columns: status, message, ..., ``final.<state>``, ``min.<q>``, ..."""
    cols = {"status": m["status"], "message": np.array(m["messages"], dtype=object),
            "method": np.array(m["methods"], dtype=object), "retried": m["retried"],
            "n_rhs": m["n_rhs"], "t_end": m["t_end"], "dt_end": m["dt_end"], "cost": m["cost"],
            "n_common": m["n_common"]}
    for j, n in enumerate(state_names):
        cols[f"final.{n}"] = m["final"][:, j]
    for j, n in enumerate(event_names):
        cols[f"event.{n}"] = m["event_first"][:, j]
        cols[f"n_events.{n}"] = m["event_count"][:, j]
    for j, n in enumerate(extrema_names):
        cols[f"min.{n}"] = m["min"][:, j]
        cols[f"max.{n}"] = m["max"][:, j]
    return cols


@dataclass(frozen=True)
class _PTask:
    model: object
    plan: MetricPlan
    te: np.ndarray
    u: object
    events: object
    opts: dict


def _psweep_chunk(task: _PTask, chunk) -> dict:
    P, X0 = chunk
    return simulate_metrics(task.model, task.plan, P, X0, task.te, u=task.u, events=task.events,
                            **task.opts)


def run_parameter_sweep(model, P, x0, t_eval, *, test=(), extrema=None, scale: float = 1.0,
                        reference=0, u=None, events=None, rtol=1e-6, atol=1e-9,
                        method="dopri5", retry_method="rosenbrock23", max_steps=1_000_000,
                        max_step=None, executor=None, chunk_size=None,
                        progress=None) -> ParameterSweepResult:
    """Simulate every row of a parameter matrix and reduce each run to metrics.

    Parameters
    ----------
    model : codegen.CompiledModel
    P : array_like, shape (n, n_params)
        One parameter vector per run (e.g. from ``model.params(...)``).
    x0 : array_like, shape (n_states,) or (n, n_states)
    t_eval : array_like
    test : sequence of str
        States or outputs the cost compares with the reference run.
    extrema : sequence of str, optional
        States or outputs whose min and max are recorded (default: `test`).
    scale : float
        Factor on the test quantities in the cost (180/pi: J in deg^2 for angles).
    reference : int, array_like (n_params,), or None
        The reference run: a row of `P` (default row 0), a parameter vector
        (simulated from ``x0`` or its first row), or None for no cost.
    executor : reduction.executors.Executor, optional
        Default in-process; results are bit for bit the same on every executor.
    chunk_size : int, optional
    progress : callable (done, total), optional

    Returns
    -------
    ParameterSweepResult

    Raises
    ------
    ReductionError
        Unknown quantities, wrong shapes, or a reference run that fails.
    """
    from .executors import InProcessExecutor, chunk_ranges, chunk_size_for

    t0 = time.perf_counter()
    P = np.ascontiguousarray(np.atleast_2d(np.asarray(P, dtype=np.float64)))
    if P.ndim != 2 or P.shape[1] != model.n_params:
        raise ReductionError(f"`P` has shape {P.shape}; model {model.name!r} has "
                             f"{model.n_params} parameters ({', '.join(model.param_names)})")
    n = P.shape[0]
    X0 = np.asarray(x0, dtype=np.float64)
    if X0.shape not in ((model.n_states,), (n, model.n_states)):
        raise ReductionError(f"`x0` has shape {X0.shape}; expected ({model.n_states},) or "
                             f"({n}, {model.n_states})")
    X0 = np.ascontiguousarray(np.broadcast_to(X0, (n, model.n_states)))
    te = np.ascontiguousarray(t_eval, dtype=np.float64)
    plan = MetricPlan.build(model, test, test if extrema is None else extrema, scale)
    opts = dict(rtol=rtol, atol=atol, method=method, retry_method=retry_method,
                max_steps=max_steps, max_step=max_step)
    ref_info = {}
    if reference is not None:
        if np.ndim(reference) == 0:
            i = int(reference)
            if not 0 <= i < n:
                raise ReductionError(f"`reference` row {i} is not a row of `P` (0..{n - 1})")
            p_ref, x_ref = P[i:i + 1], X0[i:i + 1]
        else:
            p_ref = np.asarray(reference, dtype=np.float64).reshape(1, -1)
            x_ref = X0[:1]
        t1 = time.perf_counter()
        ref = simulate_metrics(model, plan, p_ref, x_ref, te, u=u, events=events,
                               keep_trajectories=True, **opts)
        t_run = time.perf_counter() - t1
        if ref["status"][0] < 0:
            raise ReductionError(f"the reference run of model {model.name!r} failed: "
                                 f"{ref['messages'][0]}; fix its parameters or tolerances")
        k = int(ref["n_out"][0])
        plan = plan.with_reference(ref["Y"][0], k, float(ref["t_end"][0]))
        ref_info = {"n_out": k, "t_end": float(ref["t_end"][0])}
    else:
        t_run = None
    ex = executor if executor is not None else InProcessExecutor()
    if chunk_size is None:
        chunk_size = chunk_size_for(n, ex, t_run)
    ranges = chunk_ranges(n, chunk_size)
    task = _PTask(model, plan, te, u, events, opts)
    parts = ex.map(_psweep_chunk, task, [(P[a:b], X0[a:b]) for a, b in ranges],
                   sizes=[b - a for a, b in ranges], progress=progress)
    m = merge_metrics(parts) if parts else empty_metrics(plan, 0, [])
    return ParameterSweepResult(
        P=P, param_names=tuple(model.param_names), state_names=plan.state_names,
        event_names=plan.event_names, test_names=plan.test_names,
        extrema_names=plan.extrema_names, metrics=m, reference=ref_info,
        wall_time=time.perf_counter() - t0, n_simulations=m["n_simulations"],
        executor=ex.describe())
