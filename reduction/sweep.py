"""Step 1 of the two-step simplification: the element sweep.

For a set S of candidate elements (each a tuple of parameters of one compiled
model) and every subset c of S (levels n = |c| searched independently, not
greedily), every parameter of every element of c is set to zero in a copy of
the base parameter vector, and the model is simulated from the same initial
state. The cost of c is the squared distance of its test trajectories from the
level-0 run (nothing removed)::

    J(c) = sum_k sum_j ( s * (y_j^c(t_k) - y_j^0(t_k)) )^2,   t_k in the common grid

where ``y_j`` are the test quantities (states or outputs), ``s`` converts them
to the reporting unit (``unit="deg"``: ``s = 180/pi`` for angles in radians,
so J is in deg^2) and the common grid is the part of ``t_eval`` both runs
reached (see *Early termination* below).

Every subset goes through :meth:`codegen.CompiledModel.simulate_batch` (a few
calls at most); nothing is derived or compiled here.

Early termination
-----------------
A run that stops at a terminal event (e.g. lift-off, which zeroed masses move)
is compared with the reference on the grid points both reached: the first
``n_common = min(n_out^0, n_out^c)`` points of ``t_eval``. The difference of
their end times ``dt_end = t_end^c - t_end^0`` is reported beside the cost
(``t_end`` is the event time for a terminal event, ``t_eval[-1]`` for a run that
reached the end). ``cost="mean"`` divides J by ``n_common`` for a length-fair
comparison; the default ``"sum"`` is the paper's J.

Failures
--------
A run that fails (singular mass matrix, step-size collapse, step limit,
non-finite state or test quantity) is retried once with ``retry_method``
(default the stiff ``"rosenbrock23"``). If it still fails, its cost is ``inf``
(never NaN), its status and message are kept, and it is excluded from the best
and the ranking of its level, with the reason in :attr:`SweepResult.excluded`.
"""

from __future__ import annotations

import difflib
import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bondgraph.graph import sanitize
from codegen.status import Status
from sweep.engine import map_ranges, simulate_metrics, todo_ranges
from sweep.executors import InProcessExecutor, chunk_size_for
from sweep.metrics import MetricPlan, merge_metrics

from .errors import ReductionError

__all__ = ["run_sweep", "SweepResult", "STATUS_NONFINITE_TEST"]

#: Status of a run that the integrator reported fine but whose test quantities are not finite.
STATUS_NONFINITE_TEST = Status.NONFINITE_TEST  # sweep.metrics.STATUS_NONFINITE_TEST

_UNIT_SCALES = {"deg": 180.0 / math.pi}


