"""The sweep engine: many runs of one compiled model, reduced to metrics batch by batch.

:func:`simulate_metrics` integrates every row of a parameter matrix ``P`` (and
of the initial states ``X0``) on one time grid through a
:class:`codegen.batch.PreparedBatch`: its buffers hold ``rows`` runs and are
made once, each batch is reduced to the metrics of a :class:`MetricPlan` on
its arrays (:func:`sweep.metrics.reduce_batch`), and the next batch reuses the
buffers. A failed run is integrated again with the retry method when
:func:`codegen.status.should_retry` says another method may pass.

:func:`todo_ranges` and :func:`map_ranges` are the one chunk/map/merge loop of
every sweep (the study's element sweep, parameter sweeps, ``bondleg sweep``):
chunks of runs go to an executor (:mod:`sweep.executors`) and come back in
order; runs are integrated on their own, so the results do not depend on the
chunking, the executor or the worker count.
"""

from __future__ import annotations

import numpy as np

from codegen.interrupt import call
from codegen.status import retry_mask

from .errors import SweepError
from .metrics import METRIC_KEYS, MetricPlan, new_metrics, reduce_batch

__all__ = ["simulate_metrics", "batch_rows", "todo_ranges", "map_ranges", "BUFFER_BYTES"]

#: the most bytes of states and outputs on the grid that one batch's buffers hold
BUFFER_BYTES = 64 * 2**20


def batch_rows(model, plan: MetricPlan, n_t: int, n: int, keep: bool = False) -> int:
    """Runs per batch: as many as fit :data:`BUFFER_BYTES` of dense output (at most `n`)."""
    if not (plan.need_grid or keep):
        return max(1, min(n, 4096))
    width = model.n_states + (model.n_outputs if plan.need_outputs else 0)
    return max(1, min(n, int(BUFFER_BYTES // (8 * max(n_t, 1) * max(width, 1)))))


def _pass(model, plan, X0, P, te, rows, method, opts, into, where, progress=None):
    """One method over the rows of P; metrics written to ``into`` at ``where``."""
    n = P.shape[0]
    if n == 0:
        return
    batch = model.prepare_batch(te, rows=min(rows, n), method=method, outputs=plan.need_outputs,
                                dense=plan.need_grid or "Y" in into, **opts)
    for a in range(0, n, batch.rows):
        b = min(a + batch.rows, n)
        r = call(batch.run, X0[a:b], P[a:b])  # Ctrl-C stops it at once
        reduce_batch(plan, batch, r, into, where[a:b], method)
        if progress is not None:
            progress(b - a)


def simulate_metrics(model, plan: MetricPlan, P, X0, t_eval, *, u=None, events=None,
                     rtol=1e-6, atol=1e-9, method="dopri5", retry_method="rosenbrock23",
                     max_steps=1_000_000, max_step=None, batch_size=None,
                     keep_trajectories: bool = False, progress=None) -> dict:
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
        A failed run that another method may pass is integrated again with
        `retry_method` (None: no retry).
    batch_size : int, optional
        Runs per compiled batch (default :func:`batch_rows`: 64 MiB of output buffers).
    keep_trajectories : bool
        Also return the test quantities ``"Y"`` (n, n_t, n_test), NaN past each run's end.
    progress : callable (runs), optional
        Called with the number of runs of each batch as it finishes (first pass).

    Returns
    -------
    dict
        The arrays of :data:`sweep.metrics.METRIC_KEYS` (one entry per row), ``"messages"``
        and ``"methods"`` (lists of str) and ``"n_simulations"`` (retries included).
    """
    P = np.ascontiguousarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != model.n_params:
        raise SweepError(f"`P` has shape {P.shape}; model {model.name!r} has {model.n_params} "
                         f"parameters")
    n = P.shape[0]
    te = np.ascontiguousarray(t_eval, dtype=np.float64)
    X0 = np.asarray(X0, dtype=np.float64)
    X0 = np.ascontiguousarray(np.broadcast_to(X0, (n, model.n_states)) if X0.ndim == 1 else X0)
    rows = int(batch_size) if batch_size else batch_rows(model, plan, te.size, n,
                                                         keep_trajectories)
    opts = dict(u=u, events=events, rtol=rtol, atol=atol, max_steps=max_steps,
                max_step=max_step)
    m = new_metrics(plan, n, te.size, keep_trajectories)
    _pass(model, plan, X0, P, te, rows, method, opts, m, np.arange(n), progress)
    m["n_simulations"] = n
    failed = np.nonzero(retry_mask(m["status"]))[0]
    if failed.size and retry_method is not None and retry_method != method:
        first = [m["messages"][i] for i in failed]
        r2 = new_metrics(plan, failed.size, te.size, keep_trajectories)
        _pass(model, plan, X0[failed], P[failed], te, rows, retry_method, opts, r2,
              np.arange(failed.size))
        m["n_simulations"] += int(failed.size)
        for k in METRIC_KEYS + (("Y",) if keep_trajectories else ()):
            m[k][failed] = r2[k]
        m["retried"][failed] = True
        for j, i in enumerate(failed):
            m["methods"][i] = retry_method
            m["messages"][i] = (
                f"{r2['messages'][j]} ({method} failed first: {first[j]})"
                if r2["status"][j] >= 0 else f"{method}: {first[j]}; {retry_method}: "
                f"{r2['messages'][j]}")
    return m


def todo_ranges(n: int, chunk_size: int, covered=None) -> list:
    """The row ranges ``(a, b)`` still to compute: chunks of `chunk_size` of ``0..n-1``,
    without the rows already `covered` (a boolean mask), in stretches."""
    from .executors import chunk_ranges

    if covered is None:
        return list(chunk_ranges(n, chunk_size)) if n else []
    todo = []
    for a, b in chunk_ranges(n, chunk_size):
        if covered[a:b].all():
            continue
        idx = np.nonzero(~covered[a:b])[0] + a
        splits = np.split(idx, np.nonzero(np.diff(idx) != 1)[0] + 1)
        todo.extend((int(s[0]), int(s[-1]) + 1) for s in splits if len(s))
    return todo


def map_ranges(executor, fn, task, ranges, chunk_of, *, on_result=None, progress=None,
               done: int = 0, total: int | None = None) -> list:
    """``[fn(task, chunk_of(a, b)) for (a, b) in ranges]`` on `executor`, in order.

    Parameters
    ----------
    on_result : callable ((a, b), result), optional
        Called in this process as each chunk finishes (any order), e.g. to store it.
    progress : callable (done, total), optional
        Runs finished so far (`done` of them before this call) of `total`; a result
        with ``"n_simulations"`` counts its retries too (the total grows by them).
    """
    count = {"done": int(done), "total": int(total if total is not None else
                                             done + sum(b - a for a, b in ranges))}

    def finished(i, res):
        a, b = ranges[i]
        if on_result is not None:
            on_result((a, b), res)
        sims = res.get("n_simulations", b - a) if isinstance(res, dict) else b - a
        count["done"] += sims
        count["total"] += sims - (b - a)
        if progress is not None:
            progress(count["done"], count["total"])

    if not ranges:
        return []
    return executor.map(fn, task, [chunk_of(a, b) for a, b in ranges],
                        sizes=[b - a for a, b in ranges], on_result=finished)
