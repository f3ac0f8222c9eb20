"""What a sweep keeps of each run: a few numbers, computed on a batch's arrays at once.

Per run (one entry each, :data:`METRIC_KEYS`):

- ``status``, ``n_out`` (output points reached), ``t_end`` (``t_eval[-1]``, a
  terminal event's time, or where it failed), ``n_rhs``, ``retried``;
- ``final``: the state where the run ended: at a terminal event, the event's
  state; otherwise at the last output point reached (without test or extrema
  quantities, when no states are written on the grid: the state where the
  integrator stopped);
- ``event_first``, ``event_count``: per event, its first time (NaN if never)
  and how often it was recorded;
- ``min``, ``max``: extrema of chosen states and outputs over the output points;
- ``cost`` against a reference run, on the test quantities y::

      J_i = sum_{k < n_common} sum_j ( s (y_ij(t_k) - y_ref,j(t_k)) )^2,
      n_common = min(n_out_i, n_out_ref)

  and ``dt_end = t_end - t_end_ref``, ``n_common``.

:func:`reduce_batch` computes them for a whole batch with array operations
(no Python per run): the sum of J runs along each run's contiguous row, which
numpy adds exactly as it adds that row alone, so a run's cost does not depend
on the batch it was computed in.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, replace

import numpy as np

from bondgraph.graph import sanitize
from codegen.status import Status

from .errors import SweepError

__all__ = ["MetricPlan", "METRIC_KEYS", "STATUS_INVALID", "STATUS_NONFINITE_TEST",
           "empty_metrics", "merge_metrics", "take_metrics", "metric_columns", "reduce_batch"]

#: Status of a run whose parameters or initial state failed the model's checks (not simulated).
STATUS_INVALID = Status.INVALID_PARAMETERS
#: Status of a run that the integrator reported fine but whose test quantities are not finite.
STATUS_NONFINITE_TEST = Status.NONFINITE_TEST

#: the per-run arrays of a metrics dict
METRIC_KEYS = ("status", "n_out", "t_end", "n_rhs", "retried", "final", "event_first",
               "event_count", "min", "max", "cost", "dt_end", "n_common")


@dataclass(frozen=True)
class MetricPlan:
    """What is computed per run, resolved against one compiled model (picklable).

    Build it with :meth:`MetricPlan.build` (by names) or from index arrays.

    Attributes
    ----------
    s_test, o_test : ndarray of int64
        State and output indices of the test quantities.
    s_ext, o_ext : ndarray of int64
        Those of the extrema.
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

    @property
    def need_grid(self) -> bool:
        """Whether the states must be written on the output grid (test or extrema asked for)."""
        return bool(self.test_names or self.extrema_names)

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
                    raise SweepError(f"{what}: model {model.name!r} has no state or output "
                                     f"{n!r}{hint}")
            names_out = (tuple(model.state_names[i] for i in s_idx)
                         + tuple(model.output_names[i] for i in o_idx))
            if len(set(names_out)) != len(names_out):
                raise SweepError(f"{what}: a quantity is named twice ({', '.join(names_out)})")
            return np.array(s_idx, dtype=np.int64), np.array(o_idx, dtype=np.int64), names_out

        s_t, o_t, tn = resolve(test, "`test`")
        s_e, o_e, en = resolve(extrema, "`extrema`")
        scale = float(scale)
        if not (math.isfinite(scale) and scale > 0):
            raise SweepError(f"`scale` must be a positive finite number, got {scale!r}")
        return MetricPlan(s_t, o_t, s_e, o_e, tn, en, tuple(model.state_names),
                          tuple(model.event_names), scale)

    def with_reference(self, Y: np.ndarray, n_out: int, t_end: float) -> MetricPlan:
        """This plan with a reference run (its test quantities, points reached, end time)."""
        return replace(self, reference={"Y": np.array(Y[:n_out], dtype=np.float64),
                                        "n_out": int(n_out), "t_end": float(t_end)})


def _pick(X, Yo, s_idx, o_idx):
    parts = []
    if s_idx.size:
        parts.append(X[:, :, s_idx])
    if o_idx.size:
        parts.append(Yo[:, :, o_idx])
    if not parts:
        return np.zeros(X.shape[:2] + (0,))
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=2)


def new_metrics(plan: MetricPlan, n: int, n_t: int = 0, trajectories: bool = False) -> dict:
    """Metric arrays for `n` runs, every number NaN (and ``"Y"`` with `trajectories`)."""
    ns, ne, nx = len(plan.state_names), len(plan.event_names), len(plan.extrema_names)
    m = {"status": np.zeros(n, dtype=np.int64), "n_out": np.zeros(n, dtype=np.int64),
         "t_end": np.full(n, np.nan), "n_rhs": np.zeros(n, dtype=np.int64),
         "retried": np.zeros(n, dtype=bool), "final": np.full((n, ns), np.nan),
         "event_first": np.full((n, ne), np.nan),
         "event_count": np.zeros((n, ne), dtype=np.int64), "min": np.full((n, nx), np.nan),
         "max": np.full((n, nx), np.nan), "cost": np.full(n, np.nan),
         "dt_end": np.full(n, np.nan), "n_common": np.zeros(n, dtype=np.int64),
         "messages": [""] * n, "methods": [""] * n, "n_simulations": 0}
    if trajectories:
        m["Y"] = np.full((n, n_t, len(plan.test_names)), np.nan)
    return m


