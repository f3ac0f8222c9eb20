"""Calling the compiled driver: the mode tables, the argument arrays, and reading them back.

One driver runs every model (:mod:`codegen._integrators`): a plain run is a
hybrid run with one final mode and no transitions. :class:`Tables` is the mode
graph as the driver reads it (:mod:`codegen._abi`); :func:`execute` allocates
the outputs, calls ``integrate`` or ``integrate_batch`` with the arguments
named by :func:`codegen._abi.integrate_args`, and returns the raw arrays, which
:func:`event_dicts`, :func:`transitions` and :func:`status_message` read.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import _abi as A
from . import integrators
from .results import TransitionRecord, _message
from .status import Status

__all__ = ["Tables", "plain_tables", "thread_scratch", "build_args", "execute", "event_dicts", "transitions",
           "status_message", "PreparedRun", "dispatch"]

_READY = integrators.READY


@dataclass(frozen=True, eq=False)
class Tables:
    """The modes and transitions of a run, as the driver reads them.

    Attributes
    ----------
    ev_cfg : ndarray of int64, shape (n_modes, 3, n_events)
        Per mode, the terminal flags, directions and active flags of every compiled event.
    modes : ndarray of int64, shape (n_modes, N_MODE)
    mode_p : ndarray, shape (n_modes, n_p)
        The parameter values each mode sets (NaN: not set).
    trans : ndarray of int64, shape (n_transitions, N_TRANS)
    mode0 : int
    reset : int
        The reset kernel's address (0: none).
    reset_work : int
        Work entries of the reset kernel's buffer beyond n + n_p.
    mode_names, trans_names : tuple of str
    """

    ev_cfg: np.ndarray
    modes: np.ndarray
    mode_p: np.ndarray
    trans: np.ndarray
    mode0: int = 0
    reset: int = 0
    reset_work: int = 0
    mode_names: tuple = ("default",)
    trans_names: tuple = ()


def plain_tables(term, dirs, act, n_p: int) -> Tables:
    """One final mode with the given event settings, no transitions."""
    ev = np.ascontiguousarray(np.stack([term, dirs, act])[None, :, :], dtype=np.int64)
    return Tables(ev_cfg=ev, modes=np.ones((1, A.N_MODE), dtype=np.int64),
                  mode_p=np.full((1, n_p), np.nan), trans=np.zeros((0, A.N_TRANS), dtype=np.int64))


def thread_scratch(owner, attr: str) -> dict:
    """This thread's reusable buffers of `owner`'s runs (the ``scratch`` of
    :func:`build_args`), kept in the ``threading.local`` named `attr` on it."""
    local = owner.__dict__.get(attr)
    if local is None:
        local = owner.__dict__[attr] = threading.local()
    d = getattr(local, "d", None)
    if d is None:
        d = local.d = {}
    return d


def build_args(kern, x0, p, te, ut, uv, atol, rtol, method, max_steps, h_max, h_first, tables,
               *, want_y, n_outputs, dense=True, section=-1, strides=0, max_events=10_000,
               max_transitions=1000, max_sections=1000, zeno_dt=0.0, max_zeno=10, batch=False,
               scratch=None, nan_fill=True):
    """The driver's arguments by name (:data:`codegen._abi.INTEGRATE_ARGS`), outputs allocated.

    ``x0`` and ``p`` are 1-d for one run, 2-d (B rows) with ``batch=True``. ``scratch``
    (a dict, one per thread) keeps the event log, options and counters of one-run calls
    between calls: their results are copied out, and a fresh 10,000-row log per call costs
    more than a short run (a large allocation is a fresh mapping of pages). A batch's
    ``out_x``/``out_y`` start as NaN, unless ``nan_fill=False`` (for a caller that sets the
    rows past each run's last output itself: filling 256 runs of the leg on a 1 ms grid,
    17 MB, cost 11-50 ms under load, more than the runs).
    """
    n = x0.shape[-1]
    n_t = te.shape[0]
    lead = (x0.shape[0],) if batch else ()
    rows = n_t if dense else 1
    if scratch is not None and not batch:
        fopt = scratch.get("fopt")
        if fopt is None:
            fopt = scratch["fopt"] = np.empty(A.N_FOPT)
            scratch["iopt"] = np.empty(A.N_IOPT, dtype=np.int64)
            scratch["info"] = np.zeros(A.N_INFO, dtype=np.int64)
            scratch["finfo"] = np.zeros(A.N_FINFO)
        iopt = scratch["iopt"]
    else:
        fopt = np.empty(A.N_FOPT)
        iopt = np.empty(A.N_IOPT, dtype=np.int64)
    fopt[A.F_RTOL] = rtol
    fopt[A.F_H_MAX] = h_max
    fopt[A.F_H_FIRST] = h_first
    fopt[A.F_ZENO_DT] = zeno_dt
    iopt[A.O_METHOD] = method
    iopt[A.O_MAX_STEPS] = max_steps
    iopt[A.O_WANT_Y] = int(want_y)
    iopt[A.O_DENSE] = int(dense)
    iopt[A.O_MODE0] = tables.mode0
    iopt[A.O_SECTION] = section
    iopt[A.O_STRIDES] = strides
    iopt[A.O_MAX_ZENO] = max_zeno
    iopt[A.O_RESET_WORK] = tables.reset_work
    if tables.reset:
        kern = kern.copy()
        kern[A.K_RESET] = tables.reset
    ny = n_outputs if want_y else 0
    if batch and nan_fill:  # a batch's rows past a failure are NaN, as the callers expect
        out_x, out_y = np.full((*lead, rows, n), np.nan), np.full((*lead, rows, ny), np.nan)
    elif batch:
        out_x, out_y = np.empty((*lead, rows, n)), np.empty((*lead, rows, ny))
    else:
        out_x, out_y = np.empty((rows, n)), np.empty((rows, ny))
    ne, nt, ns = max(int(max_events), 1), max(int(max_transitions), 1), max(int(max_sections), 1)
    if scratch is not None and not batch:
        elog, tlog, slog = (_buffer(scratch, "elog", (ne, 2 + n)),
                            _buffer(scratch, "tlog", (nt, 2 + 2 * n)),
                            _buffer(scratch, "slog", (ns, 1 + n)))
        slog.fill(np.nan)
        info, finfo, xf = scratch["info"], scratch["finfo"], _buffer(scratch, "xf", (n,))
        out_m = _buffer(scratch, "out_m", (rows,), np.int64)
    else:
        elog = np.empty((*lead, ne, 2 + n))
        tlog = np.empty((*lead, nt, 2 + 2 * n))
        slog = np.full((*lead, ns, 1 + n), np.nan)
        info, finfo = np.zeros((*lead, A.N_INFO), dtype=np.int64), np.zeros((*lead, A.N_FINFO))
        xf = np.empty((*lead, n))
        out_m = np.zeros((*lead, rows), dtype=np.int64)
    return dict(
        kern=kern, x0=x0, p=p, t_eval=te, ut=ut, uv=uv, atol=atol, fopt=fopt, iopt=iopt,
        ev_cfg=tables.ev_cfg, modes=tables.modes, mode_p=tables.mode_p, trans=tables.trans,
        out_x=out_x, out_y=out_y, out_m=out_m, elog=elog, tlog=tlog, slog=slog, info=info,
        finfo=finfo, xf=xf)


def _buffer(scratch, name, shape, dtype=np.float64):
    """A buffer of `scratch` with this shape (made again when the shape changes)."""
    b = scratch.get(name)
    if b is None or b.shape != shape:
        b = scratch[name] = np.empty(shape, dtype=dtype)
    return b


def execute(*a, batch=False, threads=None, **kw):
    """Run the driver once (``x0``, ``p`` 1-d) or as a batch (2-d, ``batch=True``).

    Arguments as :func:`build_args`; ``threads`` caps the batch's threads (default
    :func:`batch_threads`; 1: in this thread, no pool). Returns the argument arrays by
    name, filled.
    """
    args = build_args(*a, batch=batch, **kw)
    if not batch:
        call = tuple(args.values())  # build_args makes them in INTEGRATE_ARGS order
        (_READY.get("integrate") or integrators.entry("integrate", call))(*call)
        return args
    dispatch(args, args["x0"].shape[0], threads=threads)
    return args


def dispatch(args: dict, B: int, threads: int | None = None) -> None:
    """Run the B rows of a batch's arguments (by name) on this process's batch threads
    (at most `threads`; default :func:`batch_threads`)."""
    if B == 1:
        # one row: the single-run entry on row views (no parallel region to start)
        one = {k: (v[0] if k in A.BATCH_ARGS else v) for k, v in args.items()}
        call = A.integrate_args(**one)
        (_READY.get("integrate") or integrators.entry("integrate", call))(*call)
        return
    call = A.integrate_args(**args)
    fn = _READY.get("integrate_batch") or integrators.entry("integrate_batch", (*call, 0, B))
    threads = min(batch_threads() if threads is None else max(int(threads), 1), B)
    if threads <= 1 or B < SERIAL_ROWS:
        fn(*call, 0, B)
        return
    # row ranges on a pool of threads (the compiled loop releases the GIL); more ranges than
    # threads, so that runs of unequal cost balance
    n_chunks = min(B, 8 * threads)
    edges = np.linspace(0, B, n_chunks + 1).astype(np.int64)
    futures = [_pool(threads).submit(fn, *call, int(a), int(b))
               for a, b in zip(edges[:-1], edges[1:]) if b > a]
    for f in futures:
        f.result()


_POOL: dict = {}
#: batches of fewer rows run in the calling thread: waking pool threads costs more than
#: a few runs (measured: 3 SLIP strides, 0.3 ms on the pool under load, 0.1 ms serially)
SERIAL_ROWS = 8


def batch_threads() -> int:
    """Threads of a batch: ``$BONDLEG_THREADS``, else the CPUs this process may use."""
    env = os.environ.get("BONDLEG_THREADS", "")
    if env.strip().isdigit() and int(env) > 0:
        return int(env)
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return max(os.cpu_count() or 1, 1)


def _pool(threads: int) -> ThreadPoolExecutor:
    """The batch threads of this process (a forked child makes its own: threads do not fork)."""
    key = (os.getpid(), threads)
    pool = _POOL.get(key)
    if pool is None:
        pool = _POOL[key] = ThreadPoolExecutor(max_workers=threads,
                                               thread_name_prefix="bondleg-batch")
    return pool


def event_dicts(event_names, all_events, singular, elog, n_events, max_events, n):
    """``(t_events, x_events)``: per event name (the singularity indicators left out)."""
    k = min(int(n_events), max_events)
    if k == 0:  # the common case: no event, no masks
        return ({name: np.empty(0) for name in event_names},
                {name: np.empty((0, n)) for name in event_names})
    idx = elog[:k, 1]
    td, xd = {}, {}
    for j, name in enumerate(all_events):
        if j in singular:
            continue  # reported by the status, not as an event of the model
        sel = idx == j
        td[name] = elog[:k, 0][sel].copy()
        xd[name] = elog[:k, 2:][sel].copy()
    return td, xd


def transitions(tables, hybrid_events, tlog, n_trans, n) -> tuple:
    """The transition log as :class:`TransitionRecord` s."""
    out = []
    for r in tlog[:min(int(n_trans), tlog.shape[0])]:
        j = int(r[1])
        src, ev, dst = (int(v) for v in tables.trans[j, :3])
        out.append(TransitionRecord(
            t=float(r[0]), name=tables.trans_names[j], event=hybrid_events[ev],
            source=tables.mode_names[src], target=tables.mode_names[dst],
            x_before=r[2:2 + n].copy(), x_after=r[2 + n:2 + 2 * n].copy()))
    return tuple(out)


def status_message(status, detail, detail2, t_reached, state_names, tables, event_names,
                   section_name=None, strides=0, n_sections=0, reset_checks=()):
    """The message of a driver status that :mod:`codegen.model` does not explain itself."""
    st = int(status)
    head = Status(st) if st in Status._value2member_map_ else None
    if head is Status.ZENO:
        tr = tables.trans_names[detail] if 0 <= detail < len(tables.trans_names) else f"#{detail}"
        src, ev, dst = (int(v) for v in tables.trans[detail, :3])
        return (f"Zeno behaviour: transition {tr!r} ({tables.mode_names[src]} --{event_names[ev]}--> "
                f"{tables.mode_names[dst]}) and the ones before it fired without time advancing "
                f"(within a few ulp) at t = {t_reached:.9g}: a guard re-triggers at once after "
                "its reset, or the events accumulate; the run stops there")
    if head is Status.NO_WAY_OUT:
        name = tables.mode_names[detail] if 0 <= detail < len(tables.mode_names) else f"#{detail}"
        return (f"No way out: the run entered mode {name!r} at t = {t_reached:.9g}, which has "
                "no outgoing transition and is not declared final")
    if head in (Status.SINGULAR_IMPACT, Status.IMPULSE_SIGN):
        tr = tables.trans_names[detail] if 0 <= detail < len(tables.trans_names) else f"#{detail}"
        if head is Status.SINGULAR_IMPACT:
            return (f"Singular impact matrix: the linear solve of the reset of transition {tr!r} "
                    f"met a zero pivot at t = {t_reached:.9g}")
        checks = reset_checks[detail] if detail < len(reset_checks) else ()
        what = checks[detail2] if 0 <= detail2 < len(checks) else f"sign check {detail2}"
        return (f"Impulse of the wrong sign: the reset of transition {tr!r} at t = "
                f"{t_reached:.9g} gives {what}, which must not be negative (an impulse that "
                "pulls instead of pushes): the contact would not hold")
    if head is Status.STRIDES:
        return (f"The run reached its {strides}{_ordinal(strides)} crossing of the section "
                f"{section_name!r} at t = {t_reached:.9g}.")
    if head is Status.STRIDES_INCOMPLETE:
        return (f"Too few section crossings: the run reached t_end = {t_reached:.9g} after "
                f"{n_sections} of the {strides} crossings of {section_name!r} asked for")
    return _message(st, detail, state_names, t_reached)


def _ordinal(k: int) -> str:
    return "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")


class PreparedRun:
    """Repeated runs of one model on one grid with every argument checked and allocated once.

    Made by :meth:`codegen.CompiledModel.prepare_run`. :meth:`run_into` copies
    ``x0`` and ``p`` into its own buffers and calls the compiled driver: no
    checks, no allocation, the results in the arrays below (overwritten by the
    next call). For tight loops and controllers.

    Attributes
    ----------
    fn : numba dispatcher
        The compiled ``integrate``; ``fn(*args)`` runs with the buffers as they are.
    args : tuple
        Its arguments by :data:`codegen._abi.INTEGRATE_ARGS` (``named`` by name).
    x0, p : ndarray
        The input buffers (shape (n_states,), (n_p,)).
    t_eval : ndarray, shape (n_t,)
    x : ndarray, shape (n_t, n_states)
        The states (rows past ``n_out`` are stale).
    y : ndarray, shape (n_t, n_outputs)
    info, finfo : ndarray
        Status and counters by the ``I_*`` / ``FI_*`` slots of :mod:`codegen._abi`.
    """

    def __init__(self, model, named: dict, hybrid=None):
        self.model = model
        self.named = named
        self._hybrid = hybrid
        self.args = A.integrate_args(**named)
        self.fn = _READY.get("integrate") or integrators.entry("integrate", self.args)
        self.x0, self.p = named["x0"], named["p"]
        self.t_eval, self.x, self.y = named["t_eval"], named["out_x"], named["out_y"]
        self.info, self.finfo = named["info"], named["finfo"]
        self._ep = None  # fn's overload for these buffers (codegen._jit.entry_point)

    def run_into(self, x0=None, p=None) -> int:
        """Run from ``x0`` with ``p`` (None: the buffers' current values); returns the status.

        ``x0`` and ``p`` must have the model's shapes (they are copied, not checked).
        """
        if x0 is not None:
            self.x0[:] = x0
        if p is not None:
            self.p[:] = p
        ep = self._ep
        if ep is None:  # the buffers' types never change: the compiled overload, found once
            from ._jit import entry_point

            self.fn(*self.args)
            self._ep = entry_point(self.fn, self.args) or self.fn
        else:
            ep(*self.args)
        return self.info.item(A.I_STATUS)

    @property
    def n_out(self) -> int:
        """Rows of ``x`` written by the last run."""
        return int(self.info[A.I_NOUT])

    def result(self):
        """The last run as a :class:`codegen.SimulationResult` (copies)."""
        n = self.named
        r = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in n.items()}
        return self.model._result(self.t_eval, r, r["out_y"].shape[1] > 0,
                                  r["elog"].shape[0], hybrid=self._hybrid)
