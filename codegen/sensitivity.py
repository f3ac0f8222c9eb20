"""Forward parameter sensitivities ``S(t) = dx(t)/dp`` integrated with the state, compiled.

The method: the variational equations appended to the state, one augmented
system whose right-hand side is a generated kernel (:mod:`codegen._jacobian`,
kind ``sens``)::

    z = [x, S~],   S~[:, j] = S[:, j] s_j
    z' = [f(x, u, p, t),  J_x(x, u, p, t) S~ + J_p(x, u, p, t) s]

integrated by the same compiled integrators as any model (the events and
outputs kernels read ``x``, the leading part of ``z``). A flag after the
parameters tells the kernel which scales ``s`` to use. Where the sensitivities are
error-controlled (``"all"``), ``s_j = |p_j|`` (1 where ``p_j = 0``): the columns
of ``S~`` are then the change of ``x`` for a relative change of each
parameter, so they share the units and tolerances of ``x`` (parameters of very
different sizes on one footing; the scale is undone in the result). Where they
are not (``"state"``), ``s_j = 1`` and ``S~ = S``. This is the
simultaneous-corrector approach of CVODES's forward sensitivities, with an
explicit (or any) Runge-Kutta method. The staggered alternative (the
sensitivities solved after each accepted state step) needs an implicit method's
factorisation to pay off; the explicit methods have none.

Error control (``error_control``, CVODES's ``errconS``):

``"state"`` (the default, as CVODES's ``errconS = SUNFALSE``)
    Only ``x`` enters the local error test (the sensitivities' absolute tolerance is
    infinite, which the integrators read as "not error-controlled"): the run takes
    exactly the steps of the plain run, and ``S`` is integrated on them by the same
    Runge-Kutta formulas. The sensitivities' error is then that of the method on the
    state's steps; the variational equations share the state's time scales, so it is
    of the order of the state's (measured on the Linkage Leg swing and the
    mass-spring-damper closed form: tests/derivs/test_sensitivity.py).
``"all"`` (``errconS = SUNTRUE``)
    ``S~`` is error-controlled with ``x`` (per state, the state's ``atol``): more steps
    where the sensitivities vary faster than the state (on the leg swing 31 against
    25 at rtol 1e-6), each error-controlled.

Output sensitivities follow afterwards at the output times:
``dy/dp = (dy/dx) S + dy/dp|_x`` from the ``jac_out`` kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _abi, _run
from .errors import CodegenError
from .results import _message

__all__ = ["SensitivityResult", "simulate_sensitivities"]


@dataclass
class SensitivityResult:
    """A run with its parameter sensitivities.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    x : ndarray, shape (n_t, n)
    S : ndarray, shape (n_t, n, k)
        ``dx_i(t)/dp_j`` for the parameters :attr:`params`.
    params : tuple of str
    y : ndarray, shape (n_t, n_y) or None
        The outputs of ``outputs`` (names in :attr:`output_names`).
    dy : ndarray, shape (n_t, n_y, k) or None
        Their sensitivities.
    status, message, n_rhs, n_steps, t_reached, t_events, x_events
        As :class:`codegen.SimulationResult`.
    """

    t: np.ndarray
    x: np.ndarray
    S: np.ndarray
    params: tuple
    state_names: tuple
    y: np.ndarray | None
    dy: np.ndarray | None
    output_names: tuple
    status: int
    message: str
    n_rhs: int
    n_steps: int
    t_reached: float
    t_events: dict
    x_events: dict

    @property
    def success(self) -> bool:
        return self.status >= 0


def simulate_sensitivities(derivs, x0, t_eval, p=None, u=None, *, S0=None, events=None,
                           outputs=None, rtol=1e-6, atol=1e-9, method="dopri5",
                           max_steps=1_000_000, max_step=None, first_step=None,
                           max_events=1000, error_control="state") -> SensitivityResult:
    """Integrate the state and its sensitivities to ``derivs.sens_params``.

    Parameters
    ----------
    derivs : CompiledDerivatives
        With the ``sens`` kernel (and ``jac_out`` for output sensitivities).
    x0 : array_like, shape (n,)
    t_eval, p, u, events, rtol, atol, method, max_steps, max_step, first_step, max_events
        As :meth:`codegen.CompiledModel.simulate`; ``atol`` applies to ``x`` and, per
        state, to the scaled sensitivities ``S~`` (the change of ``x`` for a relative
        change of a parameter).
    S0 : array_like, shape (n, k), optional
        ``dx0/dp`` (zero by default: an initial state that does not depend on the
        parameters).
    outputs : sequence of int, optional
        Outputs (indices into ``derivs.outputs``' model outputs) whose values and
        sensitivities to compute; default: those ``jac_out`` holds, when it is there.
    error_control : {"state", "all"}
        What the step-size control sees: the state alone (default, CVODES's
        ``errconS = SUNFALSE``) or the state and the sensitivities (see the module
        docstring).

    Returns
    -------
    SensitivityResult
    """
    if "sens" not in derivs.kinds:
        raise CodegenError("these derivatives hold no `sens` kernel; compile them with "
                           "kinds including 'sens' and the parameters in `sens_params`")
    cm = derivs.model
    n = cm.n_states
    k = len(derivs.sens_params)
    pv = cm._p(p)
    x0 = cm._vec(x0, n, "x0", cm.state_names)
    if error_control not in ("state", "all"):
        raise CodegenError(f"`error_control` must be 'state' or 'all', got {error_control!r}")
    # the columns' scales (after p's entries, where the kernel reads them): relative changes
    # of the parameters where the sensitivities are error-controlled with the state's atol;
    # 1 where they are not (the step-size control does not see them: nothing to unscale)
    scaled = error_control == "all"
    scale = derivs.scales(pv) if scaled else np.ones(k)
    S0 = np.zeros((n, k)) if S0 is None else np.asarray(S0, dtype=np.float64)
    if S0.shape != (n, k):
        raise CodegenError(f"`S0` has shape {S0.shape}; expected ({n}, {k})")
    z0 = np.concatenate([x0, (S0 * scale).ravel() if scaled else S0.ravel()])
    (te, ut, uv, term, dirs, act, rtol, atol_x, m, max_steps, h_max,
     h_first) = cm._prepare(t_eval, u, events, rtol, atol, method, max_steps, max_step,
                            first_step)
    # an infinite atol: not error-controlled (CVODES's errconS = SUNFALSE)
    atol_s = np.repeat(atol_x, k) if scaled else np.full(n * k, np.inf)
    atol_z = np.concatenate([atol_x, atol_s])
    kern = _kernels(derivs, act is not cm._no_events and bool(act.any()))
    max_events = max(int(max_events), 1)
    pz = np.concatenate([pv, [1.0 if scaled else 0.0]])  # the kernel's flag: scaled or not
    r = _run.execute(kern, z0, pz, te, ut, uv, atol_z, rtol, m, max_steps, h_max,
                     h_first, _tables(derivs, term, dirs, act, pz.shape[0]), want_y=False,
                     n_outputs=0, max_events=max_events, max_transitions=1, max_sections=1,
                     scratch=_run.thread_scratch(derivs, "_sens_local"))
    info, finfo = r["info"], r["finfo"]
    status = int(info[_abi.I_STATUS])
    detail = int(info[_abi.I_DETAIL])
    t_reached = float(finfo[_abi.FI_T])
    nout = int(info[_abi.I_NOUT])
    Z = r["out_x"][:nout]
    if scaled:  # unscaled in place, in the run's own output array: one contiguous pass
        Z *= np.concatenate([np.ones(n), np.tile(1.0 / scale, n)])
    X = Z[:, :n].copy()
    S = Z[:, n:].reshape(nout, n, k)
    nev = int(info[_abi.I_NEVENTS])
    td, xd = _run.event_dicts(cm.event_names, cm._all_events, cm._singular, r["elog"][:, :2 + n],
                              nev, max_events, n)
    message = _message(status, detail if detail < n else (detail - n) // k, cm.state_names,
                       t_reached)
    if status != 0:
        stop = cm._singular_stop(status, cm._last_event(r["elog"], nev, max_events),
                                 t_reached, detail)
        if stop is not None:
            status, message = int(stop[0]), stop[1]
    y = dy = None
    onames = ()
    sel = derivs.outputs if outputs is None else tuple(outputs)
    if sel and nout:
        if "jac_out" not in derivs.kinds:
            raise CodegenError("output sensitivities need the `jac_out` kernel")
        rows = [derivs.outputs.index(o) for o in sel]
        T = te[:nout]
        Cx, _Cu, Cp = derivs.outputs_jacobian(T, X, pv, u)
        Cx, Cp = Cx[:, rows], Cp[:, rows]
        y = cm.outputs(T, X, pv, u)[:, list(sel)]
        dy = np.einsum("tyn,tnk->tyk", Cx, S) + Cp[:, :, list(derivs.sens_params)]
        onames = tuple(cm.output_names[o] for o in sel)
    return SensitivityResult(
        t=te[:nout].copy(), x=X, S=S, params=tuple(cm.param_names[j] for j in derivs.sens_params),
        state_names=cm.state_names, y=y, dy=dy, output_names=onames, status=status,
        message=message, n_rhs=int(info[_abi.I_NRHS]), n_steps=int(info[_abi.I_NSTEPS]),
        t_reached=t_reached, t_events=td, x_events=xd)


def _tables(derivs, term, dirs, act, n_p):
    """The one-mode tables of a sensitivity run (``n_p``: the parameters and the kernel's
    flag), kept for the model's default event settings as the model keeps its own."""
    memo = derivs.__dict__.setdefault("_sens_tables", {})
    got = memo.get(id(act))
    if got is not None and got[0] is act and got[1].mode_p.shape[1] == n_p:
        return got[1]
    tables = _run.plain_tables(term, dirs, act, n_p)
    if any(act is v[2] for v in derivs.model._event_defaults.values()):
        memo[id(act)] = (act, tables)
    return tables


def _kernels(derivs, events: bool) -> np.ndarray:
    """The kernel addresses of a sensitivity run (the ``sens`` kernel as the rhs, no
    Jacobian, no outputs; the model's events when `events`), made once per derivatives."""
    memo = derivs.__dict__.setdefault("_sens_kern", {})
    kern = memo.get(events)
    if kern is None:
        kern = derivs.model._kern_for(False, events).copy()
        kern[_abi.K_RHS] = derivs.address("sens")
        kern[_abi.K_JAC] = 0
        kern[_abi.K_OUTPUTS] = 0
        memo[events] = kern
    return kern
