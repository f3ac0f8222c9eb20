"""What a :class:`bondleg.runtime.Model` offers for design and control: its compiled
derivatives, linearisations, parameter sensitivities and fits (:class:`DerivativesMixin`).

Every method takes the run arguments of :meth:`Model.simulate` with their meaning
(phase, parameter set, ``zero``, ``overrides``, ``x0``, ``initial``, ...); the
kernels are generated from the model's symbolic equations once and cached
(:mod:`codegen.derivatives`).
"""

from __future__ import annotations

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["DerivativesMixin", "initial_state_sensitivity"]


class DerivativesMixin:
    """Derivative methods of :class:`bondleg.runtime.Model` (see the module docstring)."""

    def derivatives(self, kinds=("jac",), *, outputs=None, sens_params=()):
        """The model's compiled derivative kernels `kinds` (from the cache when there).

        Parameters
        ----------
        kinds : iterable of str
            Among ``jac``, ``jac_all``, ``jac_out``, ``jac_ev``, ``sens``
            (:mod:`codegen.derivatives`).
        outputs : sequence of str, optional
            The outputs of ``jac_out`` (default: every output).
        sens_params : sequence of str
            The parameters of ``sens``.

        Returns
        -------
        codegen.derivatives.CompiledDerivatives
        """
        from codegen.derivatives import compile_derivatives, load_derivatives

        from .announce import delayed_notice

        cm = self.compiled()
        key = (tuple(kinds), None if outputs is None else tuple(outputs), tuple(sens_params))
        memo = self.__dict__.setdefault("_derivs", {})
        hit = memo.get(key)
        if hit is not None and hit.model is cm:
            return hit
        try:
            d = load_derivatives(cm, kinds, outputs=outputs, sens_params=sens_params)
        except Exception as err:  # noqa: BLE001 - a bad selection: the model's words
            raise ModelError(f"model {self.name!r}: {err}") from None
        if d is None:
            with delayed_notice(f"generating the derivatives of model {self.name!r} "
                                f"({', '.join(kinds)}; first use, cached afterwards)"):
                d = compile_derivatives(self.system(), cm, kinds, events=self.event_specs(),
                                        outputs=outputs, sens_params=sens_params)
        memo[key] = d
        return d

    def linearize(self, phase=None, params=None, **kwargs):
        """A, B, C, D about an operating point, an equilibrium or along a trajectory.

        See :func:`bondleg.linearize.linearize` for the arguments.

        Returns
        -------
        Linearization or TrajectoryLinearization
        """
        from .linearize import linearize

        return linearize(self, phase, params, **kwargs)

    def sensitivities(self, phase=None, params=None, *, wrt, zero=(), overrides=None, x0=None,
                      initial=None, t_end=None, dt=None, rtol=None, atol=None, method="dopri5",
                      max_steps=1_000_000, outputs="named", options=None, t_eval=None,
                      error_control="state"):
        """A run of a phase with the sensitivities of its states (and outputs) to `wrt`.

        Parameters
        ----------
        wrt : sequence of str
            Parameter names.
        phase, params, zero, overrides, x0, initial, t_end, dt, rtol, atol, method,
        max_steps, options
            As :meth:`Model.simulate` (a single phase, not hybrid). The derivatives are
            partial: every other parameter (a derived default too) held at its value.
        outputs : {"named", "all"} or sequence of str or False
            The outputs whose sensitivities to compute as well.
        t_eval : array_like, optional
            Report at these times (from the phase's start) instead of every `dt`.
        error_control : {"state", "all"}
            What the step-size control sees: the state alone (default: the plain run's
            steps, as CVODES's ``errconS = SUNFALSE``) or the sensitivities as well
            (:mod:`codegen.sensitivity`).

        Returns
        -------
        codegen.sensitivity.SensitivityResult
            ``S[t, i, j] = dx_i(t)/dp_j``; the initial state's own dependence on the
            parameters (an assembled closed chain) is included.
        """
        from codegen.sensitivity import simulate_sensitivities

        wrt = _names(wrt, "wrt")
        if error_control not in ("state", "all"):
            raise ModelError(f"`error_control` must be 'state' or 'all', got {error_control!r}")
        from .smooth import smooth_phase

        smooth_phase(self, phase, "sensitivities follow")
        run = self.prepare(phase, params, zero=zero, overrides=overrides, x0=x0, t_end=t_end,
                           dt=dt, rtol=rtol, atol=atol, options=options, initial=initial,
                           outputs=False)
        cm = self.compiled()
        unknown = [w for w in wrt if w not in cm.param_index]
        if unknown:
            raise ModelError(f"model {self.name!r}: `wrt` names unknown parameter(s) "
                             f"{', '.join(unknown)}; parameters: {', '.join(cm.param_names)}")
        outs = self._sens_outputs(outputs)
        kinds = ("sens", "jac_out") if outs else ("sens",)
        d = self.derivatives(kinds, outputs=outs or None, sens_params=wrt)
        S0 = initial_state_sensitivity(self, phase, params, wrt, zero=zero,
                                       overrides=overrides, x0=x0, initial=initial)
        from codegen.interrupt import call

        te = run["t_eval"] if t_eval is None else np.asarray(t_eval, dtype=float)
        return call(simulate_sensitivities, d, run["x0"], te, run["p"], u=run["u"],
                    S0=S0, events=run["events"], rtol=run["rtol"], atol=run["atol"],
                    method=method, max_steps=max_steps, error_control=error_control)

    def _sens_outputs(self, outputs):
        cm = self.compiled()
        if outputs in (False, None):
            return ()
        if outputs == "named":
            return tuple(k for k in self.spec.outputs if k in cm.output_names)
        if outputs == "all":
            return tuple(cm.output_names)
        names = _names(outputs, "outputs")
        bad = [k for k in names if k not in cm.output_names]
        if bad:
            raise ModelError(f"model {self.name!r}: unknown output(s) {', '.join(bad)}")
        return names

    def fit(self, target, fit, phase=None, params=None, **kwargs):
        """Least-squares fit of parameters to a target; see :func:`bondleg.fit.fit`.

        Returns
        -------
        bondleg.fit.FitResult
        """
        from .fit import fit as run_fit

        return run_fit(self, target, fit, phase, params, **kwargs)


