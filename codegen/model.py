"""Compiled models: the Python face of the generated numba kernels.

A :class:`CompiledModel` integrates::

    M(x, p) xdot = F(x, u(t), p, t),    x(t0) = x0
    y = g(x, xdot, u, p, t)

with ``u(t)`` piecewise linear in a table ``(u_times, u_values)`` and events
``g_k(x, u, p, t) = 0`` compiled in. Parameters are a runtime vector: changing
or zeroing one never recompiles.

Examples
--------
>>> from tests.codegen.systems import rlc          # doctest: +SKIP
>>> model = compile_model(rlc())                    # doctest: +SKIP
>>> res = model.simulate([0.0, 0.0], np.linspace(0, 1e-3, 11), p=model.params(R=10.0))
>>> res.success                                     # doctest: +SKIP
True
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np

from . import _abi, _call, _lazyjit, _run, cache, integrators
from . import status as _status
from ._checks import METHODS, ArgumentChecks, _writeable
from .batch import PreparedBatch
from .errors import CodegenError
from .hybrid import _strides_batch
from .params import Defaults
from .results import BatchResult, SimulationResult, _message
from .status import Status

__all__ = ["CompiledModel", "SimulationResult", "BatchResult", "compile_model", "load_cached",
           "MESSAGES", "METHODS"]

#: Integrator status -> message (like scipy's ``ivp.MESSAGES``): the one table of
#: :mod:`codegen.status`.
MESSAGES = _status.MESSAGES

#: Status of a run stopped where a closed chain loses rank (a property of the model, not of
#: the integration method: retrying with another method meets it again).
STATUS_SINGULAR_CONFIGURATION = Status.SINGULAR_CONFIGURATION

_READY = integrators.READY  # entry point name -> compiled dispatcher (this process)



class CompiledModel(ArgumentChecks):
    """A derived system compiled to numba kernels and integrators.

    Built by :func:`compile_model`; pickles by its generated source, so it can
    be sent to worker processes (the other process writes the source into its
    own cache and loads it, without sympy).

    Attributes
    ----------
    state_names, param_names, input_names, output_names, event_names : tuple of str
    n_states, n_params, n_inputs, n_outputs : int
    path : pathlib.Path
        The generated module file.
    cache_hit : bool
        Whether the module came from the cache (no code generation).
    source : str
        The generated module text.
    """

    def __init__(self, module, key: str, cache_hit: bool, source: str):
        self._mod = module
        self.key = key
        self.cache_hit = cache_hit
        self.source = source
        spec = module.SPEC
        self.spec = spec
        self.name = spec["name"]
        self.state_names = tuple(spec["state_names"])
        self.param_names = tuple(spec["param_names"])
        self.input_names = tuple(spec["input_names"])
        self.output_names = tuple(spec["output_names"])
        # every compiled event function, the closed chains' singularity events last
        self._all_events = tuple(spec["event_names"])
        # the closed chains' singularity events (always on): index -> what loses rank there
        sing = spec.get("singularity_events", {})
        self._singular = {self._all_events.index(k): v for k, v in sing.items()
                          if k in self._all_events}
        #: the model's own events (the singularity events are reported by the status)
        self.event_names = tuple(n for n in self._all_events if n not in sing)
        self._guards = tuple(sing.values())  # loop k's description (guards in singularity order)
        self.n_states = len(self.state_names)
        self.n_params = len(self.param_names)
        self.n_inputs = len(self.input_names)
        self.n_outputs = len(self.output_names)
        self.state_index = {n: i for i, n in enumerate(self.state_names)}
        self.param_index = {n: i for i, n in enumerate(self.param_names)}
        self.path = Path(module.__file__)
        #: the parameters' defaults and their evaluation (codegen.params, shared with mechanisms)
        self._defaults = Defaults(self.param_names, self.spec["param_defaults"],
                                  self.spec["param_default_exprs"])
        self._c_rhs = None
        self._cfuncs = {}  # "rhs_c" / "outputs_c" / "events_c" -> numba cfunc
        self._clibs = []  # the C kernel libraries (ctypes), when the kernels are built in C
        #: "c" (built by the system C compiler) or "numba"; None until the kernels are needed
        self.backend = None
        self._event_defaults = {}  # events None (True) / False -> (terminal, direction, active)
        self._u_none = None  # the input table of u = None
        self._plain = {}  # the one-mode tables of the default event settings
        self._checked = {}  # the checked options of repeated calls (see _prepare)
        self._no_events = None  # the `active` array of events=False
        # C addresses of the kernels by codegen._abi's K_* slots (0: not compiled yet)
        self._kern = np.zeros(_abi.N_KERN, dtype=np.int64)
        self._kern[_abi.K_AUTONOMOUS] = int(bool(spec["autonomous"]))
        #: the analytic Jacobian the implicit methods use by default (None: finite differences)
        self.jacobian = None

    # -- pickling ------------------------------------------------------------
    def __reduce__(self):
        d = self.jacobian
        extra = ((d.key, d.source),) if d is not None else ()
        return (_restore, (self.key, self.source) + extra)

    def __repr__(self) -> str:
        return (f"CompiledModel({self.name!r}, states={list(self.state_names)}, "
                f"params={list(self.param_names)}, inputs={list(self.input_names)}, "
                f"n_outputs={self.n_outputs}, events={list(self.event_names)}, "
                f"factorisation={self.spec['factorisation']})")

    @property
    def kernels(self):
        """The generated module (``rhs``, ``outputs``, ``events``, C wrappers, ``SPEC``; numba)."""
        return _lazyjit.materialize(self._mod)

    # -- kernel addresses ------------------------------------------------------
    def _cfunc(self, name):
        """The C kernel ``name`` (``rhs_c``, ``outputs_c``, ``events_c``), compiled on first use."""
        cf = self._cfuncs.get(name)
        if cf is None:
            from . import _jit

            py = getattr(_lazyjit.materialize(self._mod), name)
            cf = cache.guard_numba(lambda: _jit.kernel_cfunc(py), self.path,
                                   f"kernel `{name}` of {self.name!r}", py)
            self._cfuncs[name] = cf
        return cf

    def warm(self) -> None:
        """Compile (or load from the cache) every kernel of the model now, not on first use."""
        self._kern_for(True, True)

    def _kern_for(self, outputs: bool, events: bool) -> np.ndarray:
        """The kernel address vector with rhs, and outputs/events when they are needed.

        With a C compiler (:func:`codegen._ckernels.backend`), the three kernels are one
        library built from the module's ``C_SOURCE``; otherwise numba cfuncs, each
        compiled on first use.
        """
        k = self._kern
        if k[0] == 0:
            from . import _ckernels

            self.backend = _ckernels.backend()
            if self.backend == "c":
                lib, (k[0], k[2]) = _ckernels.load_kernels(self._mod.C_SOURCES["rhs"],
                                                           f"model {self.name!r}")
                self._clibs.append(lib)
            else:
                k[0] = self._cfunc("rhs_c").address
        if self.backend == "c":
            if outputs and k[1] == 0:
                lib, (k[1],) = _ckernels_load(self._mod.C_SOURCES["outputs"],
                                              f"model {self.name!r}", ("outputs",))
                self._clibs.append(lib)
            return k
        if outputs and k[1] == 0:
            k[1] = self._cfunc("outputs_c").address
        if events and k[2] == 0:
            k[2] = self._cfunc("events_c").address
        return k

    def _with_jac(self, kern, jacobian):
        """`kern` with the ``K_JAC`` slot filled from `jacobian` (None: :attr:`jacobian`;
        False: finite differences; or a :class:`codegen.derivatives.CompiledDerivatives`)."""
        d = self.jacobian if jacobian is None else jacobian
        if d is None or d is False:
            return kern
        if d is True or not hasattr(d, "address") or d.model.key != self.key:
            raise CodegenError("`jacobian` must be None, False or this model's compiled "
                               "derivatives (codegen.derivatives.compile_derivatives)")
        kern = kern.copy()
        kern[_abi.K_JAC] = d.address("jac")
        return kern

    # -- parameters ------------------------------------------------------------
    def default_params(self) -> np.ndarray:
        """Default parameter vector, shape (n_params,), derived defaults evaluated."""
        return self.params()

    def params(self, **overrides) -> np.ndarray:
        """A parameter vector from the defaults and ``overrides``.

        Derived defaults (e.g. ``J1 = m1*l1**2/12``) are recomputed from the
        overridden values unless they are given themselves.

        Raises
        ------
        CodegenError
            On an unknown parameter name (the message lists the valid ones), a
            non-finite value, or a parameter without default left unset.
        """
        unknown = [k for k in overrides if k not in self.param_index]
        if unknown:
            raise CodegenError(
                f"unknown parameter{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(f'`{k}`' for k in unknown)} for model {self.name!r}; valid "
                f"parameters: {', '.join(self.param_names) or '(none)'}")
        given = {}
        for k, v in overrides.items():
            try:
                fv = float(v)
            except (TypeError, ValueError) as err:
                raise CodegenError(f"parameter `{k}` must be a number; got {v!r}") from err
            if not math.isfinite(fv):
                raise CodegenError(f"parameter `{k}` must be finite; got {fv!r}")
            given[k] = fv
        values = self._defaults.evaluate(given)  # codegen.params: the one evaluation
        missing = [self.param_names[i] for i, v in enumerate(values) if v is None]
        if missing:
            raise CodegenError(
                f"parameter{'s' if len(missing) > 1 else ''} {', '.join(f'`{m}`' for m in missing)} "
                f"of model {self.name!r} ha{'ve' if len(missing) > 1 else 's'} no default; pass "
                f"{'them' if len(missing) > 1 else 'it'}: model.params({missing[0]}=...)")
        return np.array(values, dtype=np.float64)

    # -- kernels ---------------------------------------------------------------
    def rhs(self, t, x, p=None, u=None) -> np.ndarray:
        """``xdot`` at ``(t, x)``; ``x`` shape (n_states,) or (k, n_states).

        Raises
        ------
        CodegenError
            If ``M`` is singular there (naming the state whose pivot failed).
        """
        pv = self._p(p)
        X = np.asarray(x, dtype=np.float64)
        single = X.ndim == 1
        X2 = np.ascontiguousarray(np.atleast_2d(X))
        if X2.ndim != 2 or X2.shape[1] != self.n_states:
            raise CodegenError(
                f"`x` has {X2.shape[-1]} entries; the model has {self.n_states} states "
                f"({', '.join(self.state_names)})")
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.float64), X2.shape[:1]))
        ut, uv = self._u_table(u)
        out = np.empty_like(X2)
        status = np.zeros(X2.shape[0], dtype=np.int64)
        args = (self._kern_for(False, False), T, X2, ut, uv, pv, out, status)
        (_READY.get("rhs_many") or integrators.entry("rhs_many", args))(*args)
        self._raise_kernel(status, T)
        return out[0] if single else out

    def outputs(self, t, x, p=None, u=None) -> np.ndarray:
        """Outputs ``y`` at ``(t, x)``; ``x`` shape (n_states,) or (k, n_states)."""
        pv = self._p(p)
        X = np.asarray(x, dtype=np.float64)
        single = X.ndim == 1
        X2 = np.ascontiguousarray(np.atleast_2d(X))
        if X2.shape[1] != self.n_states:
            raise CodegenError(
                f"`x` has {X2.shape[-1]} entries; the model has {self.n_states} states "
                f"({', '.join(self.state_names)})")
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.float64), X2.shape[:1]))
        ut, uv = self._u_table(u)
        out = np.empty((X2.shape[0], max(self.n_outputs, 1)))
        status = np.zeros(X2.shape[0], dtype=np.int64)
        if self.n_outputs == 0:
            return out[0, :0] if single else out[:, :0]
        args = (self._kern_for(True, False), T, X2, ut, uv, pv, out, status)
        (_READY.get("outputs_many") or integrators.entry("outputs_many", args))(*args)
        self._raise_kernel(status, T)
        return out[0] if single else out

    def _raise_kernel(self, status, T):
        bad = np.nonzero(status)[0]
        if bad.size:
            r = int(bad[0])
            i = int(status[r]) - 1
            stop = self._singular_stop(Status.SINGULAR_MASS_MATRIX, None, float(T[r]), i)
            raise CodegenError(stop[1] if stop else _message(Status.SINGULAR_MASS_MATRIX, i,
                                                             self.state_names, float(T[r])))

    # -- simulation ------------------------------------------------------------
    def _prepare(self, t_eval, u, events, rtol, atol, method, max_steps, max_step, first_step):
        te = self._t_eval(t_eval)
        key = None
        if u is None and (events is None or events is False) and type(rtol) is float \
                and type(atol) is float and type(method) is str:
            # the options of a repeated call, checked once (they are plain values: hashable)
            key = (events is None, rtol, atol, method, max_steps, max_step, first_step)
            hit = self._checked.get(key)
            if hit is not None:
                return (te, *hit)
        ut, uv = self._u_table(u)
        term, dirs, act = self._events(events)
        rtol, atol = self._tols(rtol, atol)
        m = self._method(method)
        max_steps = int(max_steps)
        if max_steps < 1:
            raise CodegenError(f"`max_steps` must be >= 1; got {max_steps}")
        h_max = np.inf if max_step is None else float(max_step)
        if not h_max > 0:
            raise CodegenError(f"`max_step` must be positive; got {max_step}")
        h_first = 0.0 if first_step is None else float(first_step)
        rest = (ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max, h_first)
        if key is not None:
            if len(self._checked) > 64:
                self._checked.clear()
            self._checked[key] = rest  # the integrators only read these arrays
        return (te, *rest)

    def simulate(self, x0, t_eval, p=None, u=None, *, events=None, outputs=False, rtol=1e-6,
                 atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                 first_step=None, max_events=10_000, jacobian=None) -> SimulationResult:
        """Integrate from ``t_eval[0]`` to ``t_eval[-1]``, reporting at ``t_eval``.

        Parameters
        ----------
        x0 : array_like, shape (n_states,)
        t_eval : array_like, shape (n_t,)
            Strictly increasing; ``t_eval[0]`` is the initial time.
        p : array_like, shape (n_params,), or dict, optional
            Parameter vector (default :meth:`default_params`); a dict is passed
            to :meth:`params`.
        u : optional
            Inputs: None (zero), a vector or dict (constant), or a piecewise-linear
            table ``(times (m,), values (m, n_inputs))``, held constant outside.
        events : dict or False, optional
            None: every compiled event with its compile-time settings. A dict
            ``{name: {"terminal": bool, "direction": -1|0|1}}`` tracks only the
            named events. False: no events.
        outputs : bool
            Also compute the outputs at ``t_eval``.
        rtol, atol : float, and float or array_like (n_states,)
        method : {"dopri5", "rosenbrock23"}
        max_steps : int
            Cap on accepted steps.
        max_step, first_step : float, optional
        max_events : int
            Event records kept (more are counted, not stored).
        jacobian : CompiledDerivatives or False, optional
            The analytic Jacobian of the implicit methods (``radau5``, ``rosenbrock23``;
            :func:`codegen.derivatives.compile_derivatives` with ``jac``). None: this
            model's :attr:`jacobian` (None unless set); False: finite differences.

        Returns
        -------
        SimulationResult
        """
        key = None
        if u is None and (events is None or events is False):
            key = (events, outputs, rtol, atol, method, max_steps, max_step, first_step,
                   max_events, jacobian)
            try:  # this thread's plan of these options (see codegen._call): the last one
                local = self._local  # used (one comparison), else by its options' hash
                last = local.last
                plan = last[1] if last[0] == key else None
                if plan is None:
                    plan = local.plans[key]
                    local.last = (key, plan)
            except (AttributeError, KeyError):  # not kept yet (kept if its options are plain)
                plan, key = None, (key if _call.hashable(key) else None)
            except (TypeError, ValueError):  # an option that is not a plain value (an array
                plan = key = None  # atol, ...): not kept
            if plan is not None and (jacobian is not None or plan.jac is self.jacobian):
                return plan.call(x0, t_eval, p)
        scratch = self._scratch()
        plans = self._local.__dict__.setdefault("plans", {})
        x0 = _call.check_state(self, x0)
        pv = _call.check_params(self, p)
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        want_y = bool(outputs) and self.n_outputs > 0
        n_events = max(int(max_events), 1)
        jac = self.jacobian if jacobian is None else jacobian
        named = _run.build_args(
            self._with_jac(self._kern_for(want_y, act is not self._no_events
                                          and bool(act.any())), jac), x0, pv,
            te, ut, uv, atol, rtol, m, max_steps, h_max, h_first,
            self._tables(term, dirs, act, pv.shape[0]), want_y=want_y,
            n_outputs=self.n_outputs, max_events=n_events, max_transitions=1,
            max_sections=1, scratch=scratch)
        plan = _call.CallPlan(self, named, bool(outputs), want_y, n_events, self.jacobian)
        if key is not None:
            if len(plans) > 64:
                plans.clear()
            plans[key] = plan
            self._local.last = (key, plan)
        return plan.call(x0, te, pv)

    def _scratch(self) -> dict:
        """This thread's reusable buffers of one-run calls (see codegen._run.build_args)."""
        return _run.thread_scratch(self, "_local")

    def _tables(self, term, dirs, act, n_p):
        """The one-mode tables of a plain run (kept for the default event settings)."""
        got = self._plain.get(id(act))
        if got is not None and got[0] is act and got[1].mode_p.shape[1] == n_p:
            return got[1]
        tables = _run.plain_tables(term, dirs, act, n_p)
        if any(act is v[2] for v in self._event_defaults.values()):
            self._plain[id(act)] = (act, tables)
        return tables

    def _singular_stop(self, status, last_event, t_reached, detail=0):
        """``(-6, message)`` when a closed chain's singularity ended the run, else None.

        Either its event (the scaled loop determinant crossed zero between two steps) or
        its guard in the kernels (the determinant came within GUARD_TOL of zero, which
        a kernel reports as ``1 + n_states + k``).
        """
        sc = Status.SINGULAR_CONFIGURATION
        if status == Status.SINGULAR_MASS_MATRIX and detail >= self.n_states and self._guards:
            k = detail - self.n_states
            if 0 <= k < len(self._guards):
                return sc, (f"{MESSAGES[sc]}: {self._guards[k]} lost rank at t = "
                            f"{t_reached:.9g} (its determinant reached zero): the mechanism "
                            "reached a singular configuration, such as a four-bar folding "
                            "flat, where the model does not determine its motion; the run "
                            "stops there")
        if status != Status.EVENT or not self._singular or last_event is None:
            return None
        k = int(last_event)
        if k not in self._singular:
            return None
        return sc, (f"{MESSAGES[sc]}: {self._singular[k]} lost rank at t = {t_reached:.9g} (its "
                    "determinant crossed zero): the mechanism reached a singular configuration, "
                    "such as a four-bar folding flat, where the model does not determine its "
                    "motion; the run stops there")

    def _last_event(self, elog, nev, max_events):
        return None if nev < 1 or nev > max_events else int(elog[nev - 1, 1])

    def _decode(self, info, finfo, elog, max_events, hybrid=None, warn=True, iv=None):
        """``(status, message, t_events, x_events)`` of one run's info and event log."""
        if iv is None:
            iv = info.tolist()
        status, detail, nev = iv[_abi.I_STATUS], iv[_abi.I_DETAIL], iv[_abi.I_NEVENTS]
        t_reached = float(finfo[_abi.FI_T])
        if warn and nev > max_events:
            warnings.warn(f"{nev} events occurred; only the first {max_events} are "
                          "recorded (raise `max_events`)", stacklevel=4)
        td, xd = _run.event_dicts(self.event_names, self._all_events, self._singular, elog, nev,
                                  max_events, self.n_states)
        if status != 0:
            stop = self._singular_stop(status, self._last_event(elog, nev, max_events),
                                       t_reached, detail)
            if stop is not None:
                return int(stop[0]), stop[1], td, xd
        if hybrid is not None:
            message = hybrid.message(info, t_reached)
        else:
            message = _message(status, detail, self.state_names, t_reached)
        return status, message, td, xd

    def _result(self, te, r, outputs, max_events, hybrid=None):
        info, finfo = r["info"], r["finfo"]
        iv = info.tolist()
        status, message, td, xd = self._decode(info, finfo, r["elog"], max_events,
                                               hybrid=hybrid, iv=iv)
        nout = iv[_abi.I_NOUT]
        out_x, out_y = r["out_x"], r["out_y"] if outputs else None
        # out_x and out_y are this call's own buffers: keep them whole when they are full
        full = nout == out_x.shape[0]
        extra = {}
        if hybrid is not None:
            extra = hybrid.run_fields(r)
        return SimulationResult(
            te[:nout].copy(), out_x if full else out_x[:nout].copy(),
            None if out_y is None else (out_y if full else out_y[:nout].copy()), status,
            message, td, xd, iv[_abi.I_NRHS], iv[_abi.I_NSTEPS], iv[_abi.I_NREJECT],
            iv[_abi.I_NJAC], float(finfo[_abi.FI_T]), self.state_names,
            self.output_names if out_y is not None else (), iv[_abi.I_DETAIL],
            r["out_m"][:nout].copy(), x_final=r["xf"].copy(), final_mode=iv[_abi.I_MODE],
            **extra)

    def simulate_batch(self, x0, t_eval, p=None, u=None, *, events=None, outputs=False,
                       rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000,
                       max_step=None, first_step=None, max_events=1000,
                       jacobian=None) -> BatchResult:
        """B simulations in parallel (threads over a compiled loop), one per row of ``p`` and ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (n_states,) or (B, n_states)
        p : array_like, shape (n_params,) or (B, n_params)
            At least one of ``x0`` and ``p`` fixes B; the other is broadcast.
        t_eval, u, events, outputs, rtol, atol, method, max_steps, max_step, first_step, jacobian
            As in :meth:`simulate` (shared by every run).
        max_events : int
            Event records kept per run.

        Returns
        -------
        BatchResult
            A failing run (singular M, blow-up, step limit) has its status; the
            other runs are unaffected.
        """
        X0, P = self._batch_rows(x0, p)
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        max_events = max(int(max_events), 1)
        want_y = bool(outputs) and self.n_outputs > 0
        r = _run.execute(self._with_jac(self._kern_for(want_y, act is not self._no_events
                                                       and bool(act.any())), jacobian),
                         X0, P, te, ut, uv, atol, rtol, m, max_steps, h_max, h_first,
                         self._tables(term, dirs, act, P.shape[1]), want_y=want_y,
                         n_outputs=self.n_outputs, max_events=max_events, max_transitions=1,
                         max_sections=1, batch=True, nan_fill=False)
        return self._batch_result(te, r, bool(outputs), max_events)

    def _batch_result(self, te, r, outputs, max_events, hybrid=None):
        """The :class:`BatchResult` of a batch's filled arrays; rows of ``x`` (and ``y``) past
        a run's last output are set to NaN here (the driver leaves them as allocated)."""
        info, finfo, elog = r["info"], r["finfo"], r["elog"]
        out_x, out_y = r["out_x"], r["out_y"]
        rows = out_x.shape[1]
        tds, xds, msgs = [], [], []
        # a plain run that succeeded without events needs no decoding: the success message
        # and the (shared, read-only) empty event arrays, as CallPlan gives a single run
        e_t, e_x = np.empty(0), np.empty((0, self.n_states))
        e_t.flags.writeable = e_x.flags.writeable = False
        empty_t = {name: e_t for name in self.event_names}
        empty_x = {name: e_x for name in self.event_names}
        success = _status.message(0)  # what _decode says of status 0
        i_st, i_nev, i_nout = _abi.I_STATUS, _abi.I_NEVENTS, _abi.I_NOUT
        for b, iv in enumerate(info.tolist()):
            if hybrid is None and iv[i_st] == 0 and iv[i_nev] == 0:
                tds.append(empty_t.copy())
                xds.append(empty_x.copy())
                msgs.append(success)
            else:
                status, message, td, xd = self._decode(info[b], finfo[b], elog[b], max_events,
                                                       hybrid=hybrid, iv=iv)
                info[b, i_st] = status
                tds.append(td)
                xds.append(xd)
                msgs.append(message)
            k = iv[i_nout]
            if k < rows:
                out_x[b, k:] = np.nan
                if outputs:
                    out_y[b, k:] = np.nan
        return BatchResult(
            t=te.copy(), x=out_x, y=out_y if outputs else None,
            status=info[:, _abi.I_STATUS].copy(), status_detail=info[:, _abi.I_DETAIL].copy(),
            n_out=info[:, _abi.I_NOUT].copy(), n_rhs=info[:, _abi.I_NRHS].copy(),
            n_steps=info[:, _abi.I_NSTEPS].copy(), n_rejected=info[:, _abi.I_NREJECT].copy(),
            n_jac=info[:, _abi.I_NJAC].copy(), t_reached=finfo[:, _abi.FI_T].copy(),
            t_events=tds, x_events=xds, messages=tuple(msgs), state_names=self.state_names,
            output_names=self.output_names if outputs else (), mode=r["out_m"],
            x_final=r["xf"], final_mode=info[:, _abi.I_MODE].copy(),
            n_transitions=info[:, _abi.I_NTRANS].copy())

    def prepare_run(self, t_eval, p=None, u=None, *, events=None, outputs=False, rtol=1e-6,
                    atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                    first_step=None, max_events=100, jacobian=None):
        """A :class:`codegen._run.PreparedRun`: repeated runs with checks and buffers made once.

        Arguments as in :meth:`simulate` (without ``x0``); ``run.run_into(x0, p)``
        then costs the integrator and a few microseconds.
        """
        pv = self._p(p).copy()
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        want_y = bool(outputs) and self.n_outputs > 0
        named = _run.build_args(
            self._with_jac(self._kern_for(want_y, act is not self._no_events
                                          and bool(act.any())), jacobian).copy(),
            np.zeros(self.n_states), pv, te.copy(), ut, uv, atol, rtol, m, max_steps, h_max,
            h_first, self._tables(term, dirs, act, pv.shape[0]), want_y=want_y,
            n_outputs=self.n_outputs, max_events=max_events, max_transitions=1,
            max_sections=1)
        return _run.PreparedRun(self, named)

    def prepare_batch(self, t_eval, *, rows, u=None, events=None, outputs=False, dense=True,
                      rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000,
                      max_step=None, first_step=None, max_events=1000):
        """A :class:`codegen.batch.PreparedBatch`: batches of up to `rows` runs, buffers made once.

        Arguments as in :meth:`simulate_batch` (without ``x0`` and ``p``). ``dense=False``
        writes no states on ``t_eval`` (only the final state, the logs and the counters).
        """
        rows = int(rows)
        if rows < 1:
            raise CodegenError(f"`rows` must be at least 1, got {rows}")
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        want_y = bool(outputs) and self.n_outputs > 0 and bool(dense)
        max_events = max(int(max_events), 1)
        n_p = max(self.n_params, 1)
        named = _run.build_args(
            self._kern_for(want_y, act is not self._no_events and bool(act.any())),
            np.zeros((rows, self.n_states)), np.zeros((rows, n_p)), te, ut, uv, atol, rtol, m,
            max_steps, h_max, h_first, self._tables(term, dirs, act, n_p), want_y=want_y,
            n_outputs=self.n_outputs, dense=bool(dense), max_events=max_events,
            max_transitions=1, max_sections=1, batch=True)
        return PreparedBatch(self, named, rows, bool(dense), want_y, max_events)

    def _batch_rows(self, x0, p):
        """``(X0 (B, n_states), P (B, n_p))``: checked, broadcast, C-contiguous, writeable."""
        X0 = np.asarray(x0, dtype=np.float64)
        P = self.default_params() if p is None else np.asarray(p, dtype=np.float64)
        if X0.ndim == 1:
            X0 = X0[None, :]
        if P.ndim == 1:
            P = P[None, :]
        if X0.ndim != 2 or X0.shape[1] != self.n_states:
            raise CodegenError(
                f"`x0` has shape {np.shape(x0)}; expected (B, {self.n_states}) for the states "
                f"({', '.join(self.state_names)})")
        if P.ndim != 2 or P.shape[1] != self.n_params:
            raise CodegenError(
                f"`p` has shape {np.shape(p)}; expected (B, {self.n_params}) for the parameters "
                f"({', '.join(self.param_names)})")
        B = max(X0.shape[0], P.shape[0])
        if X0.shape[0] not in (1, B) or P.shape[0] not in (1, B):
            raise CodegenError(
                f"`x0` has {X0.shape[0]} rows and `p` has {P.shape[0]}; give both B rows or "
                "one of them a single row")
        X0 = _writeable(np.ascontiguousarray(np.broadcast_to(X0, (B, self.n_states))))
        if self.n_params == 0:
            P = np.zeros((B, 1))
        P = _writeable(np.ascontiguousarray(np.broadcast_to(P, (B, P.shape[1]))))
        return X0, P

    def strides(self, X0, P=None, section=None, n=1, *, hybrid=None, t_max=10.0, u=None,
                rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                first_step=None, zeno_dt=0.0, max_zeno=10):
        """B runs (on the CPUs' threads) to their `n`-th crossing of `section`; no dense output.

        Parameters
        ----------
        X0 : array_like, shape (B, n_states) or (n_states,)
        P : array_like, shape (B, n_params) or (n_params,), optional
        section : str
            The section event (a crossing exactly at the start time does not count).
        n : int
        hybrid : CompiledHybrid, optional
            Run its modes (default: this model as one mode, its events as compiled).
        t_max : float
            The longest a run lasts (default 10 s; a hybrid's own t_max when given).
        u, rtol, atol, method, max_steps, max_step, first_step
            As in :meth:`simulate`.

        Returns
        -------
        StridesResult
        """
        if hybrid is not None:
            return hybrid.strides(X0, P, n=n, section=section, t_max=t_max, u=u, rtol=rtol,
                                  atol=atol, method=method, max_steps=max_steps,
                                  max_step=max_step, first_step=first_step, zeno_dt=zeno_dt,
                                  max_zeno=max_zeno)
        return _strides_batch(self, None, X0, P, n=n, section=section, t_max=t_max, u=u,
                              rtol=rtol, atol=atol, method=method, max_steps=max_steps,
                              max_step=max_step, first_step=first_step, max_events=16,
                              zeno_dt=zeno_dt, max_zeno=max_zeno)

    def kernel_addresses(self) -> dict:
        """The C function addresses of the model's kernels (compiled on first use).

        Returns
        -------
        dict
            ``{"rhs", "outputs", "events"} -> int``, each a C function
            ``int f(double t, const double *x, const double *u, const double *p, double *out)``
            returning 0, or 1 + i when the mass-matrix pivot of state i is singular;
            ``"kern"``: the int64 array the integrators take (:mod:`codegen._abi`).
            Valid while this process runs (see docs/calling.md).
        """
        k = self._kern_for(True, True)
        return {"rhs": int(k[_abi.K_RHS]), "outputs": int(k[_abi.K_OUTPUTS]),
                "events": int(k[_abi.K_EVENTS]), "kern": k.copy()}

    # -- C ABI -----------------------------------------------------------------
    @property
    def c_rhs(self):
        """numba cfunc ``void rhs(double t, const double *x, const double *p, double *xdot)``.

        Inputs are held at zero; ``.address`` is the function pointer. A
        singular mass matrix leaves NaN in ``xdot``.
        """
        if self._c_rhs is None:
            from . import _jit

            py = _lazyjit.materialize(self._mod).rhs_void_c
            self._c_rhs = cache.guard_numba(lambda: _jit.c_rhs_callback(py), self.path,
                                            f"kernel `rhs_void_c` of {self.name!r}", py)
        return self._c_rhs

    @property
    def c_rhs_u(self):
        """numba cfunc ``int rhs_u(double t, const double *x, const double *u,
        const double *p, double *xdot)``, returning 0 or 1 + the singular state's index."""
        return self._cfunc("rhs_c")


