"""Batches of runs with their options checked and their buffers allocated once.

:meth:`codegen.CompiledModel.prepare_batch` makes a :class:`PreparedBatch`:
``batch.run(X0, P)`` copies up to ``rows`` initial states and parameter rows
into its own buffers and calls the compiled batch driver on the CPUs' threads;
the results are the filled arrays (views of the first B rows, overwritten by
the next call). Nothing is allocated per call, nothing is decoded per run:
:meth:`PreparedBatch.statuses` and :meth:`PreparedBatch.events` read the
statuses and event logs of all rows at once (a message is written only for a
row that needs one: a failure, or a closed chain's singularity).

With ``dense=False`` the states are not written on ``t_eval`` (one row per
run); the final state (``xf``), the event log and the counters still are.
This is what a sweep calls when it needs a few numbers per run, not
trajectories.
"""

from __future__ import annotations

import numpy as np

from . import _abi as A
from . import _run
from .status import MESSAGES, Status

__all__ = ["PreparedBatch"]


class PreparedBatch:
    """Up to ``rows`` runs at a time on one grid, with one set of options.

    Attributes
    ----------
    rows : int
        The most runs one call takes.
    t_eval : ndarray, shape (n_t,)
    dense, want_y : bool
        Whether the states (and the outputs) are written on ``t_eval``.
    max_events : int
        Event records kept per run.
    """

    def __init__(self, model, named: dict, rows: int, dense: bool, want_y: bool,
                 max_events: int):
        self.model = model
        self.named = named
        self.rows = int(rows)
        self.t_eval = named["t_eval"]
        self.dense, self.want_y, self.max_events = bool(dense), bool(want_y), int(max_events)

    def run(self, X0, P) -> dict:
        """Run the rows of `X0` and `P` (shapes (B, n_states), (B, n_params), B <= rows).

        Returns
        -------
        dict
            The driver's arrays by name (:data:`codegen._abi.INTEGRATE_ARGS`), those with a
            batch axis as views of their first B rows: ``out_x`` (B, n_t or 1, n),
            ``out_y``, ``info``, ``finfo``, ``elog``, ``xf``, ... Rows of ``out_x`` past a
            run's ``n_out`` are stale.
        """
        B = X0.shape[0]
        if not 1 <= B <= self.rows or P.shape[0] != B:
            raise ValueError(f"a prepared batch takes 1 to {self.rows} rows of x0 and p, "
                             f"got {X0.shape[0]} and {P.shape[0]}")
        a = self.named
        a["x0"][:B] = X0
        if P.shape[1]:  # a model without parameters runs on one placeholder column
            a["p"][:B] = P
        named = {k: (v[:B] if k in A.BATCH_ARGS else v) for k, v in a.items()}
        _run.dispatch(named, B)
        return named

    def counters(self, r: dict) -> tuple:
        """``(n_out, n_rhs, t_reached)`` of the rows of a :meth:`run` result (copies)."""
        info = r["info"]
        return (info[:, A.I_NOUT].astype(np.int64), info[:, A.I_NRHS].astype(np.int64),
                r["finfo"][:, A.FI_T].astype(np.float64))

    def statuses(self, r: dict) -> tuple:
        """``(status, messages)`` of the rows of a :meth:`run` result.

        A closed chain's singularity (its indicator event, or its guard in the kernels)
        is reported as :attr:`Status.SINGULAR_CONFIGURATION` with its message, as by
        ``simulate_batch``; the message of every other row is that of its status.
        """
        info = r["info"]
        status = info[:, A.I_STATUS].copy()
        m = self.model
        look = (status != Status.SUCCESS) & (status != Status.EVENT)
        if m._singular:  # an event that ended the run may be a singularity's indicator
            nev = info[:, A.I_NEVENTS]
            ok = (nev >= 1) & (nev <= self.max_events)
            last = np.full(status.shape[0], -1, dtype=np.int64)
            rows = np.nonzero(ok)[0]
            last[rows] = r["elog"][rows, nev[rows] - 1, 1].astype(np.int64)
            look |= (status == Status.EVENT) & np.isin(last, list(m._singular))
        msgs = [MESSAGES[Status.SUCCESS]] * status.shape[0]
        for b in np.nonzero(status == Status.EVENT)[0]:
            msgs[b] = MESSAGES[Status.EVENT]
        for b in np.nonzero(look)[0]:
            st, msg, _, _ = m._decode(info[b], r["finfo"][b], r["elog"][b], self.max_events,
                                      warn=False)
            status[b] = st
            msgs[b] = msg
        return status, msgs

    def events(self, r: dict) -> tuple:
        """Per run and named event: ``(first time, count, last time, state at the last)``.

        Returns
        -------
        first, last : ndarray, shape (B, n_events)
            NaN where the event did not occur.
        count : ndarray of int64, shape (B, n_events)
            Occurrences recorded (at most ``max_events`` per run in all).
        x_last : ndarray, shape (B, n_events, n_states)
        """
        m = self.model
        elog, nev = r["elog"], r["info"][:, A.I_NEVENTS]
        B, n = elog.shape[0], m.n_states
        names = m.event_names
        first = np.full((B, len(names)), np.nan)
        last = np.full((B, len(names)), np.nan)
        count = np.zeros((B, len(names)), dtype=np.int64)
        x_last = np.full((B, len(names), n), np.nan)
        k = np.minimum(nev, elog.shape[1])
        if not names or not np.any(k):
            return first, count, last, x_last
        valid = np.arange(elog.shape[1])[None, :] < k[:, None]
        idx = elog[:, :, 1]
        rows = np.arange(B)
        for j, name in enumerate(names):
            hit = valid & (idx == m._all_events.index(name))
            count[:, j] = hit.sum(axis=1)
            some = count[:, j] > 0
            i0 = np.argmax(hit, axis=1)
            i1 = hit.shape[1] - 1 - np.argmax(hit[:, ::-1], axis=1)
            first[some, j] = elog[rows[some], i0[some], 0]
            last[some, j] = elog[rows[some], i1[some], 0]
            x_last[some, j] = elog[rows[some], i1[some], 2:2 + n]
        return first, count, last, x_last