@dataclass(frozen=True, repr=False)
class SweepResult:
    """The outcome of :func:`run_sweep`.

    Subset ``i`` removed the elements ``subsets[i]``; index 0 is always the
    reference (nothing removed, level 0).

    Attributes
    ----------
    elements : tuple of str
        The candidate elements, in the order given.
    subsets : tuple of tuple of str, length n_subsets
        Level by level, each level in ``itertools.combinations`` order.
    level : ndarray of int, shape (n_subsets,)
    levels : tuple of int
        The levels searched (0 always included: the reference).
    costs : ndarray, shape (n_subsets,)
        J(c) in ``cost_unit``; ``inf`` for a failed run, 0 for the reference.
    cost_unit : str
        E.g. ``"deg^2"``.
    cost_rule : str
        How J was computed (grid, early termination, scaling), in words.
    status : ndarray of int, shape (n_subsets,)
        Integrator status (0 end reached, 1 terminal event, < 0 failure; see
        :data:`codegen.MESSAGES`), or :data:`STATUS_NONFINITE_TEST`.
    messages : tuple of str
    methods : tuple of str
        The integration method whose run is reported (the retry's, if retried).
    retried : ndarray of bool
    t : ndarray, shape (n_t,)
        The time grid (``t_eval``).
    t_end, dt_end : ndarray, shape (n_subsets,)
        End time of each run, and its difference from the reference's.
    n_common : ndarray of int, shape (n_subsets,)
        Grid points the cost was computed on.
    test_names : tuple of str
    scale : float
        Factor applied to the test quantities before differencing.
    trajectories : ndarray, shape (n_subsets, n_t, n_test)
        The test quantities (unscaled), NaN past each run's end.
    best : dict of int -> int or None
        Per level, the index of the cheapest successful subset (None if all failed).
    ranking : dict of int -> tuple of int
        Per level, successful subset indices by increasing cost.
    excluded : tuple of (int, str)
        Failed subsets and why.
    wall_time : float
        Seconds for the whole sweep (simulations and scoring).
    n_simulations : int
        Runs integrated, retries included.
    """

    elements: tuple
    subsets: tuple
    level: np.ndarray
    levels: tuple
    costs: np.ndarray
    cost_unit: str
    cost_rule: str
    status: np.ndarray
    messages: tuple
    methods: tuple
    retried: np.ndarray
    t: np.ndarray
    t_end: np.ndarray
    dt_end: np.ndarray
    n_common: np.ndarray
    test_names: tuple
    scale: float
    trajectories: np.ndarray = field(compare=False)
    best: dict = field(default_factory=dict)
    ranking: dict = field(default_factory=dict)
    excluded: tuple = ()
    wall_time: float = 0.0
    n_simulations: int = 0

    # -- views -----------------------------------------------------------------
    @property
    def n_subsets(self) -> int:
        return len(self.subsets)

    @property
    def success(self) -> np.ndarray:
        """Per subset, whether its run was usable (status >= 0)."""
        return self.status >= 0

    @property
    def grid(self) -> str:
        """The time grid, in words."""
        t = self.t
        if len(t) < 2:
            return f"1 point at t = {t[0]:.6g} s"
        dt = np.diff(t)
        uniform = np.allclose(dt, dt[0], rtol=1e-9, atol=0)
        step = f"uniform step {dt[0]:.6g} s" if uniform else "non-uniform"
        return f"{len(t)} points, t = {t[0]:.6g} .. {t[-1]:.6g} s, {step}"

    def index(self, subset) -> int:
        """The index of a subset (any order of its element names)."""
        key = tuple(sorted(subset, key=self.elements.index))
        try:
            return self.subsets.index(key)
        except ValueError:
            raise ReductionError(f"subset {tuple(subset)!r} was not part of this sweep") from None

    def best_subset(self, level: int) -> tuple | None:
        """The removed elements of the cheapest successful subset of `level` (None if none)."""
        i = self.best.get(level)
        return None if i is None else self.subsets[i]

    def kept(self, i: int) -> tuple:
        """The candidate elements that subset `i` keeps."""
        return tuple(e for e in self.elements if e not in self.subsets[i])

    def to_rows(self, all_subsets: bool = False) -> list[dict]:
        """Rows of a Table-4-like table: per level the best subset (or every subset).

        Each row: ``level``, ``removed`` (tuple), ``kept`` (tuple), ``cost``,
        ``cost_unit``, ``dt_end``, ``status``, ``method``, ``message``. A level
        whose subsets all failed gives one row with ``removed=None`` and
        ``cost=None``.
        """
        rows = []
        for lev in self.levels:
            if all_subsets:
                idx = [i for i in range(self.n_subsets) if self.level[i] == lev]
            else:
                b = self.best.get(lev)
                if b is None:
                    rows.append(dict(level=lev, removed=None, kept=None, cost=None,
                                     cost_unit=self.cost_unit, dt_end=None, status=None,
                                     method=None, message="every subset of this level failed"))
                    continue
                idx = [b]
            for i in idx:
                ok = bool(self.status[i] >= 0)
                rows.append(dict(
                    level=lev, removed=self.subsets[i], kept=self.kept(i),
                    cost=float(self.costs[i]) if ok else None, cost_unit=self.cost_unit,
                    dt_end=float(self.dt_end[i]), status=int(self.status[i]),
                    method=self.methods[i], message=self.messages[i]))
        return rows

    def table(self) -> str:
        """The best subset per level as aligned text."""
        lines = [f"{'level':>5}  {'cost [' + self.cost_unit + ']':>16}  {'dt_end [s]':>11}  removed"]
        for r in self.to_rows():
            if r["removed"] is None:
                lines.append(f"{r['level']:>5}  {'(all failed)':>16}  {'':>11}  -")
                continue
            rem = ", ".join(r["removed"]) or "(none)"
            lines.append(f"{r['level']:>5}  {r['cost']:>16.6g}  {r['dt_end']:>11.3g}  {rem}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        n_fail = int(np.sum(self.status < 0))
        head = (f"SweepResult({len(self.elements)} elements {list(self.elements)}, "
                f"{self.n_subsets} subsets, {n_fail} failed, test={list(self.test_names)}, "
                f"grid: {self.grid}, wall {self.wall_time:.3g} s)")
        return head + "\n" + self.table()


def _resolve_params(model, elements) -> tuple[tuple, list[np.ndarray]]:
    if not isinstance(elements, dict) or not elements:
        raise ReductionError(
            "`elements` must be a non-empty dict {element name: (parameter names, ...)}")
    names, cols = [], []
    for el, pars in elements.items():
        if isinstance(pars, str):
            pars = (pars,)
        pars = tuple(pars)
        if not pars:
            raise ReductionError(f"element {el!r}: no parameters to zero; list at least one")
        idx = []
        for p in pars:
            key = p if p in model.param_index else sanitize(p)
            if key not in model.param_index:
                close = difflib.get_close_matches(key, model.param_names, n=3)
                hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
                raise ReductionError(
                    f"element {el!r}: unknown parameter {p!r} for model {model.name!r}{hint}; "
                    f"its parameters are {', '.join(model.param_names)}")
            idx.append(model.param_index[key])
        names.append(str(el))
        cols.append(np.array(sorted(set(idx)), dtype=np.int64))
    return tuple(names), cols


def _resolve_tests(model, test_states, test_outputs):
    test_states = (test_states,) if isinstance(test_states, str) else tuple(test_states or ())
    test_outputs = (test_outputs,) if isinstance(test_outputs, str) else tuple(test_outputs or ())
    if not test_states and not test_outputs:
        raise ReductionError("give `test_states` or `test_outputs`: the quantities J compares")
    s_idx, o_idx = [], []
    for s in test_states:
        key = s if s in model.state_index else sanitize(s)
        if key not in model.state_index:
            raise ReductionError(
                f"`test_states`: no state {s!r} in model {model.name!r}; its states are "
                f"{', '.join(model.state_names)}")
        s_idx.append(model.state_index[key])
    out_index = {n: i for i, n in enumerate(model.output_names)}
    for o in test_outputs:
        key = o if o in out_index else sanitize(o)
        if key not in out_index:
            close = difflib.get_close_matches(key, model.output_names, n=3)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise ReductionError(f"`test_outputs`: no output {o!r} in model {model.name!r}{hint}")
        o_idx.append(out_index[key])
    names = tuple(model.state_names[i] for i in s_idx) + tuple(model.output_names[i] for i in o_idx)
    return np.array(s_idx, dtype=np.int64), np.array(o_idx, dtype=np.int64), names


def _subsets(names, levels):
    n = len(names)
    if levels is None:
        levels = range(0, n + 1)
    levels = sorted(set(int(v) for v in levels))
    bad = [v for v in levels if not 0 <= v <= n]
    if bad:
        raise ReductionError(f"`levels` {bad} out of range: with {n} candidate elements use 0..{n}")
    levels = tuple(sorted(set(levels) | {0}))
    subs, lev = [], []
    for k in levels:
        for c in itertools.combinations(names, k):
            subs.append(c)
            lev.append(k)
    return tuple(subs), np.array(lev, dtype=np.int64), levels


def _cost_fn(cost):
    if callable(cost):
        return cost, "user cost function on the common grid"
    if cost == "sum":
        return (lambda t, a, b: float(np.sum((b - a) ** 2))), "sum over the common grid"
    if cost == "mean":
        return ((lambda t, a, b: float(np.sum((b - a) ** 2)) / max(len(t), 1)),
                "sum over the common grid / number of common grid points")
    raise ReductionError(f"`cost` must be 'sum', 'mean' or a callable f(t, y_ref, y_run); got {cost!r}")


@dataclass(frozen=True)
class _SweepTask:
    """What every chunk of a sweep shares (sent once per worker)."""

    model: object
    plan: MetricPlan
    x0: np.ndarray
    te: np.ndarray
    opts: dict


def _sweep_chunk(task: _SweepTask, P: np.ndarray) -> dict:
    """One chunk of a sweep: every row with `method`, the failures again with `retry_method`
    (:func:`sweep.engine.simulate_metrics`; a singular configuration belongs to the model, a
    closed chain folding flat, so it is not retried: :func:`codegen.status.should_retry`)."""
    return simulate_metrics(task.model, task.plan, P, task.x0, task.te, keep_trajectories=True,
                            **task.opts)


def run_sweep(model, base_params, x0, t_eval, elements: dict, *, test_states=(), test_outputs=(),
              levels=None, cost="sum", unit: str = "1", scale: float | None = None,
              events=None, u=None, rtol: float = 1e-6, atol=1e-9, method: str = "dopri5",
              retry_method: str | None = "rosenbrock23", batch_size: int | None = None,
              max_steps: int = 1_000_000, max_step: float | None = None,
              progress: Callable[[int, int], None] | None = None,
              adjust: Callable | None = None, executor=None,
              chunk_size: int | None = None) -> SweepResult:
    """Sweep every subset of candidate elements: zero their parameters, simulate, score.

    Parameters
    ----------
    model : codegen.CompiledModel
        Compiled once by the caller; only ``simulate_batch`` is called.
    base_params : array_like, shape (n_params,), dict, or None
        The parameter vector of the original system (a dict goes through
        ``model.params``; None: the defaults). Zeroing acts on this vector as
        is: derived defaults are not recomputed, so list every parameter
        that must vanish with an element.
    x0 : array_like, shape (n_states,)
        The common initial state.
    t_eval : array_like, shape (n_t,)
        The time grid J is computed on.
    elements : dict of str -> tuple of str
        Candidate element name -> the parameters zeroed when it is removed
        (model parameter names, dotted names allowed: ``thigh.m`` -> ``thigh_m``).
    test_states, test_outputs : sequence of str
        The quantities compared (states by name, outputs such as ``f_thigh_J``).
    levels : iterable of int, optional
        Levels (numbers of removed elements) to search; default ``0 .. n``.
        Level 0, the reference, is always run.
    cost : {"sum", "mean"} or callable
        ``"sum"``: J as above. ``"mean"``: J / n_common. A callable
        ``f(t_common, y_ref, y_run) -> float`` gets the scaled test arrays
        (shape (n_common, n_test)).
    unit : str
        Unit of the scaled test quantities; J is reported in ``unit^2``.
        ``"deg"`` converts radians to degrees unless `scale` is given.
    scale : float, optional
        Factor applied to the test quantities (default: from `unit`, else 1).
    events, u, rtol, atol, max_steps, max_step
        Passed to ``simulate_batch`` for every run.
    method : str
        First integration method; failures are retried with `retry_method`
        (None: no retry).
    batch_size : int, optional
        Runs per ``simulate_batch`` call (default: all at once, or fewer when
        outputs are needed, keeping each call's output array below ~200 MB).
    progress : callable(done, total), optional
        Called as chunks of runs finish.
    adjust : callable(subset, p) -> None, optional
        Called with each subset (a tuple of element names) and its parameter
        row after zeroing, to set parameters that depend on what was removed
        (e.g. the hip-torque replay scale of a simplified leg); edits `p` in place.
        It runs in this process, before any run is sent out.
    executor : reduction.executors.Executor, optional
        Where the runs are computed (default: in this process, batched, numba
        threads). Results are bit for bit the same on every executor.
    chunk_size : int, optional
        Runs per chunk sent to the executor (default:
        :func:`reduction.executors.chunk_size_for`; in-process: all at once).

    Returns
    -------
    SweepResult

    Raises
    ------
    ReductionError
        On unknown elements, parameters, tests or levels, or when the
        reference run (nothing removed) fails with both methods.
    """
    t0_wall = time.perf_counter()
    names, cols = _resolve_params(model, elements)
    s_idx, o_idx, test_names = _resolve_tests(model, test_states, test_outputs)
    subsets, level, levels = _subsets(names, levels)
    cost_f, cost_words = _cost_fn(cost)
    if scale is None:
        scale = _UNIT_SCALES.get(unit, 1.0)
    scale = float(scale)
    te = np.ascontiguousarray(t_eval, dtype=np.float64)
    if te.ndim != 1 or te.size < 1:
        raise ReductionError("`t_eval` must be a non-empty 1-dimensional array")
    if base_params is None:
        p0 = model.default_params()
    elif isinstance(base_params, dict):
        p0 = model.params(**base_params)
    else:
        p0 = np.array(base_params, dtype=np.float64)
        if p0.shape != (model.n_params,):
            raise ReductionError(
                f"`base_params` has shape {p0.shape}; model {model.name!r} has {model.n_params} "
                f"parameters ({', '.join(model.param_names)})")
    col_of = dict(zip(names, cols, strict=True))
    P = np.repeat(p0[None, :], len(subsets), axis=0)
    for i, c in enumerate(subsets):
        for el in c:
            # p_j = 0 for every parameter j of every removed element
            P[i, col_of[el]] = 0.0
        if adjust is not None:
            adjust(tuple(c), P[i])

    S = len(subsets)
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    plan = MetricPlan(s_idx, o_idx, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                      test_names, (), tuple(model.state_names), tuple(model.event_names))
    opts = dict(u=u, events=events, rtol=rtol, atol=atol, method=method,
                retry_method=retry_method, max_steps=max_steps, max_step=max_step,
                batch_size=batch_size)
    task = _SweepTask(model=model, plan=plan, x0=x0, te=te, opts=opts)
    ex = executor if executor is not None else InProcessExecutor()
    if chunk_size is None:
        chunk_size = chunk_size_for(S, ex)
    parts = map_ranges(ex, _sweep_chunk, task, todo_ranges(S, chunk_size),
                       lambda a, b: P[a:b], progress=progress)
    m = merge_metrics(parts)
    Y, status, n_out, t_end = m["Y"], m["status"], m["n_out"], m["t_end"]
    retried, messages, methods = m["retried"], m["messages"], m["methods"]
    n_sims = m["n_simulations"]
    if status[0] < 0:
        raise ReductionError(
            f"the reference run (nothing removed) of model {model.name!r} failed: {messages[0]}; "
            "fix the base parameters, initial state or tolerances before sweeping")

    dt_end = t_end - t_end[0]
    n_common = np.minimum(n_out, n_out[0])
    costs = np.full(S, np.inf)
    excluded = []
    for i in range(S):
        if status[i] < 0:
            excluded.append((i, f"{subsets[i]}: status {int(status[i])}: {messages[i]}"))
            continue
        k = int(n_common[i])
        a = scale * Y[0, :k]
        b = scale * Y[i, :k]
        J = cost_f(te[:k], a, b)
        if not math.isfinite(J):
            status[i] = STATUS_NONFINITE_TEST
            messages[i] = f"non-finite cost {J!r}"
            excluded.append((i, f"{subsets[i]}: status {STATUS_NONFINITE_TEST}: {messages[i]}"))
            continue
        costs[i] = J
    best, ranking = {}, {}
    for lev in levels:
        idx = [i for i in range(S) if level[i] == lev and status[i] >= 0]
        idx.sort(key=lambda i: (costs[i], i))
        ranking[lev] = tuple(idx)
        best[lev] = idx[0] if idx else None
    cost_unit = f"{unit}^2"
    rule = (f"J = {cost_words} of (scale*(y_c - y_0))^2 summed over the test quantities "
            f"{list(test_names)}, scale = {scale:.6g} ({unit}); common grid = the first "
            "min(n_out_0, n_out_c) points of t_eval; end-time difference reported as dt_end")
    return SweepResult(
        elements=names, subsets=subsets, level=level, levels=levels, costs=costs,
        cost_unit=cost_unit, cost_rule=rule, status=status, messages=tuple(messages),
        methods=tuple(methods), retried=retried, t=te.copy(), t_end=t_end, dt_end=dt_end,
        n_common=n_common, test_names=test_names, scale=scale, trajectories=Y, best=best,
        ranking=ranking, excluded=tuple(excluded), wall_time=time.perf_counter() - t0_wall,
        n_simulations=n_sims)
