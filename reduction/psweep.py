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

import time
from dataclasses import dataclass

import numpy as np

from sweep.engine import map_ranges, simulate_metrics, todo_ranges
from sweep.errors import SweepError
from sweep.executors import InProcessExecutor, chunk_size_for
from sweep.metrics import (
    METRIC_KEYS,
    STATUS_INVALID,
    MetricPlan,
    empty_metrics,
    merge_metrics,
    metric_columns,
    take_metrics,
)

from .errors import ReductionError

__all__ = ["MetricPlan", "simulate_metrics", "run_parameter_sweep", "ParameterSweepResult",
           "STATUS_INVALID", "METRIC_KEYS", "empty_metrics", "merge_metrics", "take_metrics",
           "metric_columns"]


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
    try:
        plan = MetricPlan.build(model, test, test if extrema is None else extrema, scale)
    except SweepError as err:
        raise ReductionError(str(err)) from None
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
    ranges = todo_ranges(n, chunk_size)
    task = _PTask(model, plan, te, u, events, opts)
    parts = map_ranges(ex, _psweep_chunk, task, ranges, lambda a, b: (P[a:b], X0[a:b]),
                       progress=progress)
    m = merge_metrics(parts) if parts else empty_metrics(plan, 0, [])
    return ParameterSweepResult(
        P=P, param_names=tuple(model.param_names), state_names=plan.state_names,
        event_names=plan.event_names, test_names=plan.test_names,
        extrema_names=plan.extrema_names, metrics=m, reference=ref_info,
        wall_time=time.perf_counter() - t0, n_simulations=m["n_simulations"],
        executor=ex.describe())
