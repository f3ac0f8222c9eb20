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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cache, integrators
from ._spec import dependency_order
from .errors import CodegenError

__all__ = ["CompiledModel", "SimulationResult", "BatchResult", "compile_model", "load_cached",
           "MESSAGES", "METHODS"]

#: Integrator status -> message (like scipy's ``ivp.MESSAGES``).
MESSAGES = {
    0: "The solver successfully reached the end of `t_eval`.",
    1: "A termination event occurred.",
    -1: "Singular mass matrix",
    -2: "Step size collapsed: the required step is below 10 ulp of t.",
    -3: "Too many steps: `max_steps` reached.",
    -4: "Non-finite state or derivative",
    -6: "Singular configuration",
}

#: Status of a run stopped where a closed chain loses rank (a property of the model, not of
#: the integration method: retrying with another method meets it again).
STATUS_SINGULAR_CONFIGURATION = -6

#: Method name -> integer code of the compiled integrator.
METHODS = {"dopri5": 0, "rk45": 0, "RK45": 0, "rosenbrock23": 1, "ros23": 1, "radau5": 2,
           "radau": 2, "Radau": 2, "stiff": 2}

_READY = integrators.READY  # entry point name -> compiled dispatcher (this process)

_N_INFO = 8
_EPS = float(np.finfo(float).eps)


def _message(status, detail, state_names, t_reached):
    base = MESSAGES.get(int(status), f"unknown status {status}")
    if status == -1:
        name = state_names[detail] if 0 <= detail < len(state_names) else f"#{detail}"
        return (f"{base}: the pivot of the row of state `{name}` (index {detail}) is below "
                f"1e-12 times the largest diagonal entry at t = {t_reached:.9g}; a parameter "
                "that zeroes that row's inertia (mass, inductance, ...) makes M singular, and "
                "so do inertias more than 12 orders of magnitude apart (an extreme value)")
    if status == -4:
        name = state_names[detail] if 0 <= detail < len(state_names) else f"#{detail}"
        msg = f"{base} (state `{name}`) near t = {t_reached:.9g}."
        if t_reached == 0.0:  # at the start: the initial state itself
            msg += (" The right-hand side is not finite at the initial state: check x0 (a "
                    "closed chain needs an assembled, consistent state, not zeros; give one "
                    "with --x0 or an initial state of the model).")
        return msg
    if status in (-2, -3):
        return f"{base} Reached t = {t_reached:.9g}."
    return base


def _writeable(a: np.ndarray) -> np.ndarray:
    """`a`, copied if it is read-only: numba types a read-only array differently, so one
    would compile the integrators again (about 40 s) for the same call."""
    return a if a.flags.writeable else a.copy()