def reduce_batch(plan: MetricPlan, batch, r: dict, into: dict, rows, method: str) -> None:
    """Write the metrics of one batch's runs into the rows `rows` of `into`.

    Parameters
    ----------
    plan : MetricPlan
    batch : codegen.batch.PreparedBatch
        The batch that ran (its statuses and event logs are read through it).
    r : dict
        What ``batch.run`` returned.
    into : dict
        A metrics dict (:func:`new_metrics`), with ``"Y"`` to keep the test trajectories.
    rows : ndarray of int64, shape (B,)
        Where the batch's runs go in `into`.
    method : str
        The method the batch ran with.
    """
    status, msgs = batch.statuses(r)
    n_out, n_rhs, t_reached = batch.counters(r)
    B = status.shape[0]
    te = batch.t_eval
    n_t = te.shape[0]
    first, count, last, x_last = batch.events(r)
    if plan.need_grid:
        X, Yo = r["out_x"], r["out_y"]
        valid = np.arange(n_t)[None, :] < n_out[:, None]  # (B, n_t)
        Y = _pick(X, Yo, plan.s_test, plan.o_test)
        E = _pick(X, Yo, plan.s_ext, plan.o_ext)
        final = np.full((B, X.shape[2]), np.nan)
        has = n_out > 0
        final[has] = X[np.nonzero(has)[0], n_out[has] - 1]
        bad_y = ~np.all(np.isfinite(Y) | ~valid[:, :, None], axis=(1, 2))
        bad_e = ~np.all(np.isfinite(E) | ~valid[:, :, None], axis=(1, 2))
        bad = (status >= 0) & (bad_y | bad_e)
        for b in np.nonzero(bad)[0]:
            if plan.extrema_names:
                msgs[b] = (f"non-finite test or extrema quantity although the integrator "
                           f"reported status {int(status[b])}")
            else:
                msgs[b] = (f"non-finite test quantity ({', '.join(plan.test_names)}) although "
                           f"the integrator reported status {int(status[b])}")
        status = np.where(bad, STATUS_NONFINITE_TEST, status)
    else:
        final = r["xf"].astype(np.float64, copy=True)
        Y = np.zeros((B, 1, 0))
    # ended by a terminal event: the final state is the state at the (latest) event
    ended = (status == Status.EVENT) & np.any(count > 0, axis=1)
    if np.any(ended):
        lt = np.where(count > 0, last, -np.inf)
        e = np.argmax(lt, axis=1)
        idx = np.nonzero(ended)[0]
        final[idx] = x_last[idx, e[idx]]
    t_end = np.where(status == 0, te[-1], t_reached).astype(float)
    into["status"][rows] = status
    into["n_out"][rows] = n_out
    into["t_end"][rows] = t_end
    into["n_rhs"][rows] = n_rhs
    into["final"][rows] = final
    into["event_first"][rows] = first
    into["event_count"][rows] = count
    for j, b in enumerate(rows):
        into["messages"][b] = msgs[j]
        into["methods"][b] = method
    nx = len(plan.extrema_names)
    if nx:
        lo = np.where(valid[:, :, None], E, np.inf).min(axis=1)
        hi = np.where(valid[:, :, None], E, -np.inf).max(axis=1)
        none = n_out == 0
        lo[none] = np.nan
        hi[none] = np.nan
        into["min"][rows] = lo
        into["max"][rows] = hi
    else:
        into["min"][rows] = np.full((B, 0), np.nan)
        into["max"][rows] = np.full((B, 0), np.nan)
    ref = plan.reference
    cost = np.full(B, np.nan)
    n_common = np.zeros(B, dtype=np.int64)
    dt_end = np.full(B, np.nan)
    if ref is not None:
        dt_end = t_end - ref["t_end"]
        ok = status >= 0
        c = np.where(ok, np.minimum(n_out, ref["n_out"]), 0)
        n_common = c
        for k in np.unique(c[ok]):
            g = np.nonzero(ok & (c == k))[0]
            d = plan.scale * (Y[g, :k] - ref["Y"][:k])
            cost[g] = np.sum((d * d).reshape(g.size, -1), axis=1)
    into["cost"][rows] = cost
    into["n_common"][rows] = n_common
    into["dt_end"][rows] = dt_end
    if "Y" in into and plan.need_grid:
        into["Y"][rows] = np.where(valid[:, :, None], Y, np.nan)


def empty_metrics(plan: MetricPlan, n: int, messages, status: int = STATUS_INVALID) -> dict:
    """The metrics of `n` runs that were not simulated (every number NaN), with their reasons."""
    m = new_metrics(plan, n)
    m["status"][:] = status
    m["messages"] = list(messages)
    return m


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
    if all("Y" in p for p in parts) and parts:
        out["Y"] = np.concatenate([p["Y"] for p in parts], axis=0)
    return out


def take_metrics(m: dict, idx) -> dict:
    """The rows `idx` of a metric dict."""
    idx = np.asarray(idx, dtype=np.int64)
    out = {k: m[k][idx] for k in METRIC_KEYS}
    out["messages"] = [m["messages"][i] for i in idx]
    out["methods"] = [m["methods"][i] for i in idx]
    out["n_simulations"] = 0
    return out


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
