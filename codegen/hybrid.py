"""Compiled hybrid runs: modes, guards and resets executed by the one compiled driver.

A :class:`bondgraph.model.Hybrid` on a :class:`codegen.CompiledModel` becomes
a :class:`CompiledHybrid`: the mode tables (per mode, parameter values and
event settings; per transition, source, guard event, target and reset) and a
reset kernel generated from the reset expressions (:mod:`codegen._reset_gen`,
cached by content like the model's kernels). Every mode runs the model's one
set of kernels: nothing recompiles between modes, and no Python runs between
them. See docs/hybrid.md for the semantics.

Examples
--------
>>> hy = compile_hybrid(model, hybrid, system)           # doctest: +SKIP
>>> run = hy.simulate(x0, np.linspace(0, 3, 301))       # doctest: +SKIP
>>> run.mode, run.transitions, run.t_sections          # doctest: +SKIP
>>> s = hy.strides(X0, P, n=1)                          # doctest: +SKIP
>>> s.x, s.t, s.status                                  # doctest: +SKIP
"""

from __future__ import annotations

import math

import numpy as np

from . import _abi, _run, cache, integrators
from .errors import CodegenError
from .results import StridesResult
from .status import Status

__all__ = ["CompiledHybrid", "compile_hybrid", "load_hybrid"]

#: prepared batches of fewer strides run in the calling thread (measured: 108 SLIP strides
#: took longer on 2 pool threads than serially under a load of 4, the GIL's turns included)
PARALLEL_ROWS = 256
_STRIDES = int(Status.STRIDES)  # compared with arrays: a plain int (an IntEnum is slower)


def compile_hybrid(model, hybrid, system=None):
    """The compiled form of `hybrid` on `model` (reset kernel from the cache when there).

    Parameters
    ----------
    model : CompiledModel
    hybrid : bondgraph.model.Hybrid
    system : bondgraph.system.DerivedSystem, optional
        The model's derived equations; needed only to generate the reset kernel
        the first time (a cached one loads without sympy).

    Returns
    -------
    CompiledHybrid

    Raises
    ------
    bondgraph.errors.ModelError
        On a name that the model does not have (every problem listed).
    CodegenError
        When the reset kernel is not cached and `system` is not given.
    """
    hybrid.check(states=model.state_names, params=model.param_names,
                 events=model.event_names, outputs=model.output_names)
    from . import _reset_gen as G

    mod = key = body = None
    if G.has_resets(hybrid):
        key = G.reset_key(model.key, hybrid)
        got = cache.load_existing(key)
        if got is not None:
            mod, body = got
        else:
            if system is None:
                raise CodegenError(
                    f"hybrid phase {hybrid.name!r}: its reset kernel is not in the cache; pass "
                    "the model's derived system to compile_hybrid(model, hybrid, system)")
            mod, _hit, body = cache.load_module(key, lambda: G.generate_reset_module(
                system, hybrid, key))
    return CompiledHybrid(model, hybrid, mod, key, G.reset_work(hybrid), body)


def load_hybrid(model, hybrid):
    """:func:`compile_hybrid` without a system: None when the reset kernel is not cached."""
    try:
        return compile_hybrid(model, hybrid)
    except CodegenError:
        return None


