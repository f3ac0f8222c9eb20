"""Argument checks of :class:`codegen.CompiledModel` (shapes, tables, events, tolerances).

Every check names the argument, what was found and what is expected; arrays
come back C-contiguous and writeable (numba types a read-only array
differently, so one would compile the integrators again for the same call).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .errors import CodegenError

__all__ = ["ArgumentChecks", "METHODS"]

#: Method name -> integer code of the compiled integrator.
METHODS = {"dopri5": 0, "rk45": 0, "RK45": 0, "rosenbrock23": 1, "ros23": 1, "radau5": 2,
           "radau": 2, "Radau": 2, "stiff": 2}


_EPS = float(np.finfo(float).eps)


def _writeable(a: np.ndarray) -> np.ndarray:
    """`a`, copied if it is read-only or unaligned: numba types such an array differently,
    so one would compile the integrators again (about 40 s) for the same call."""
    return a if a.flags.writeable and a.flags.aligned else a.copy()


def what_plural(what):
    return {"x0": "states", "x": "states", "atol": "states", "p": "parameters",
            "u": "inputs"}.get(what, "entries")


def _floats(v, what: str) -> np.ndarray:
    """``v`` as a contiguous float64 array, or a CodegenError naming the argument (a string,
    a dict or a ragged list is not numbers)."""
    try:
        return np.ascontiguousarray(v, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise CodegenError(f"`{what}` must be numbers (a float array or a list of floats); got "
                           f"{type(v).__name__} {str(v)[:40]!r} ({err})") from None


class ArgumentChecks:
    """The argument checks, for a class with the model's names and compiled SPEC."""

    # -- argument checks -------------------------------------------------------
    def _vec(self, v, n, what, names):
        a = _writeable(_floats(v, what))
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
            ut = _writeable(_floats(u[0], "u times"))
            uv = _writeable(_floats(u[1], "u values"))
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
        te = _writeable(_floats(t_eval, "t_eval"))
        if te.ndim != 1 or te.shape[0] < 1:
            raise CodegenError("`t_eval` must be a non-empty 1-dimensional array")
        # fast path: finite ends and positive differences imply every entry is finite
        n = te.shape[0]
        if n == 2:
            a, b = float(te[0]), float(te[1])
            if math.isfinite(a) and math.isfinite(b) and b > a:
                return te
        elif (n > 2 and math.isfinite(te[0]) and math.isfinite(te[-1])
                and (te[1:] > te[:-1]).all()):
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
        a = _floats(atol, "atol")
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