def _names(items, what) -> tuple:
    if isinstance(items, str):
        items = [s.strip() for s in items.split(",")]
    items = tuple(str(s) for s in items)
    if not items:
        raise ModelError(f"`{what}`: give at least one name")
    if len(set(items)) != len(items):
        raise ModelError(f"`{what}`: a name is given twice")
    return items


def initial_state_sensitivity(model, phase, params, wrt, *, zero=(), overrides=None, x0=None,
                              initial=None) -> np.ndarray:
    """``dx0/dp`` (n, k) of a phase's initial state: zero unless the state is built from the
    parameters (an assembled closed chain, a spring's initial deflection); by central
    differences of :meth:`Model.initial_state` where it does depend on them."""
    cm = model.compiled()
    base = dict(model.values(phase, params, zero=zero, overrides=overrides))
    full = dict(zip(cm.param_names, cm.params(**base)))
    pset = model.parameter_set(params)
    ph = model.spec.phase(phase)
    name = initial or getattr(ph, "x0", None)
    depends = callable(pset.initial_states.get(name)) or model.spec.assemble is not None
    S0 = np.zeros((cm.n_states, len(wrt)))
    if not depends:
        return S0
    for j, w in enumerate(wrt):
        h = 1e-6 * max(1.0, abs(full[w]))
        xs = []
        for sgn in (1.0, -1.0):
            vals = dict(base)
            vals[w] = full[w] + sgn * h
            xs.append(model.initial_state(phase, params, x0=x0, values=vals, initial=initial))
        S0[:, j] = (xs[0] - xs[1]) / (2 * h)
    return S0