class CompiledHybrid:
    """A hybrid phase ready to run on its compiled model.

    Attributes
    ----------
    model : CompiledModel
    hybrid : bondgraph.model.Hybrid
    mode_names, transition_names : tuple of str
    section : str or None
        The default section event.
    """

    def __init__(self, model, hybrid, reset_module, reset_key, reset_work, reset_source=None):
        self.model = model
        self._reset_source = reset_source
        self.hybrid = hybrid
        self._reset_mod = reset_module
        self.reset_key = reset_key
        self._reset_work = reset_work
        self._reset_fn = None
        self.mode_names = hybrid.mode_names
        self.transition_names = tuple(tr.label for tr in hybrid.transitions)
        self.section = hybrid.section
        self._tables = {}
        self._outputs_prep = None
        self._checks = tuple(tuple(f"`{z}` < 0" for z in (tr.solve.nonnegative if tr.solve
                                                            else ()))
                             for tr in hybrid.transitions)

    def __repr__(self) -> str:
        return (f"CompiledHybrid({self.hybrid.name!r} on {self.model.name!r}, modes="
                f"{list(self.mode_names)}, transitions={list(self.transition_names)})")

    def __reduce__(self):
        return (_restore, (self.model, self.hybrid, self.reset_key, self._reset_source))

    # ------------------------------------------------------------------ tables
    def _reset_address(self) -> int:
        if self._reset_mod is None:
            return 0
        if self._reset_fn is None:
            from . import _jit

            py = self._reset_mod.reset_c
            self._reset_fn = cache.guard_numba(lambda: _jit.reset_cfunc(py),
                                               self._reset_mod.__file__,
                                               f"reset kernel of {self.hybrid.name!r}", py)
        return self._reset_fn.address

    def tables(self, section: str | None = None) -> _run.Tables:
        """The mode tables the driver reads (:class:`codegen._run.Tables`)."""
        got = self._tables.get(section)
        if got is not None:
            return got
        cm, hy = self.model, self.hybrid
        ev_names = cm._all_events
        ne = len(ev_names)
        n_p = max(cm.n_params, 1)
        nm = len(hy.modes)
        index = {m.name: i for i, m in enumerate(hy.modes)}
        d_term = np.array(cm.spec["event_terminal"], dtype=np.int64).reshape(ne)
        d_dir = np.array(cm.spec["event_direction"], dtype=np.int64).reshape(ne)
        ev = np.zeros((nm, 3, ne), dtype=np.int64)
        ev[:, _abi.EV_TERMINAL] = d_term
        ev[:, _abi.EV_DIRECTION] = d_dir
        mode_p = np.full((nm, n_p), np.nan)
        modes = np.zeros((nm, _abi.N_MODE), dtype=np.int64)
        for i, m in enumerate(hy.modes):
            modes[i, _abi.M_FINAL] = int(bool(m.final))
            for name, v in m.params.items():
                mode_p[i, cm.param_index[name]] = float(v)
            for name, opts in m.events.items():
                k = ev_names.index(name)
                opts = dict(opts or {})
                bad = set(opts) - {"terminal", "direction"}
                if bad:
                    raise CodegenError(f"hybrid phase {hy.name!r}, mode {m.name!r}, event "
                                       f"{name!r}: unknown option(s) {sorted(bad)}; use "
                                       "terminal, direction")
                ev[i, _abi.EV_ACTIVE, k] = 1
                if "terminal" in opts:
                    ev[i, _abi.EV_TERMINAL, k] = int(bool(opts["terminal"]))
                if "direction" in opts:
                    if opts["direction"] not in (-1, 0, 1):
                        raise CodegenError(f"hybrid phase {hy.name!r}, mode {m.name!r}, event "
                                           f"{name!r}: `direction` must be -1, 0 or +1")
                    ev[i, _abi.EV_DIRECTION, k] = int(opts["direction"])
        trans = np.zeros((len(hy.transitions), _abi.N_TRANS), dtype=np.int64)
        for j, tr in enumerate(hy.transitions):
            s, k = index[tr.source], ev_names.index(tr.event)
            trans[j] = (s, k, index[tr.target],
                        j if (tr.reset or tr.solve is not None) else -1)
            ev[s, _abi.EV_ACTIVE, k] = 1  # a guard is active and terminal in its source
            ev[s, _abi.EV_TERMINAL, k] = 1
        sec = self._section_index(section)
        if sec >= 0 and not ev[:, _abi.EV_ACTIVE, sec].any():
            ev[:, _abi.EV_ACTIVE, sec] = 1  # a section no mode lists is watched in every mode
            ev[:, _abi.EV_TERMINAL, sec] = 0
        for k in cm._singular:  # a closed chain's singularity is watched in every mode
            ev[:, _abi.EV_ACTIVE, k] = 1
            ev[:, _abi.EV_TERMINAL, k] = 1
        tables = _run.Tables(ev_cfg=np.ascontiguousarray(ev), modes=modes, mode_p=mode_p,
                             trans=trans, mode0=index[hy.first_mode],
                             reset=self._reset_address(), reset_work=self._reset_work,
                             mode_names=self.mode_names, trans_names=self.transition_names)
        self._tables[section] = tables
        return tables

    def _section_index(self, section) -> int:
        if section is None:
            return -1
        if section not in self.model.event_names:
            raise CodegenError(f"section {section!r} is not an event of {self.model.name!r}; "
                               f"events: {', '.join(self.model.event_names) or '(none)'}")
        return self.model._all_events.index(section)

    # ------------------------------------------------------------------ messages and fields
    def _decoder(self, tables, section, strides):
        return _Decoder(self, tables, section, strides)

    # ------------------------------------------------------------------ runs
    def _common(self, t_eval, u, rtol, atol, method, max_steps, max_step, first_step):
        cm = self.model
        return cm._prepare(t_eval, u, False, rtol, atol, method, max_steps, max_step, first_step)

    def simulate(self, x0, t_eval, p=None, u=None, *, outputs=False, strides=0, section=None,
                 rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                 first_step=None, max_events=10_000, max_transitions=10_000,
                 zeno_dt=0.0, max_zeno=10):
        """One hybrid run from the initial mode, reporting on `t_eval`.

        Parameters
        ----------
        x0 : array_like, shape (n_states,)
        t_eval : array_like, shape (n_t,)
            Output times; the run ends at ``t_eval[-1]`` unless it ends before.
        p : array_like (n_params,) or dict, optional
            The parameters before any mode sets its own.
        u, outputs, rtol, atol, method, max_steps, max_step, first_step, max_events
            As in :meth:`CompiledModel.simulate`.
        strides : int
            End at the `strides`-th crossing of the section (0: run to the end).
        section : str, optional
            The section event (default: the hybrid phase's).
        max_transitions : int
            Transition records kept (more are counted).
        zeno_dt, max_zeno : float, int
            ``max_zeno`` transitions in a row, each within ``max(zeno_dt, 8 ulp)`` of
            the one before, end the run with status ZENO.

        Returns
        -------
        SimulationResult
            With ``mode`` per row, ``transitions``, ``t_sections``/``x_sections``.
        """
        cm = self.model
        section = self.section if section is None else section
        x0 = cm._vec(x0, cm.n_states, "x0", cm.state_names)
        pv = cm._p(p)
        (te, ut, uv, _t, _d, _a, rtol, atol, m, max_steps, h_max,
         h_first) = self._common(t_eval, u, rtol, atol, method, max_steps, max_step, first_step)
        strides = _strides(strides, section)
        tables = self.tables(section)
        want_y = bool(outputs) and cm.n_outputs > 0
        r = _run.execute(cm._kern_for(want_y, True), x0, pv, te, ut, uv, atol, rtol, m,
                         max_steps, h_max, h_first, tables, want_y=want_y,
                         n_outputs=cm.n_outputs, section=self._section_index(section),
                         strides=strides, max_events=max(int(max_events), 1),
                         max_transitions=max_transitions,
                         max_sections=max(strides, 1000), zeno_dt=zeno_dt, max_zeno=max_zeno)
        return cm._result(te, r, bool(outputs), max(int(max_events), 1),
                          hybrid=self._decoder(tables, section, strides))

    def prepare_run(self, t_eval, p=None, u=None, *, strides=0, section=None, dense=True,
                    outputs=False, rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000,
                    max_step=None, first_step=None, max_events=100, max_transitions=100,
                    zeno_dt=0.0, max_zeno=10):
        """A :class:`codegen._run.PreparedRun` of this hybrid phase (checks and buffers once).

        ``run.run_into(x0, p)`` then costs the compiled run and a few microseconds;
        ``dense=False`` skips the output grid (the final state is ``run.named["xf"]``, the
        section crossings ``run.named["slog"]``).
        """
        cm = self.model
        section = self.section if section is None else section
        pv = cm._p(p).copy()
        (te, ut, uv, _t, _d, _a, rtol, atol, m, max_steps, h_max,
         h_first) = self._common(t_eval, u, rtol, atol, method, max_steps, max_step, first_step)
        strides = _strides(strides, section)
        tables = self.tables(section)
        want_y = bool(outputs) and cm.n_outputs > 0 and dense
        named = _run.build_args(
            cm._kern_for(want_y, True).copy(), np.zeros(cm.n_states), pv, te.copy(), ut, uv,
            atol, rtol, m, max_steps, h_max, h_first, tables, want_y=want_y,
            n_outputs=cm.n_outputs, dense=dense, section=self._section_index(section),
            strides=strides, max_events=max_events, max_transitions=max_transitions,
            max_sections=max(strides, 1), zeno_dt=zeno_dt, max_zeno=max_zeno)
        return _run.PreparedRun(cm, named, hybrid=self._decoder(tables, section, strides))

    def strides(self, X0, P=None, *, n=1, section=None, t_max=None, u=None, rtol=1e-6,
                atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                first_step=None, max_events=16, zeno_dt=0.0, max_zeno=10) -> StridesResult:
        """B runs (on the CPUs' threads) to their `n`-th section crossing; no dense output.

        The primitive of return maps and gait sweeps: per run, the state and time
        of every crossing up to the `n`-th, the status and the final state, in
        preallocated arrays (no output grid, no per-run Python).

        Parameters
        ----------
        X0 : array_like, shape (B, n_states) or (n_states,)
        P : array_like, shape (B, n_params) or (n_params,), optional
        n : int
            Crossings to reach (a crossing exactly at the start does not count).
        section : str, optional
            Default: the hybrid phase's section.
        t_max : float, optional
            The longest a run lasts (default: the hybrid phase's ``t_max``).
        u, rtol, atol, method, max_steps, max_step, first_step
            As in :meth:`CompiledModel.simulate` (shared by every run).

        Returns
        -------
        StridesResult
        """
        return _strides_batch(self.model, self, X0, P, n=n, section=section,
                              t_max=self.hybrid.t_max if t_max is None else t_max, u=u,
                              rtol=rtol, atol=atol, method=method, max_steps=max_steps,
                              max_step=max_step, first_step=first_step, max_events=max_events,
                              zeno_dt=zeno_dt, max_zeno=max_zeno)


    def prepare_strides(self, B: int, *, n=1, section=None, t_max=None, rtol=1e-6, atol=1e-9,
                        method="dopri5", max_steps=1_000_000, outputs=False,
                        max_events=16) -> "PreparedStrides":
        """Repeated batches of `B` strides with every argument checked and allocated once.

        The thin form of :meth:`strides` for loops that call it again and again with the
        same batch size (Newton on a return map): ``prep.run(X, P)`` copies the rows into
        its own buffers and calls the compiled batch driver, no checks, no allocation.
        ``outputs=True`` instead evaluates the outputs at the rows (``prep.outputs(X, P)``,
        as :meth:`outputs_at`). See :class:`PreparedStrides`.
        """
        return PreparedStrides(self, int(B), n=n, section=section, t_max=t_max, rtol=rtol,
                               atol=atol, method=method, max_steps=max_steps,
                               outputs=outputs, max_events=max_events)

    def outputs_at(self, X, P=None) -> np.ndarray:
        """The model's outputs at states `X`, in the initial mode (its parameter values applied).

        What a run starting at each row would report at its first output time: per row its
        own parameters ``P``, then the initial mode's (e.g. ``stance = 0`` in flight). For
        quantities held on a Poincare section (the energy at an apex), batched and compiled:
        one call of the batch driver with a single output time, no integration.

        Parameters
        ----------
        X : array_like, shape (B, n_states) or (n_states,)
        P : array_like, shape (B, n_params) or (n_params,), optional

        Returns
        -------
        ndarray, shape (B, n_outputs)
            NaN in a row where the kernel failed (a singular mass matrix there).
        """
        cm = self.model
        X0, P = cm._batch_rows(X, P)
        if cm.n_outputs == 0:
            return np.zeros((X0.shape[0], 0))
        prep = self._outputs_prep
        if prep is None:
            te = np.zeros(1)
            (_te, ut, uv, _t, _d, _a, rtol, atol, m, max_steps, h_max,
             h_first) = self._common(np.array([0.0, 1.0]), None, 1e-6, 1e-9, "dopri5",
                                     1, None, None)
            prep = self._outputs_prep = (te, ut, uv, atol, rtol, m, h_max, h_first)
        te, ut, uv, atol, rtol, m, h_max, h_first = prep
        r = _run.execute(cm._kern_for(True, True), X0, P, te, ut, uv, atol, rtol, m, 1, h_max,
                         h_first, self.tables(None), want_y=True, n_outputs=cm.n_outputs,
                         dense=True, max_events=1, max_transitions=1, max_sections=1,
                         batch=True, threads=1)
        y = r["out_y"][:, 0, :]
        bad = r["info"][:, _abi.I_STATUS] != int(Status.SUCCESS)
        if bad.any():
            y[bad] = np.nan
        return y