@dataclass(frozen=True, repr=False)
class SimulationResult:
    """One simulation.

    Attributes
    ----------
    t : ndarray, shape (n_out,)
        The ``t_eval`` points reached (all of them on success).
    x : ndarray, shape (n_out, n_states)
    y : ndarray, shape (n_out, n_outputs) or None
        Outputs, when asked for.
    status : int
        See :data:`MESSAGES`; 0 success, 1 terminal event, negative: failure.
    message : str
    t_events : dict of str -> ndarray
        Event times per event name.
    x_events : dict of str -> ndarray, shape (k, n_states)
    n_rhs, n_steps, n_rejected, n_jac : int
        RHS evaluations, accepted steps, rejected steps, Jacobians.
    t_reached : float
        Where the integration stopped.
    state_names, output_names : tuple of str
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None
    status: int
    message: str
    t_events: dict
    x_events: dict
    n_rhs: int
    n_steps: int
    n_rejected: int
    n_jac: int
    t_reached: float
    state_names: tuple = ()
    output_names: tuple = ()
    status_detail: int = 0

    @property
    def success(self) -> bool:
        """True when the run reached the end of ``t_eval`` or a terminal event."""
        return self.status >= 0

    def __repr__(self) -> str:
        ev = {k: len(v) for k, v in self.t_events.items()}
        return (f"SimulationResult(status={self.status}, message={self.message!r}, "
                f"n_out={len(self.t)}, t_reached={self.t_reached:.6g}, n_rhs={self.n_rhs}, "
                f"n_steps={self.n_steps}, events={ev})")


@dataclass(frozen=True, repr=False)
class BatchResult:
    """B simulations on one ``t_eval`` grid.

    Rows of a failed run beyond ``n_out[b]`` are NaN padding; use
    :meth:`run` for run ``b`` with the padding cut off.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    x : ndarray, shape (B, n_t, n_states)
    y : ndarray, shape (B, n_t, n_outputs) or None
    status : ndarray of int, shape (B,)
    n_out : ndarray of int, shape (B,)
    n_rhs, n_steps, n_rejected : ndarray of int, shape (B,)
    t_events : list of dict of str -> ndarray
        Per run, event times per event name.
    x_events : list of dict of str -> ndarray
    messages : tuple of str
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None
    status: np.ndarray
    status_detail: np.ndarray
    n_out: np.ndarray
    n_rhs: np.ndarray
    n_steps: np.ndarray
    n_rejected: np.ndarray
    n_jac: np.ndarray
    t_reached: np.ndarray
    t_events: list
    x_events: list
    messages: tuple
    state_names: tuple = ()
    output_names: tuple = ()

    @property
    def success(self) -> np.ndarray:
        """Per run, whether it succeeded (status >= 0)."""
        return self.status >= 0

    def run(self, b: int) -> SimulationResult:
        """Run ``b`` as a :class:`SimulationResult`."""
        k = int(self.n_out[b])
        return SimulationResult(
            t=self.t[:k], x=self.x[b, :k], y=None if self.y is None else self.y[b, :k],
            status=int(self.status[b]), message=self.messages[b],
            t_events=self.t_events[b], x_events=self.x_events[b], n_rhs=int(self.n_rhs[b]),
            n_steps=int(self.n_steps[b]), n_rejected=int(self.n_rejected[b]),
            n_jac=int(self.n_jac[b]), t_reached=float(self.t_reached[b]),
            state_names=self.state_names, output_names=self.output_names,
            status_detail=int(self.status_detail[b]))

    def __len__(self) -> int:
        return self.x.shape[0]

    def __repr__(self) -> str:
        ok = int(np.sum(self.status >= 0))
        return (f"BatchResult(B={len(self)}, n_t={len(self.t)}, succeeded={ok}, "
                f"failed={len(self) - ok}, n_rhs_total={int(np.sum(self.n_rhs))})")