def _ckernels_load(source, what, functions):
    from . import _ckernels

    return _ckernels.load_kernels(source, what, functions)


def _restore(key, source, jacobian=None):
    mod = cache.load_source(key, source)
    cm = CompiledModel(mod, key, True, source)
    if jacobian is not None:
        from .derivatives import _restore as restore_derivatives  # only models with Jacobians

        cm.jacobian = restore_derivatives(cm, *jacobian)
    return cm


def load_cached(key: str) -> CompiledModel | None:
    """The compiled model with cache key ``key`` from the kernel cache, or None.

    Nothing is derived or generated and sympy is not imported: the generated
    module is read from the cache (checksum verified) and imported. The key is
    :attr:`CompiledModel.key` (:func:`codegen.generate.model_key` of the system
    and events).

    Raises
    ------
    CodegenError
        If ``key`` is not a 64-digit lowercase hex string.
    """
    if not isinstance(key, str) or not re.fullmatch(r"[0-9a-f]{64}", key):
        raise CodegenError(f"`key` must be a 64-digit hex model key (CompiledModel.key); "
                           f"got {key!r}")
    got = cache.load_existing(key)
    if got is None:
        return None
    return CompiledModel(got[0], key, True, got[1])


def _finite(v) -> bool:
    try:
        return not isinstance(v, (bool, str)) and math.isfinite(float(v))
    except (TypeError, ValueError, OverflowError):
        return False


def compile_model(system, events=None) -> CompiledModel:
    """Compile a derived system (or load it from the kernel cache).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    events : dict or list of EventSpec, optional
        Event functions ``name -> expression`` (str or sympy, in the state,
        input, parameter, output and rate names and ``t``), or
        ``name -> EventSpec``/dict with ``terminal`` and ``direction`` defaults.

    Returns
    -------
    CompiledModel

    Raises
    ------
    CodegenError
        If the system cannot be compiled (shapes, unknown symbols, events).
    """
    from .generate import generate_module, model_key, normalize_events

    bad = {k: v for k, v in system.param_defaults.items() if v is not None and not _finite(v)}
    if bad:  # checked as numbers before any code is generated (inf would not import)
        k, v = next(iter(bad.items()))
        raise CodegenError(f"parameter `{k}` of {system.name!r} has the default {v!r}; defaults "
                           "must be finite real numbers")
    evs = normalize_events(system, events)
    key = model_key(system, evs)
    mod, hit, body = cache.load_module(key, lambda: generate_module(system, evs, key))
    return CompiledModel(mod, key, hit, body)