class PreparedStrides:
    """B strides (or output evaluations) of one hybrid phase, buffers allocated once.

    Made by :meth:`CompiledHybrid.prepare_strides`. :meth:`run` returns views of its own
    buffers, overwritten by the next call: copy what must be kept.

    Attributes
    ----------
    B : int
    args : tuple
        The batch driver's arguments (:data:`codegen._abi.INTEGRATE_ARGS`, then the rows).
    x0, p : ndarray, shape (B, n_states), (B, n_params)
        The input buffers.
    info : ndarray, shape (B, N_INFO)
    """

    def __init__(self, hy, B, *, n, section, t_max, rtol, atol, method, max_steps, outputs,
                 max_events):
        cm = hy.model
        if B < 1:
            raise CodegenError(f"`B` must be at least 1, got {B}")
        self.hybrid, self.B, self.n = hy, B, int(n)
        self.section = hy.section if section is None else section
        if outputs:
            te = np.zeros(1)
            self.n = 1
            (_te, ut, uv, _t, _d, _a, rtol, atol, m, max_steps, h_max,
             h_first) = hy._common(np.array([0.0, 1.0]), None, 1e-6, 1e-9, "dopri5", 1, None,
                                   None)
            tables, sec = hy.tables(None), -1
        else:
            if self.section is None:
                raise CodegenError("give the section event (`section=`)")
            if self.n < 1:
                raise CodegenError(f"`n` must be at least 1 (the crossing to reach), got {n}")
            t_max = float(hy.hybrid.t_max if t_max is None else t_max)
            if not (math.isfinite(t_max) and t_max > 0):
                raise CodegenError(f"`t_max` must be a positive finite time, got {t_max!r}")
            te = np.array([0.0, t_max])
            (te, ut, uv, _t, _d, _a, rtol, atol, m, max_steps, h_max,
             h_first) = hy._common(te, None, rtol, atol, method, max_steps, None, None)
            tables, sec = hy.tables(self.section), hy._section_index(self.section)
        self.decoder = hy._decoder(tables, self.section, self.n)
        self.max_events = max(int(max_events), 1)
        named = _run.build_args(
            cm._kern_for(bool(outputs), True), np.zeros((B, cm.n_states)),
            np.zeros((B, max(cm.n_params, 1))), te, ut, uv, atol, rtol, m, max_steps, h_max,
            h_first, tables, want_y=bool(outputs) and cm.n_outputs > 0,
            n_outputs=cm.n_outputs, dense=bool(outputs), section=sec,
            strides=0 if outputs else self.n, max_events=self.max_events, max_transitions=1,
            max_sections=self.n, batch=True)
        self.named = named
        self.x0, self.p, self.info = named["x0"], named["p"], named["info"]
        self._slog = named["slog"]
        call = tuple(named.values())
        self.args = (*call, 0, B)
        self._fn = (integrators.READY.get("integrate_batch")
                    or integrators.entry("integrate_batch", self.args))
        # output evaluations cost next to nothing per row: never worth waking threads; nor
        # for strides below PARALLEL_ROWS (a few ms of work)
        self._threads = (1 if outputs or B < PARALLEL_ROWS
                         else min(_run.batch_threads(), B))
        self._call = call

    def _go(self, X, P):
        self.x0[:] = X
        if self.p.shape[1] == np.shape(P)[-1]:
            self.p[:] = P
        if self._threads <= 1:
            self._fn(*self.args)
            return
        # one range per thread, the last run in this thread: each range handed to a pool
        # thread costs a wake-up and a turn of the GIL, which under load is milliseconds
        edges = np.linspace(0, self.B, self._threads + 1).astype(np.int64)
        pool = _run._pool(self._threads - 1)
        futures = [pool.submit(self._fn, *self._call, int(a), int(b))
                   for a, b in zip(edges[:-2], edges[1:-1])]
        self._fn(*self._call, int(edges[-2]), int(edges[-1]))
        for f in futures:
            f.result()

    def run(self, X, P):
        """``(x (B, n_states), t (B,), status (B,))`` at the n-th crossing (views).

        `X` and `P` must have the shapes of :attr:`x0` and :attr:`p` (copied, not
        checked). ``x`` and ``t`` are NaN and ``status`` the run's status where the crossing
        was not reached (Status.STRIDES where it was); :meth:`message` explains a row.
        """
        self._slog.fill(np.nan)
        self._go(X, P)
        last = self._slog[:, self.n - 1]
        return last[:, 1:], last[:, 0], self.info[:, _abi.I_STATUS]

    def outputs(self, X, P):
        """The outputs at the rows (prepared with ``outputs=True``), shape (B, n_outputs)."""
        self._go(X, P)
        y = self.named["out_y"][:, 0, :]
        bad = self.info[:, _abi.I_STATUS] != int(Status.SUCCESS)
        if bad.any():
            y[bad] = np.nan
        return y

    def message(self, b: int) -> tuple:
        """``(status, message)`` of row `b` of the last :meth:`run`."""
        cm = self.hybrid.model
        n = self.named
        st, msg, _td, _xd = cm._decode(n["info"][b], n["finfo"][b], n["elog"][b],
                                       self.max_events, hybrid=self.decoder, warn=False)
        return int(st), msg