class CompiledModel:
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
        self._derived_order = self._order_derived()
        self._derived_code = {}  # name -> compiled code object of its default expression
        self._c_rhs = None
        self._cfuncs = {}  # "rhs_c" / "outputs_c" / "events_c" -> numba cfunc
        self._clibs = []  # the C kernel libraries (ctypes), when the kernels are built in C
        #: "c" (built by the system C compiler) or "numba"; None until the kernels are needed
        self.backend = None
        self._event_defaults = {}  # events None (True) / False -> (terminal, direction, active)
        self._u_none = None  # the input table of u = None
        self._no_events = None  # the `active` array of events=False
        # [rhs, outputs, events, autonomous]: C addresses of the kernels (0: not compiled yet)
        self._kern = np.zeros(4, dtype=np.int64)
        self._kern[3] = int(bool(spec["autonomous"]))

    # -- pickling ------------------------------------------------------------
    def __reduce__(self):
        return (_restore, (self.key, self.source))

    def __repr__(self) -> str:
        return (f"CompiledModel({self.name!r}, states={list(self.state_names)}, "
                f"params={list(self.param_names)}, inputs={list(self.input_names)}, "
                f"n_outputs={self.n_outputs}, events={list(self.event_names)}, "
                f"factorisation={self.spec['factorisation']})")

    @property
    def kernels(self):
        """The generated module (``rhs``, ``outputs``, ``events``, their C wrappers, ``SPEC``)."""
        return self._mod

    # -- kernel addresses ------------------------------------------------------
    def _cfunc(self, name):
        """The C kernel ``name`` (``rhs_c``, ``outputs_c``, ``events_c``), compiled on first use."""
        cf = self._cfuncs.get(name)
        if cf is None:
            from . import _jit

            py = getattr(self._mod, name)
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

    # -- parameters ------------------------------------------------------------
    def _order_derived(self):
        exprs = self.spec["param_default_exprs"]
        names = self.param_names
        return dependency_order({name: [names[d] for d in exprs[name]["deps"]] for name in exprs})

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
        values = list(self.spec["param_defaults"])
        for k, v in overrides.items():
            try:
                fv = float(v)
            except (TypeError, ValueError) as err:
                raise CodegenError(f"parameter `{k}` must be a number; got {v!r}") from err
            if not math.isfinite(fv):
                raise CodegenError(f"parameter `{k}` must be finite; got {fv!r}")
            values[self.param_index[k]] = fv
        exprs = self.spec["param_default_exprs"]
        for name in self._derived_order:
            if name in overrides:
                continue
            ns = {f"ps_{i}": v for i, v in enumerate(values)}
            missing = [self.param_names[d] for d in exprs[name]["deps"] if values[d] is None]
            if missing:
                raise CodegenError(
                    f"cannot compute the default of `{name}`: {', '.join(missing)} has no value; "
                    f"pass it, e.g. model.params({missing[0]}=...)")
            ns["math"] = math
            code = self._derived_code.get(name)
            if code is None:
                code = compile(exprs[name]["code"], f"<default of {name}>", "eval")
                self._derived_code[name] = code
            values[self.param_index[name]] = float(eval(code, ns))  # noqa: S307
        missing = [self.param_names[i] for i, v in enumerate(values) if v is None]
        if missing:
            raise CodegenError(
                f"parameter{'s' if len(missing) > 1 else ''} {', '.join(f'`{m}`' for m in missing)} "
                f"of model {self.name!r} ha{'ve' if len(missing) > 1 else 's'} no default; pass "
                f"{'them' if len(missing) > 1 else 'it'}: model.params({missing[0]}=...)")
        return np.array(values, dtype=np.float64)

    # -- argument checks -------------------------------------------------------
    def _vec(self, v, n, what, names):
        a = _writeable(np.ascontiguousarray(v, dtype=np.float64))
        if a.ndim != 1 or a.shape[0] != n:
            got = f"{a.shape[0]} entries" if a.ndim == 1 else f"shape {a.shape}"
            raise CodegenError(
                f"`{what}` has {got}; the model has {n} {what_plural(what)} "
                f"({', '.join(names)})")
        return a

    def _p(self, p):
        if p is None:
            return self.default_params()
        if isinstance(p, dict):
            return self.params(**p)
        a = self._vec(p, self.n_params, "p", self.param_names)
        if self.n_params == 0:
            a = np.zeros(1)
        return a

    def _u_table(self, u, t0=0.0):
        """``u`` as (times, values): None (zeros), a vector (constant), or a (times, values) pair."""
        nu = self.n_inputs
        if u is None:
            if self._u_none is None:  # shared between calls (read only by the integrators)
                self._u_none = (np.zeros(1), np.zeros((1, nu)))
            return self._u_none
        if isinstance(u, tuple) and len(u) == 2:
            ut = _writeable(np.ascontiguousarray(u[0], dtype=np.float64))
            uv = _writeable(np.ascontiguousarray(u[1], dtype=np.float64))
            if uv.ndim == 1 and nu == 1:
                uv = uv[:, None].copy()
            if ut.ndim != 1 or ut.shape[0] < 1:
                raise CodegenError("`u` times must be a non-empty 1-d array")
            if uv.shape != (ut.shape[0], nu):
                raise CodegenError(
                    f"`u` values have shape {uv.shape}; expected ({ut.shape[0]}, {nu}) for "
                    f"{ut.shape[0]} times and the inputs ({', '.join(self.input_names)})")
            if np.any(np.diff(ut) < 0):
                raise CodegenError("`u` times must be non-decreasing")
            if not (np.all(np.isfinite(ut)) and np.all(np.isfinite(uv))):
                raise CodegenError("`u` table contains non-finite values")
            return ut, uv
        if isinstance(u, dict):
            unknown = [k for k in u if k not in self.input_names]
            if unknown:
                raise CodegenError(
                    f"unknown input {', '.join(f'`{k}`' for k in unknown)}; inputs: "
                    f"{', '.join(self.input_names) or '(none)'}")
            row = np.array([float(u.get(k, 0.0)) for k in self.input_names])
            return np.zeros(1), row[None, :].copy()
        row = self._vec(u, nu, "u", self.input_names)
        return np.zeros(1), row[None, :].copy()

    def _events(self, events):
        if events is None or events is False:
            # the compile-time settings, all on or all off: read-only arrays made once
            got = self._event_defaults.get(events is None)
            if got is not None:
                return got
        ne = len(self._all_events)
        term = np.array(self.spec["event_terminal"], dtype=np.int64).reshape(ne)
        dirs = np.array(self.spec["event_direction"], dtype=np.int64).reshape(ne)
        act = np.ones(ne, dtype=np.int64)
        if events is False:
            act[:] = 0
        elif events:
            if not isinstance(events, dict):
                raise CodegenError(
                    "`events` must be a dict {name: {'terminal': bool, 'direction': -1|0|1, "
                    "'active': bool}}, or False to switch all events off")
            act[:] = 0
            for name, opts in events.items():
                if name not in self._all_events:
                    raise CodegenError(
                        f"unknown event `{name}`; events compiled into {self.name!r}: "
                        f"{', '.join(self.event_names) or '(none)'}; events are given at "
                        "compile time: compile_model(system, events={...})")
                k = self._all_events.index(name)
                opts = {} if opts is True or opts is None else dict(opts)
                bad = set(opts) - {"terminal", "direction", "active"}
                if bad:
                    raise CodegenError(
                        f"event `{name}`: unknown option(s) {sorted(bad)}; use terminal, "
                        "direction, active")
                if "terminal" in opts:
                    term[k] = int(bool(opts["terminal"]))
                if "direction" in opts:
                    if opts["direction"] not in (-1, 0, 1):
                        raise CodegenError(
                            f"event `{name}`: `direction` is {opts['direction']!r}; use -1, 0, +1")
                    dirs[k] = int(opts["direction"])
                act[k] = int(bool(opts.get("active", True)))
        named = set(events) if isinstance(events, dict) else set()
        for k in self._singular:  # a closed chain's singularity is watched unless named off
            if self._all_events[k] not in named:
                act[k] = 1
                term[k] = 1
        out = (np.ascontiguousarray(term), np.ascontiguousarray(dirs), np.ascontiguousarray(act))
        if events is None or events is False:
            # shared between calls: the integrators only read them (and must get writeable
            # arrays: numba types a read-only array differently, which would compile again)
            self._event_defaults[events is None] = out
            if events is False and not out[2].any():  # nothing to watch: no events kernel
                self._no_events = out[2]
        return out

    def _t_eval(self, t_eval):
        te = _writeable(np.ascontiguousarray(t_eval, dtype=np.float64))
        if te.ndim != 1 or te.shape[0] < 1:
            raise CodegenError("`t_eval` must be a non-empty 1-dimensional array")
        # fast path: finite ends and positive differences imply every entry is finite
        if (te.shape[0] > 1 and math.isfinite(te[0]) and math.isfinite(te[-1])
                and np.diff(te).min() > 0):
            return te
        if not np.all(np.isfinite(te)):
            raise CodegenError("`t_eval` contains non-finite values")
        if te.shape[0] > 1 and np.any(np.diff(te) <= 0):
            i = int(np.argmax(np.diff(te) <= 0))
            raise CodegenError(
                f"`t_eval` must be strictly increasing; t_eval[{i}] = {te[i]} >= "
                f"t_eval[{i + 1}] = {te[i + 1]}")
        return te

    def _tols(self, rtol, atol):
        rtol = float(rtol)
        if not (rtol > 0 and math.isfinite(rtol)):
            raise CodegenError(f"`rtol` must be positive; got {rtol}")
        if rtol < 100 * _EPS:
            warnings.warn(f"`rtol` = {rtol} is below 100 eps; using 100 eps", stacklevel=3)
            rtol = 100 * _EPS
        if isinstance(atol, float) and atol >= 0:
            return rtol, np.full(self.n_states, atol)
        a = np.asarray(atol, dtype=np.float64)
        if a.ndim == 0:
            a = np.full(self.n_states, float(a))
        a = self._vec(a, self.n_states, "atol", self.state_names)
        if np.any(a < 0):
            raise CodegenError("`atol` must be non-negative")
        return rtol, a

    def _method(self, method):
        m = METHODS.get(method) if isinstance(method, str) else None
        if m is None:
            raise CodegenError(
                f"unknown `method` {method!r}; use 'dopri5' (explicit, non-stiff), 'radau5' "
                "(implicit, order 5, stiff) or 'rosenbrock23' (implicit, order 2, stiff)")
        return m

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
            stop = self._singular_stop(-1, None, 0, 0, float(T[r]), i)
            raise CodegenError(stop[1] if stop else _message(-1, i, self.state_names, float(T[r])))

    # -- simulation ------------------------------------------------------------
    def _prepare(self, t_eval, u, events, rtol, atol, method, max_steps, max_step, first_step):
        te = self._t_eval(t_eval)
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
        return te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max, h_first

    def simulate(self, x0, t_eval, p=None, u=None, *, events=None, outputs=False, rtol=1e-6,
                 atol=1e-9, method="dopri5", max_steps=1_000_000, max_step=None,
                 first_step=None, max_events=10_000) -> SimulationResult:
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

        Returns
        -------
        SimulationResult
        """
        x0 = self._vec(x0, self.n_states, "x0", self.state_names)
        pv = self._p(p)
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        n_t = te.shape[0]
        n = self.n_states
        out_x = np.empty((n_t, n))
        out_y = np.empty((n_t, self.n_outputs if outputs else 0))
        max_events = max(int(max_events), 1)
        ev_t = np.empty(max_events)
        ev_k = np.empty(max_events, dtype=np.int64)
        ev_x = np.empty((max_events, n))
        info = np.zeros(_N_INFO, dtype=np.int64)
        finfo = np.zeros(2)
        want_y = bool(outputs) and self.n_outputs > 0
        args = (self._kern_for(want_y, act is not self._no_events and bool(act.any())), x0, pv,
                te, ut, uv, rtol, atol, h_max,
                h_first, max_steps, m, term, dirs, act, want_y, out_x, out_y, ev_t, ev_k, ev_x,
                info, finfo)
        (_READY.get("integrate") or integrators.entry("integrate", args))(*args)
        return self._result(te, out_x, out_y if outputs else None, ev_t, ev_k, ev_x, info,
                            finfo, max_events)

    def _event_dicts(self, ev_t, ev_k, ev_x, n_events, max_events):
        k = min(int(n_events), max_events)
        if n_events > max_events:
            warnings.warn(f"{n_events} events occurred; only the first {max_events} are "
                          "recorded (raise `max_events`)", stacklevel=4)
        if k == 0:  # the common case: no event, no masks
            n = ev_x.shape[1]
            return ({name: np.empty(0) for name in self.event_names},
                    {name: np.empty((0, n)) for name in self.event_names})
        td, xd = {}, {}
        for j, name in enumerate(self._all_events):
            if j in self._singular:
                continue  # reported by the status, not as an event of the model
            sel = ev_k[:k] == j
            td[name] = ev_t[:k][sel].copy()
            xd[name] = ev_x[:k][sel].copy()
        return td, xd

    def _singular_stop(self, status, ev_k, nev, max_events, t_reached, detail=0):
        """``(-6, message)`` when a closed chain's singularity ended the run, else None.

        Either its event (the scaled loop determinant crossed zero between two steps) or
        its guard in the kernels (the determinant came within GUARD_TOL of zero, which
        a kernel reports as ``1 + n_states + k``).
        """
        if status == -1 and detail >= self.n_states and self._guards:
            k = detail - self.n_states
            if 0 <= k < len(self._guards):
                return -6, (f"{MESSAGES[-6]}: {self._guards[k]} lost rank at t = "
                            f"{t_reached:.9g} (its determinant reached zero): the mechanism "
                            "reached a singular configuration, such as a four-bar folding "
                            "flat, where the model does not determine its motion; the run "
                            "stops there")
        if status != 1 or not self._singular or nev < 1 or nev > max_events:
            return None
        k = int(ev_k[nev - 1])
        if k not in self._singular:
            return None
        return -6, (f"{MESSAGES[-6]}: {self._singular[k]} lost rank at t = {t_reached:.9g} (its "
                    "determinant crossed zero): the mechanism reached a singular configuration, "
                    "such as a four-bar folding flat, where the model does not determine its "
                    "motion; the run stops there")

    def _result(self, te, out_x, out_y, ev_t, ev_k, ev_x, info, finfo, max_events):
        status, detail, nrhs, nsteps, nout, nev, nrej, njac = info[:8].tolist()
        td, xd = self._event_dicts(ev_t, ev_k, ev_x, nev, max_events)
        stop = self._singular_stop(status, ev_k, nev, max_events, float(finfo[0]), detail)
        message = (_message(status, detail, self.state_names, float(finfo[0])) if stop is None
                   else stop[1])
        if stop is not None:
            status = stop[0]
        # out_x and out_y are this call's own buffers: keep them whole when they are full
        full = nout == out_x.shape[0]
        return SimulationResult(
            t=te[:nout].copy(), x=out_x if full else out_x[:nout].copy(),
            y=None if out_y is None else (out_y if full else out_y[:nout].copy()), status=status,
            message=message,
            t_events=td, x_events=xd, n_rhs=nrhs, n_steps=nsteps, n_rejected=nrej, n_jac=njac,
            t_reached=float(finfo[0]), state_names=self.state_names,
            output_names=self.output_names if out_y is not None else (), status_detail=detail)

    def simulate_batch(self, x0, t_eval, p=None, u=None, *, events=None, outputs=False,
                       rtol=1e-6, atol=1e-9, method="dopri5", max_steps=1_000_000,
                       max_step=None, first_step=None, max_events=1000) -> BatchResult:
        """B simulations in parallel (numba ``prange``), one per row of ``p`` and ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (n_states,) or (B, n_states)
        p : array_like, shape (n_params,) or (B, n_params)
            At least one of ``x0`` and ``p`` fixes B; the other is broadcast.
        t_eval, u, events, outputs, rtol, atol, method, max_steps, max_step, first_step
            As in :meth:`simulate` (shared by every run).
        max_events : int
            Event records kept per run.

        Returns
        -------
        BatchResult
            A failing run (singular M, blow-up, step limit) has its status; the
            other runs are unaffected.
        """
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
        (te, ut, uv, term, dirs, act, rtol, atol, m, max_steps, h_max,
         h_first) = self._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                                  first_step)
        n_t, n = te.shape[0], self.n_states
        out_x = np.full((B, n_t, n), np.nan)
        out_y = np.full((B, n_t, self.n_outputs if outputs else 0), np.nan)
        max_events = max(int(max_events), 1)
        ev_t = np.empty((B, max_events))
        ev_k = np.empty((B, max_events), dtype=np.int64)
        ev_x = np.empty((B, max_events, n))
        info = np.zeros((B, _N_INFO), dtype=np.int64)
        finfo = np.zeros((B, 2))
        want_y = bool(outputs) and self.n_outputs > 0
        args = (self._kern_for(want_y, act is not self._no_events and bool(act.any())), X0, P,
                te, ut, uv, rtol, atol, h_max,
                h_first, max_steps, m, term, dirs, act, want_y, out_x, out_y, ev_t, ev_k, ev_x,
                info, finfo)
        (_READY.get("integrate_batch") or integrators.entry("integrate_batch", args))(*args)
        tds, xds, msgs = [], [], []
        for b in range(B):
            td, xd = self._event_dicts(ev_t[b], ev_k[b], ev_x[b], info[b, 5], max_events)
            tds.append(td)
            xds.append(xd)
            stop = self._singular_stop(int(info[b, 0]), ev_k[b], int(info[b, 5]), max_events,
                                       float(finfo[b, 0]), int(info[b, 1]))
            if stop is not None:
                info[b, 0] = stop[0]
                msgs.append(stop[1])
            else:
                msgs.append(_message(int(info[b, 0]), int(info[b, 1]), self.state_names,
                                     float(finfo[b, 0])))
            k = int(info[b, 4])
            out_x[b, k:] = np.nan
            if outputs:
                out_y[b, k:] = np.nan
        return BatchResult(
            t=te.copy(), x=out_x, y=out_y if outputs else None, status=info[:, 0].copy(),
            status_detail=info[:, 1].copy(), n_out=info[:, 4].copy(), n_rhs=info[:, 2].copy(),
            n_steps=info[:, 3].copy(), n_rejected=info[:, 6].copy(), n_jac=info[:, 7].copy(),
            t_reached=finfo[:, 0].copy(), t_events=tds, x_events=xds, messages=tuple(msgs),
            state_names=self.state_names,
            output_names=self.output_names if outputs else ())

    # -- C ABI -----------------------------------------------------------------
    @property
    def c_rhs(self):
        """numba cfunc ``void rhs(double t, const double *x, const double *p, double *xdot)``.

        Inputs are held at zero; ``.address`` is the function pointer. A
        singular mass matrix leaves NaN in ``xdot``.
        """
        if self._c_rhs is None:
            from . import _jit

            py = self._mod.rhs_void_c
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


def what_plural(what):
    return {"x0": "states", "x": "states", "atol": "states", "p": "parameters",
            "u": "inputs"}.get(what, "entries")


def _restore(key, source):
    mod = cache.load_source(key, source)
    return CompiledModel(mod, key, True, source)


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

    evs = normalize_events(system, events)
    key = model_key(system, evs)
    mod, hit, body = cache.load_module(key, lambda: generate_module(system, evs, key))
    return CompiledModel(mod, key, hit, body)
