"""Running any model: load it, compile it once, form its parameters and initial state, simulate.

A :class:`Model` wraps a :class:`bondgraph.model.ModelSpec` (built-in, a model
file, or a Python builder) with its derived equations and compiled kernels,
both cached on disk::

    model = load_model("linkage-leg")                  # or "fourbar.toml", "my.py:build"
    run = model.simulate("stance", params=3, zero=["m4"])
    run.t, run.x, run.column("th1"), run.status, run.message

The path of one parameter, from a file to the kernel (every model, every command)::

    ParameterSet.values            (a parameter file or named set)
      + Phase.params               (the phase's own choice, e.g. swing: k_knee = 0)
      + ParameterSet.phase_values  (per-set values for that phase, e.g. stance k_knee)
      + zeroed elements            (--zero m2: m2 = 0)
      + overrides                  (--set m2=0.7)
      -> ModelSpec.check_values    (bounds and relations, one set of checks)
      -> CompiledModel.params      (the runtime vector p; nothing recompiles)

A cached model loads without sympy: the model's source key (its name or file
content, and the source of the packages that build it) maps to its kernel's key
in ``<cache>/index/`` (:mod:`bondleg.model_index`: checksummed, checked against
the kernel's own key and names, rebuilt when it does not match), and the kernel
module is imported directly. A Python builder has no index entry: it runs on
every load, and its kernels are found by the content of its equations
(:func:`codegen.generate.model_key`), so nothing it imports can go stale.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib.util
import json
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

import codegen
from bondgraph.errors import ModelError
from bondgraph.model import Hybrid, ModelSpec, ParameterSet, Phase, PhaseSequence
from codegen import EventSpec
from codegen.interrupt import call
from codegen.status import Status, should_retry

from . import model_index
from . import runs as _runs
from .announce import compile_notice, delayed_notice
from .derivs import DerivativesMixin
from .models import resolve_spec
from .notebook import model_html, model_latex
from .runs import MAX_OUTPUT_VALUES, Run, _join, _replace, grid

__all__ = ["Model", "Run", "load_model", "MAX_OUTPUT_VALUES", "package_digest", "grid"]

_DEFAULT_RTOL, _DEFAULT_ATOL = 1e-6, 1e-9
_PACKAGES = ("bondgraph", "codegen", "mechanisms", "leg_models", "bondleg", "reduction")
_DIGEST: dict = {}


def package_digest() -> str:
    """A hash of the source of the packages that build and compile models (once per process)."""
    if "d" not in _DIGEST:
        h = hashlib.sha256()
        for pkg in _PACKAGES:
            spec = importlib.util.find_spec(pkg)
            if spec is None or not spec.submodule_search_locations:
                continue
            root = Path(next(iter(spec.submodule_search_locations)))
            for path in sorted(root.rglob("*")):
                if path.suffix in (".py", ".json", ".toml") and "__pycache__" not in path.parts:
                    h.update(str(path.relative_to(root.parent)).encode())
                    h.update(path.read_bytes())
        _DIGEST["d"] = h.hexdigest()
    return _DIGEST["d"]


class Model(DerivativesMixin):
    """A model ready to run: its spec, equations and compiled kernels (each made once, cached).

    Derivatives (:class:`bondleg.derivs.DerivativesMixin`): :meth:`derivatives`,
    :meth:`linearize`, :meth:`sensitivities`, :meth:`fit`.

    Parameters
    ----------
    spec : ModelSpec
    """

    def __init__(self, spec: ModelSpec, compiled=None):
        self.spec = spec
        self.name = spec.name
        self._system = None
        self._compiled = compiled  # a CompiledModel already loaded (e.g. sent to a worker)
        self._pset_cache: dict = {}
        self._prepared: dict = {}

    def __repr__(self) -> str:
        return (f"Model({self.name!r}, source={self.spec.source!r}, phases={list(self.spec.phases)}, "
                f"parameter sets={list(self.spec.parameter_sets)})")

    # ------------------------------------------------------------------ keys
    def source_key(self) -> str:
        """What identifies the model's equations and kernels without building them."""
        s = self.spec
        payload = {
            "name": s.name, "source": s.source, "key": s.key, "packages": package_digest(),
            "build": _callable_id(s.build), "description": s.description,
            "events": {k: [e.expr, bool(e.terminal), int(e.direction)] for k, e in s.events.items()},
            "outputs": dict(s.outputs),
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()

    def _index_path(self) -> Path:
        from codegen.cache import cache_dir

        return cache_dir() / "index" / f"model_{self.source_key()[:32]}.json"

    # ------------------------------------------------------------------ equations and kernels
    def graph(self):
        """The model's bond graph (built afresh)."""
        return self._checked_graph(self.spec.build())

    def _checked_graph(self, g):
        from bondgraph import BondGraph

        if not isinstance(g, BondGraph):
            raise ModelError(f"model {self.name!r} is given as equations ({type(g).__name__}), "
                             "not as a bond graph: there is no graph to draw or reduce")
        return g

    def system(self):
        """The derived equations, with the model's named outputs added (cached on disk)."""
        if self._system is None:
            with delayed_notice(f"deriving the equations of model {self.name!r} (first use; "
                                "cached afterwards)"):
                if self.spec.rebuilt and not self.spec.key:
                    self._system = self._derive()  # nothing identifies it but its equations
                else:
                    self._system = codegen.get_or_derive(f"model:{self.source_key()}",
                                                         self._derive)
        return self._system

    def _derive(self):
        from bondgraph import DerivedSystem, derive

        made = self.spec.build()
        # the graph just built (derive() only freezes it: building it again cost as much)
        graph = None if isinstance(made, DerivedSystem) else self._checked_graph(made)
        system = made if graph is None else derive(graph)
        if self.spec.transform is not None:
            system = self.spec.transform(system)
        system = with_outputs(system, self.spec.outputs, self.name)
        from .energy import with_energy

        return with_energy(system, graph, self.spec)

    def event_specs(self):
        return [EventSpec(k, e.expr, e.terminal, e.direction) for k, e in self.spec.events.items()]

    def compiled(self):
        """The compiled model (kernels and integrators), from the cache when it is there."""
        if self._compiled is not None:
            return self._compiled
        if self.spec.rebuilt:  # a Python builder: found by the content of its equations only
            system = self.system()
            with compile_notice(self.name, system):
                self._compiled = codegen.compile_model(system, events=self.event_specs())
            return self._compiled
        idx = self._index_path()
        cm = model_index.read(idx, self.source_key(), self.name)
        if cm is not None:
            self._compiled = cm
            return cm
        system = self.system()
        with compile_notice(self.name, system):
            cm = codegen.compile_model(system, events=self.event_specs())
        model_index.write(idx, self.source_key(), cm, self.name)
        self._compiled = cm
        return cm

    # ------------------------------------------------------------------ parameters and states
    def parameter_set(self, ref=None):
        """A parameter set by name, number or file (cached per reference)."""
        if isinstance(ref, ParameterSet):
            return ref
        key = str(ref)
        hit = self._pset_cache.get(key)
        if hit is not None and hit[1] == _file_signature(hit[0].source):
            return hit[0]
        if hit is not None and self.spec.load_parameter_set is not None:
            pset = self.spec.load_parameter_set(hit[0].source)  # the file changed: read it again
        else:
            pset = self.spec.parameter_set(ref)
        self._pset_cache[key] = (pset, _file_signature(pset.source))
        return pset

    def values(self, phase=None, params=None, *, zero=(), overrides=None) -> dict:
        """The checked parameter values of a run (see the module docstring for the order)."""
        spec = self.spec
        ph = spec.phase(phase)
        if isinstance(ph, PhaseSequence):
            raise ModelError(f"{ph.name!r} is a phase sequence; ask for the values of one of its "
                             f"phases: {', '.join(ph.phases)}")
        pset = self.parameter_set(params)
        cm = self.compiled()
        values = {}
        where = f"parameter set {pset.name!r}" + (f" ({pset.source})" if pset.source != "built-in" else "")
        for src, vals in ((where, pset.values), (f"phase {ph.name!r}", getattr(ph, "params", {})),
                          (f"{where} for phase {ph.name!r}", pset.phase_values.get(ph.name, {}))):
            unknown = [k for k in vals if k not in cm.param_index]
            if unknown:
                raise ModelError(f"model {self.name!r}: {src} sets unknown parameter(s) "
                                 f"{', '.join(f'`{k}`' for k in unknown)}")
            values.update({k: float(v) for k, v in vals.items()})
        zero = _names(zero)
        for z in zero:
            if z not in spec.removable:
                avail = ", ".join(spec.removable) or "(none: this model declares no removable elements)"
                raise ModelError(f"model {self.name!r}: `zero` names {z!r}, which is not a removable "
                                 f"element; removable: {avail}")
            for pn in spec.removable[z]:
                values[pn] = 0.0
        unused = set(cm.spec.get("unused_params", ()))
        for k, v in (overrides or {}).items():
            if k not in cm.param_index:
                close = difflib.get_close_matches(k, cm.param_names, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise ModelError(f"model {self.name!r}: unknown parameter `{k}`{hint}; parameters: "
                                 f"{', '.join(cm.param_names)}")
            if k in unused:
                raise ModelError(
                    f"model {self.name!r}: parameter `{k}` does not enter the equations (nothing "
                    f"uses it, e.g. a length the others determine); setting it changes nothing")
            try:
                values[k] = float(v)
            except (TypeError, ValueError) as err:
                raise ModelError(f"parameter `{k}`: {v!r} is not a number") from err
        full = dict(zip(cm.param_names, cm.params(**values)))
        spec.check_values({k: full[k] for k in full}, where=f"phase {ph.name!r}, {where}")
        for mode in getattr(ph, "modes", ()):  # a hybrid phase: every mode's values too
            if mode.params:
                spec.check_values({**full, **{k: float(v) for k, v in mode.params.items()}},
                                  where=f"phase {ph.name!r}, mode {mode.name!r}, {where}")
        return values

    def initial_state(self, phase=None, params=None, *, x0=None, values=None,
                      initial: str | None = None, tol: float = 1e-9) -> np.ndarray:
        """The checked initial state of a phase: the set's named state, `x0` overrides applied.

        `initial` names another of the parameter set's initial states than the phase's own.
        """
        spec = self.spec
        ph = spec.phase(phase)
        if isinstance(ph, PhaseSequence):
            ph = spec.phase(ph.phases[0])
        pset = self.parameter_set(params)
        cm = self.compiled()
        name = initial or ph.x0
        if name not in pset.initial_states:
            raise ModelError(
                f"model {self.name!r}: parameter set {pset.name!r} has no initial state {name!r}"
                + ("" if initial else f" (phase {ph.name!r} starts from it)") + "; its states: "
                f"{', '.join(pset.initial_states) or '(none)'}")
        if values is None:
            values = self.values(ph.name, params)
        full = dict(zip(cm.param_names, cm.params(**values)))
        base = pset.initial_states[name]
        if callable(base):  # assembled for these parameter values (a closed chain)
            base = base(full)
        state = {n: 0.0 for n in cm.state_names}
        unknown = [k for k in base if k not in state]
        if unknown:
            raise ModelError(f"model {self.name!r}: initial state {name!r} of {pset.name!r} names "
                             f"unknown state(s) {unknown}; states: {', '.join(cm.state_names)}")
        state.update({k: float(v) for k, v in base.items()})
        given = set()
        for k, v in (x0 or {}).items():
            if k not in state:
                raise ModelError(f"model {self.name!r}: unknown state `{k}` in x0; states: "
                                 f"{', '.join(cm.state_names)}")
            v = float(v)
            if not math.isfinite(v):
                raise ModelError(f"initial state `{k}` = {v!r}: must be finite")
            state[k] = v
            given.add(k)
        if spec.assemble is not None and given:
            state = dict(spec.assemble(dict(state), full, given))
        if spec.state_check is not None:
            problems = spec.state_check(dict(state), full)
            if problems:
                raise ModelError(f"model {self.name!r}: the initial state is inconsistent: "
                                 + "; ".join(problems))
        return np.array([state[n] for n in cm.state_names], dtype=float)

    # ------------------------------------------------------------------ simulation
    def simulate(self, phase=None, params=None, *, zero=(), overrides=None, x0=None,
                 t_end=None, dt=None, rtol=None, atol=None, method="dopri5", max_steps=1_000_000,
                 outputs="named", options=None, retry_stiff=True, initial=None, strides=0,
                 section=None, jacobian=False) -> Run:
        """Simulate a phase (or a phase sequence) of the model.

        Parameters
        ----------
        phase : str, optional
            Default: the model's first phase.
        params : str or int, optional
            Parameter set name, ``n`` for ``case<n>``, or a parameter file.
        zero : iterable of str
            Removable elements to set to 0.
        overrides : dict, optional
            Parameter values (``--set``).
        x0 : dict, optional
            Initial state values by state name (``--x0``).
        initial : str, optional
            Start from this named initial state of the parameter set (``--initial``)
            instead of the phase's own.
        t_end, dt : float, optional
            Duration (default: the phase's) and output step (default t_end / 1000,
            or the phase's).
        rtol, atol : float, optional
            Default: the model's (see :attr:`ModelSpec.tolerances`).
        method : {"dopri5", "rosenbrock23", ...}
        outputs : {"named", "all", "bonds", "energy", False}
            Which outputs to compute: the model's named outputs, every output,
            the named ones and every bond's power, the named ones and the energy
            outputs (``energy_*``, ``power_*``; :mod:`bondgraph.energy`), or none.
        options : dict, optional
            Phase options (e.g. the Linkage Leg's ``{"hip": "closed"}``).
        retry_stiff : bool
            Retry a failed explicit run once with the stiff method.
        strides : int
            A hybrid phase only: end at this many crossings of its section (0: run
            to ``t_end``).
        section : str, optional
            A hybrid phase only: the section event (default: the phase's).
        jacobian : bool
            The implicit methods (``radau5``, ``rosenbrock23``, also the stiff retry) use
            the model's compiled analytic Jacobian (:meth:`derivatives`) instead of
            finite differences (a plain or sequenced phase).

        Returns
        -------
        Run
        """
        ph = self.spec.phase(phase)
        tol = self.spec.tolerances or (_DEFAULT_RTOL, _DEFAULT_ATOL)
        rtol = tol[0] if rtol is None else float(rtol)
        atol = tol[1] if atol is None else float(atol)
        common = dict(params=params, zero=zero, overrides=overrides, rtol=rtol, atol=atol,
                      method=method, max_steps=max_steps, outputs=outputs, options=options,
                      retry_stiff=retry_stiff, initial=initial)
        if jacobian:
            if isinstance(ph, Hybrid):
                raise ModelError(f"`jacobian`: the analytic Jacobian serves plain and "
                                 f"sequenced phases; {ph.name!r} is hybrid")
            common["jacobian"] = self.derivatives(("jac",))
        if isinstance(ph, Hybrid):
            return self._simulate_hybrid(ph, x0=x0, t_end=t_end, dt=dt, strides=strides,
                                         section=section, **common)
        if strides or section is not None:
            raise ModelError(f"`strides` and `section` count section crossings of a hybrid "
                             f"phase; phase {ph.name!r} of {self.name!r} is not hybrid")
        if isinstance(ph, PhaseSequence):
            run = self._simulate_sequence(ph, x0=x0, t_end=t_end, dt=dt, **common)
        else:
            run = self._simulate_phase(ph, x0=x0, t_end=t_end, dt=dt, t0=0.0, x_start=None,
                                       **common)
        run.model_ref = self.spec.name if self.spec.source == "built-in" else self.spec.source
        return run

    def _repr_html_(self) -> str:
        return model_html(self)

    def _repr_latex_(self) -> str:
        return model_latex(self)

    def _output_selection(self, outputs):
        cm = self.compiled()
        if outputs in (False, None):
            return ()
        named = tuple(k for k in self.spec.outputs if k in cm.output_names)
        if outputs == "named":
            return named
        if outputs == "all":
            return tuple(cm.output_names)
        if outputs == "bonds":
            return named + tuple(k for k in cm.output_names if k.startswith("P_") and k not in named)
        if outputs == "energy":
            from .energy import energy_names, require_energy

            require_energy(self)
            return named + tuple(k for k in energy_names(cm.output_names) if k not in named)
        raise ModelError(f"`outputs` must be 'named', 'all', 'bonds', 'energy' or False, got "
                         f"{outputs!r}")

    def _events_for(self, ph: Phase, extra_terminal: str | None = None):
        cm = self.compiled()
        if ph.events is None:
            ev = {k: {} for k in cm.event_names}
        else:
            ev = {k: dict(v or {}) for k, v in ph.events.items()}
        if extra_terminal is not None:
            ev[extra_terminal] = {"terminal": True, **({} if extra_terminal not in ev else
                                                       {k: v for k, v in ev[extra_terminal].items()
                                                        if k != "terminal"})}
        return ev or False

    def prepare(self, phase=None, params=None, *, zero=(), overrides=None, x0=None, t_end=None,
                dt=None, rtol=None, atol=None, outputs="named", options=None, t0=0.0,
                x_start=None, until=None, initial=None) -> dict:
        """Everything one run of a single phase needs, checked, without simulating it.

        Returns
        -------
        dict
            ``values`` (the parameter values after the phase's `prepare` hook), ``p``
            (the parameter vector), ``u`` (input table or None), ``x0``, ``t_eval``,
            ``events``, ``outputs`` (names), ``rtol``, ``atol``, ``parameter_set``, ``zero``.
            The arrays are the caller's own copies.
        """
        run = self._prepare(phase, params, zero=zero, overrides=overrides, x0=x0, t_end=t_end,
                            dt=dt, rtol=rtol, atol=atol, outputs=outputs, options=options, t0=t0,
                            x_start=x_start, until=until, initial=initial)
        out = dict(run)
        for k in ("p", "x0", "t_eval"):
            out[k] = np.array(run[k], dtype=float)
        out["values"] = dict(run["values"])
        return out

    def _prepare(self, phase=None, params=None, *, zero=(), overrides=None, x0=None, t_end=None,
                 dt=None, rtol=None, atol=None, outputs="named", options=None, t0=0.0,
                 x_start=None, until=None, initial=None) -> dict:
        """:meth:`prepare` without copies; a repeated call reuses its checked inputs."""
        ph = self.spec.phase(phase)
        if isinstance(ph, PhaseSequence):
            raise ModelError(f"{ph.name!r} is a phase sequence; prepare one of its phases: "
                             f"{', '.join(ph.phases)}")
        if isinstance(ph, Hybrid):
            raise ModelError(f"{ph.name!r} is a hybrid phase; run it with simulate(), or get "
                             f"its compiled form with model.hybrid({ph.name!r}) (strides, "
                             "prepare_run)")
        tol = self.spec.tolerances or (_DEFAULT_RTOL, _DEFAULT_ATOL)
        rtol = tol[0] if rtol is None else float(rtol)
        atol = tol[1] if atol is None else float(atol)
        pset = self.parameter_set(params)  # a bad parameter file fails before a compile
        cm = self.compiled()
        zero = _names(zero)
        key = None
        if x_start is None:  # the checked inputs of a repeated call are reused (a thin wrapper)
            key = (ph.name, id(pset), zero, _frozen(overrides), _frozen(x0), t_end, dt, rtol,
                   atol, _frozen(options), outputs, t0, until, initial)
            hit = self._prepared.get(key)
            if hit is not None and hit["parameter_set"] is pset:
                return hit
        values = self.values(ph.name, pset, zero=zero, overrides=overrides)
        u = None
        opts = _options(self.name, ph, options)
        if ph.prepare is not None:
            ctx = {"model": self, "phase": ph.name, "values": dict(values), "zero": zero,
                   "parameter_set": pset, "overrides": dict(overrides or {}), "rtol": rtol,
                   "atol": atol, "options": opts}
            values, u = ph.prepare(ctx)
        p = cm.params(**values)
        if x_start is None:
            x_init = self.initial_state(ph.name, pset, x0=x0, values=values, initial=initial)
        else:
            x_init = np.asarray(x_start, dtype=float)
        duration = t_end
        if duration is None:
            duration = pset.durations.get(ph.name, ph.t_end)
        if duration is None:
            raise ModelError(f"model {self.name!r}, phase {ph.name!r}: give the duration "
                             f"(`t_end`, --t-end); the phase has no default")
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0):
            raise ModelError(f"`t_end` must be a positive finite number of seconds, got {duration!r}")
        step = dt if dt is not None else (ph.dt or duration / 1000)
        step = float(step)
        if not (math.isfinite(step) and step > 0):
            raise ModelError(f"`dt` must be a positive finite number of seconds, got {step!r}")
        want = self._output_selection(outputs)
        te = grid(t0, t0 + duration, step, n_values=cm.n_states + len(want))
        run = {"values": values, "p": p, "u": u, "x0": x_init, "t_eval": te,
               "events": self._events_for(ph, until), "outputs": want, "rtol": rtol,
               "atol": atol, "parameter_set": pset, "zero": zero}
        if key is not None:
            if len(self._prepared) > 256:
                self._prepared.clear()
            self._prepared[key] = run
        return run

    def _simulate_phase(self, ph, *, params, zero, overrides, x0, t_end, dt, rtol, atol, method,
                        max_steps, outputs, options, retry_stiff, t0, x_start, until=None,
                        initial=None, jacobian=None):
        run = self._prepare(ph.name, params, zero=zero, overrides=overrides, x0=x0, t_end=t_end,
                            dt=dt, rtol=rtol, atol=atol, outputs=outputs, options=options, t0=t0,
                            x_start=x_start, until=until, initial=initial)
        cm = self.compiled()
        return self._run(cm, ph, run["parameter_set"], run["zero"], run["p"], run["u"],
                         run["x0"], run["t_eval"], run["events"], run["outputs"], rtol, atol,
                         method, max_steps, retry_stiff, jacobian)

    @staticmethod
    def _integrate(cm, p, u, x_init, te, events, want, rtol, atol, method, max_steps,
                   retry_stiff, jacobian=None):
        """The compiled run (and the method that gave it), retried once with the stiff method.

        Each run goes through :func:`codegen.interrupt.call`: Ctrl-C stops it at once.
        """
        r = call(cm.simulate, x_init, te, p, u=u, events=events, outputs=bool(want), rtol=rtol,
                 atol=atol, method=method, max_steps=max_steps, jacobian=jacobian)
        if retry_stiff and method == "dopri5" and should_retry(r.status):
            r2 = call(cm.simulate, x_init, te, p, u=u, events=events, outputs=bool(want),
                      rtol=rtol, atol=atol, method="rosenbrock23", max_steps=max_steps,
                      jacobian=jacobian)
            if r2.success:
                return r2, "rosenbrock23"
        return r, method

    def _run(self, cm, ph, pset, zero, p, u, x_init, te, events, want, rtol, atol, method,
             max_steps, retry_stiff, jacobian=None):
        r, used = self._integrate(cm, p, u, x_init, te, events, want, rtol, atol, method,
                                  max_steps, retry_stiff, jacobian)
        if (not r.success and r.status in (Status.SINGULAR_MASS_MATRIX, Status.NONFINITE)
                and r.t_reached <= te[0]
                and self.spec.diagnose is not None):
            # not "singular mass matrix": name the expression that is undefined at the start
            found = self.spec.diagnose(dict(zip(cm.state_names, map(float, x_init))),
                                       dict(zip(cm.param_names, map(float, p))))
            if found:
                r = replace(r, message=f"{'; '.join(found)}: the run cannot start there (fix "
                            "the expression or the initial state)")
        y = None
        if want:
            cols = [cm.output_names.index(k) for k in want]
            y = r.y[:, cols]
        return Run(model=self.name, phase=ph.name, parameter_set=pset.name, t=r.t, x=r.x, y=y,
                   state_names=cm.state_names, output_names=want, status=r.status,
                   message=r.message, t_events={k: v for k, v in r.t_events.items() if len(v)},
                   x_events={k: v for k, v in r.x_events.items() if len(v)},
                   values=dict(zip(cm.param_names, p)), segment=np.zeros(len(r.t), dtype=int),
                   segments=(ph.name,), t_end=r.t_reached, n_rhs=r.n_rhs, method=used, zero=zero,
                   n_steps=r.n_steps)

    def hybrid(self, phase):
        """The compiled hybrid phase `phase` (its reset kernel from the cache when there)."""
        from codegen.hybrid import compile_hybrid, load_hybrid

        ph = self.spec.phase(phase)
        if not isinstance(ph, Hybrid):
            raise ModelError(f"phase {ph.name!r} of {self.name!r} is not a hybrid phase")
        cm = self.compiled()
        got = load_hybrid(cm, ph)
        return got if got is not None else compile_hybrid(cm, ph, self.system())

    def gait(self, phase=None, *, vary=(), workers=None, progress=None, options=None, **kw):
        """The periodic gait of a hybrid phase: :func:`bondleg.gait.gait` on this model.

        ``model.gait(section="apex", hold=[("energy", None)], vary=[("alpha", values)])``
        returns a :class:`bondleg.gait.GaitResult` (fixed points, multipliers, ``stable``;
        a continuation with one varied parameter, a stability map with two). The keywords
        are those of :func:`bondleg.gait.setup_gait` (``section``, ``ignore``, ``hold``,
        ``params``, ``overrides``, ``x0``, ``rtol``, ...).
        """
        from .gait import gait  # bondleg.gait is loaded by the commands that find gaits

        return gait(self, phase, vary=vary, workers=workers, progress=progress,
                    options=options, **kw)

    def _simulate_hybrid(self, hy: Hybrid, *, params, zero, overrides, x0, t_end, dt, rtol,
                         atol, method, max_steps, outputs, options, retry_stiff, initial,
                         strides, section):
        if options:
            raise ModelError(f"hybrid phase {hy.name!r} offers no options; got {sorted(options)}")
        cm = self.compiled()
        ch = self.hybrid(hy.name)
        pset = self.parameter_set(params)
        zero = _names(zero)
        values = self.values(hy.name, pset, zero=zero, overrides=overrides)
        p = cm.params(**values)
        x_init = self.initial_state(hy.name, pset, x0=x0, values=values, initial=initial)
        duration = float(hy.t_max if t_end is None else t_end)
        if not (math.isfinite(duration) and duration > 0):
            raise ModelError(f"`t_end` must be a positive finite number of seconds, got {duration!r}")
        step = float(dt if dt is not None else (hy.dt or duration / 1000))
        if not (math.isfinite(step) and step > 0):
            raise ModelError(f"`dt` must be a positive finite number of seconds, got {step!r}")
        want = self._output_selection(outputs)
        te = grid(0.0, duration, step, n_values=cm.n_states + len(want))
        sec = hy.section if section is None else section
        if strides and sec is None:
            raise ModelError(f"hybrid phase {hy.name!r} names no section; give `section` "
                             "(--section EVENT) to count strides")

        def run(m):
            return ch.simulate(x_init, te, p, outputs=bool(want), strides=int(strides or 0),
                               section=sec, rtol=rtol, atol=atol, method=m, max_steps=max_steps)

        r, used = run(method), method
        if retry_stiff and method == "dopri5" and should_retry(r.status):
            r2 = run("rosenbrock23")
            if r2.success:
                r, used = r2, "rosenbrock23"
        y = None
        if want:
            y = r.y[:, [cm.output_names.index(k) for k in want]]
        return Run(model=self.name, phase=hy.name, parameter_set=pset.name, t=r.t, x=r.x, y=y,
                   state_names=cm.state_names, output_names=want, status=r.status,
                   message=r.message, t_events={k: v for k, v in r.t_events.items() if len(v)},
                   x_events={k: v for k, v in r.x_events.items() if len(v)},
                   values=dict(zip(cm.param_names, p)), segment=np.asarray(r.mode, dtype=int),
                   segments=ch.mode_names, t_end=r.t_reached, n_rhs=r.n_rhs, method=used,
                   zero=zero, n_steps=r.n_steps, transitions=r.transitions,
                   t_sections=r.t_sections, x_sections=r.x_sections)

    def _simulate_sequence(self, seq: PhaseSequence, *, x0, t_end, dt, **common):
        cm = self.compiled()
        runs, t0, x_start = [], 0.0, None
        limit = seq.t_max if t_end is None else float(t_end)
        for k, name in enumerate(seq.phases):
            ph = self.spec.phase(name)
            tr = seq.transitions[k] if k < len(seq.transitions) else None
            remaining = limit - t0
            if remaining <= 0:
                break
            r = self._simulate_phase(ph, x0=x0 if k == 0 else None, t_end=remaining, dt=dt, t0=t0,
                                     x_start=x_start, until=tr.event if tr else None, **common)
            runs.append(r)
            if tr is None or not r.success:
                break
            if tr.event not in r.t_events:
                r = _replace(r, status=int(Status.MISSING_EVENT), message=(
                    f"phase {name!r} ended at t = {r.t_end:.6g} s without the event "
                    f"{tr.event!r} that starts {seq.phases[k + 1]!r}"))
                runs[-1] = r
                break
            t0 = float(r.t_events[tr.event][0])
            xe = np.array(r.x_events[tr.event][0], dtype=float)
            for s, v in tr.reset.items():
                xe[cm.state_index[s]] = float(v)
            x_start = xe
        return _join(seq.name, runs)


def _callable_id(fn) -> str:
    """Which function builds a model: its module, qualified name and simple closure values."""
    mod = getattr(fn, "__module__", "") or ""
    name = getattr(fn, "__qualname__", type(fn).__name__)
    cells = []
    for c in getattr(fn, "__closure__", None) or ():
        try:
            v = c.cell_contents
        except ValueError:
            continue
        cells.append(repr(v) if isinstance(v, (str, int, float, bool, tuple)) else
                     f"{getattr(v, '__module__', '')}.{getattr(v, '__qualname__', type(v).__name__)}")
    return f"{mod}.{name}({', '.join(cells)})"


def _frozen(d):
    """A hashable form of a dict of options or values (None stays None)."""
    if d is None:
        return None
    return tuple(sorted((str(k), v if isinstance(v, (int, float, str)) else repr(v))
                        for k, v in dict(d).items()))


def _file_signature(source: str):
    """``(mtime_ns, size)`` of a parameter set's file, None when it is not a file."""
    try:
        st = os.stat(source)
    except (OSError, ValueError, TypeError):
        return None
    return (st.st_mtime_ns, st.st_size)


def _options(model: str, ph, options) -> dict:
    """The phase's options with defaults, `options` checked against what the phase declares."""
    declared = dict(getattr(ph, "options", {}) or {})
    out = {k: v[0] for k, v in declared.items()}
    for k, v in (options or {}).items():
        if k not in declared:
            have = ", ".join(f"{n} ({'|'.join(c)})" for n, c in declared.items()) or "none"
            raise ModelError(f"model {model!r}, phase {ph.name!r}: no option {k!r}; its options: "
                             f"{have}")
        if v not in declared[k]:
            raise ModelError(f"model {model!r}, phase {ph.name!r}: option {k!r} must be one of "
                             f"{', '.join(declared[k])}, got {v!r}")
        out[k] = v
    return out


def _names(zero) -> tuple:
    if zero is None:
        return ()
    if isinstance(zero, str):
        zero = zero.split(",")
    return tuple(z.strip() for z in zero if str(z).strip())


def with_outputs(system, outputs: dict, model_name: str = ""):
    """The system with named output expressions added before its own outputs.

    The expressions are parsed safely in the system's state, input, parameter and
    rate names, ``t`` and the names of its existing outputs.
    """
    if not outputs:
        return system
    from bondgraph.expressions import check_identifier, parse_expression

    names = {s.name: s for s in (*system.states, *system.inputs, *system.params, *system.rates)}
    names[system.t.name] = system.t
    names.update(system.outputs)
    extra = {}
    for k, text in outputs.items():
        check_identifier(k, f"model {model_name!r} output", reserved=())
        if k in system.outputs or k in names and k not in system.outputs:
            raise ModelError(f"model {model_name!r}: output {k!r} clashes with a state, parameter, "
                             f"input or output of the same name; rename it")
        extra[k] = parse_expression(text, names, what=f"model {model_name!r} output `{k}`")
    merged = dict(extra)
    merged.update(system.outputs)
    return replace(system, outputs=merged)


def load_model(ref) -> Model:
    """A :class:`Model` from a built-in name, a model file, ``module.py:function`` or a ModelSpec."""
    if isinstance(ref, Model):
        return ref
    if isinstance(ref, ModelSpec):
        return Model(ref)
    return Model(resolve_spec(str(ref)))


def get_model(name: str, simplify: bool | None = None):
    """The derived system of a model (with its named outputs)."""
    m = load_model(name)
    if simplify:
        from bondgraph import derive

        return with_outputs(derive(m.graph(), simplify=True), m.spec.outputs, m.name)
    return m.system()


_runs.MODEL_LOADER[:] = [load_model]  # what a Run calls to find its model again