def _strides(strides, section) -> int:
    strides = int(strides)
    if strides < 0:
        raise CodegenError(f"`strides` must be >= 0, got {strides}")
    if strides and section is None:
        raise CodegenError("`strides` counts crossings of a section event: give `section` (or "
                           "a hybrid phase with a section)")
    return strides


def _strides_batch(cm, hy, X0, P, *, n, section, t_max, u, rtol, atol, method, max_steps,
                   max_step, first_step, max_events, zeno_dt, max_zeno) -> StridesResult:
    """:meth:`CompiledHybrid.strides` and :meth:`CompiledModel.strides` (``hy`` None: one mode)."""
    section = (hy.section if hy is not None else None) if section is None else section
    n = int(n)
    if n < 1:
        raise CodegenError(f"`n` must be at least 1 (the crossing to reach), got {n}")
    if section is None:
        raise CodegenError("give the section event (`section=`)")
    t_max = float(t_max)
    if not (math.isfinite(t_max) and t_max > 0):
        raise CodegenError(f"`t_max` must be a positive finite time, got {t_max!r}")
    X0, P = cm._batch_rows(X0, P)
    B = X0.shape[0]
    te = np.array([0.0, t_max])
    (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
     h_first) = cm._prepare(te, u, None if hy is None else False, rtol, atol, method, max_steps,
                            max_step, first_step)
    if hy is None:
        k = cm._all_events.index(section) if section in cm.event_names else -1
        if k < 0:
            raise CodegenError(f"section {section!r} is not an event of {cm.name!r}; events: "
                               f"{', '.join(cm.event_names) or '(none)'}")
        act = act.copy()
        act[k] = 1
        tables = _run.plain_tables(term, dirs, act, P.shape[1])
        sec = k
        decoder = None
    else:
        tables = hy.tables(section)
        sec = hy._section_index(section)
        decoder = hy._decoder(tables, section, n)
    r = _run.execute(cm._kern_for(False, True), X0, P, te, ut, uv, atol, rtol, m, max_steps,
                     h_max, h_first, tables, want_y=False, n_outputs=cm.n_outputs, dense=False,
                     section=sec, strides=n, max_events=max_events, max_transitions=1,
                     max_sections=n, zeno_dt=zeno_dt, max_zeno=max_zeno, batch=True)
    info, finfo, slog = r["info"], r["finfo"], r["slog"]
    if decoder is None:
        decoder = _Decoder(None, tables, section, n, model=cm)
    done = f"The run reached its {n}{_run._ordinal(n)} crossing of the section {section!r}."
    msgs = [done] * B
    status = info[:, _abi.I_STATUS]
    ok = status == _STRIDES
    if not ok.all():
        for b in np.flatnonzero(~ok):  # only the failures
            st, message, _td, _xd = cm._decode(info[b], finfo[b], r["elog"][b], max_events,
                                               hybrid=decoder, warn=False)
            info[b, _abi.I_STATUS] = st
            msgs[b] = message
        ok = status == _STRIDES
    # every array below is this call's own (fresh per call): views, no copies; a run that
    # did not reach its n-th crossing has NaN there (the section log starts as NaN)
    last = slog[:, n - 1]
    x = last[:, 1:]
    t = last[:, 0]
    if not ok.all():
        x[~ok] = np.nan
        t[~ok] = np.nan
    return StridesResult(
        x, t, status, tuple(msgs), slog[:, :, 0], slog[:, :, 1:], info[:, _abi.I_NSECTION],
        r["xf"], finfo[:, _abi.FI_T], info[:, _abi.I_MODE], info[:, _abi.I_NRHS],
        info[:, _abi.I_NSTEPS], info[:, _abi.I_NTRANS], cm.state_names)


class _Decoder:
    """Reads a hybrid run's logs into messages and result fields."""

    def __init__(self, hy, tables, section, strides, model=None):
        self.hy = hy
        self.model = model if hy is None else hy.model
        self.tables = tables
        self.section = section
        self.strides = strides

    def message(self, info, t_reached) -> str:
        cm = self.model
        return _run.status_message(
            info[_abi.I_STATUS], int(info[_abi.I_DETAIL]), int(info[_abi.I_DETAIL2]), t_reached,
            cm.state_names, self.tables, cm._all_events, section_name=self.section,
            strides=self.strides, n_sections=int(info[_abi.I_NSECTION]),
            reset_checks=() if self.hy is None else self.hy._checks)

    def run_fields(self, r) -> dict:
        cm = self.model
        info = r["info"]
        n = cm.n_states
        k = min(int(info[_abi.I_NSECTION]), r["slog"].shape[0])
        return {"mode_names": self.tables.mode_names,
                "transitions": _run.transitions(self.tables, cm._all_events, r["tlog"],
                                                info[_abi.I_NTRANS], n),
                "t_sections": r["slog"][:k, 0].copy(), "x_sections": r["slog"][:k, 1:].copy()}


def _restore(model, hybrid, key, source):
    """A pickled CompiledHybrid in another process: its reset module from its source."""
    if key is not None and source is not None:
        cache.load_source(key, source)
    return compile_hybrid(model, hybrid)
