"""Linearisation of any model: ``A, B, C, D`` about an operating point, an equilibrium, or a run.

About ``(x0, u0)`` at time ``t``::

    dx' = A dx + B du,    dy = C dx + D du
    A = dxdot/dx,  B = dxdot/du,  C = dy/dx,  D = dy/du

from the compiled derivative kernels (:mod:`codegen.derivatives`: exact, the mass
matrix never inverted symbolically; outputs that read a rate are differentiated
through it). The operating point is the phase's initial state (``x0`` overrides,
``initial``), or the equilibrium found by Newton's method from there
(``equilibrium=True``: ``xdot(x, u0) = 0`` by Gauss-Newton steps with the
analytic ``A``, minimum-norm where ``A`` is singular, so a cyclic coordinate
such as a free body's position stays where it was), or every output time of a
run (``trajectory=True``: a time-varying linearisation).

The eigenvalues ``lambda`` of ``A`` give the natural frequencies
``w_n = |lambda|`` (rad/s) and damping ratios ``zeta = -Re(lambda) / |lambda|``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["Linearization", "TrajectoryLinearization", "linearize", "modes"]


def modes(eigenvalues):
    """``(w_n, zeta)`` of eigenvalues: ``|lambda|`` and ``-Re(lambda)/|lambda|`` (NaN at 0)."""
    lam = np.asarray(eigenvalues, dtype=complex)
    wn = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0, -lam.real / np.where(wn > 0, wn, 1.0), np.nan)
    return wn, zeta


def _rows(a):  # (+ 0.0: no -0.0 in the JSON, an exact zero of a product with a negative)
    return [[float(v) + 0.0 for v in row] for row in np.asarray(a, dtype=float)]


def _pairs(lam):
    return [[float(z.real) + 0.0, float(z.imag) + 0.0] for z in np.asarray(lam, dtype=complex)]


def _sorted_eigs(A):
    lam = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    return lam[np.lexsort((lam.imag, lam.real))]


@dataclass
class Linearization:
    """``A, B, C, D`` about one operating point.

    Attributes
    ----------
    states, inputs, outputs : tuple of str
    x0 : ndarray (n,)
    u0 : ndarray (n_u,)
    t : float
    A, B, C, D : ndarray, shapes (n, n), (n, n_u), (n_y, n), (n_y, n_u)
    eigenvalues : ndarray of complex (n,)
        Of ``A``, sorted by real then imaginary part.
    equilibrium : bool
        Whether ``x0`` is an equilibrium found by Newton (then ``residual`` is
        ``max |xdot|`` there).
    """

    model: str
    phase: str
    parameter_set: str
    states: tuple
    inputs: tuple
    outputs: tuple
    t: float
    x0: np.ndarray
    u0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    eigenvalues: np.ndarray
    equilibrium: bool = False
    residual: float | None = None
    newton_iterations: int = 0
    values: dict = field(default_factory=dict)

    @property
    def natural_frequencies(self) -> np.ndarray:
        """``|lambda|`` of every eigenvalue (rad/s)."""
        return modes(self.eigenvalues)[0]

    @property
    def damping_ratios(self) -> np.ndarray:
        """``-Re(lambda)/|lambda|`` of every eigenvalue (NaN for a zero eigenvalue)."""
        return modes(self.eigenvalues)[1]

    def oscillations(self, tol: float = 1e-9):
        """``(w_n, zeta)`` of the complex pairs (one per pair, ``Im > 0``), by ``w_n``."""
        lam = self.eigenvalues
        pick = lam[lam.imag > tol * max(1.0, float(np.max(np.abs(lam), initial=0.0)))]
        pick = pick[np.argsort(np.abs(pick))]
        return modes(pick)

    def to_dict(self) -> dict:
        """The JSON form (``bondleg linearize --format json``)."""
        wn, zeta = modes(self.eigenvalues)
        return {
            "model": self.model, "phase": self.phase, "parameter_set": self.parameter_set,
            "t": float(self.t), "states": list(self.states), "inputs": list(self.inputs),
            "outputs": list(self.outputs), "x0": [float(v) for v in self.x0],
            "u0": [float(v) for v in self.u0], "A": _rows(self.A), "B": _rows(self.B),
            "C": _rows(self.C), "D": _rows(self.D), "eigenvalues": _pairs(self.eigenvalues),
            "natural_frequencies": [_num(v) for v in wn],
            "damping_ratios": [_num(v) for v in zeta],
            "equilibrium": bool(self.equilibrium), "residual": self.residual,
            "newton_iterations": int(self.newton_iterations),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1) + "\n"

    def to_text(self) -> str:
        """A readable report: the point, the matrices, the modes."""
        out = [f"linearisation of {self.model}, phase {self.phase}, parameters "
               f"{self.parameter_set}, at t = {self.t:.6g}"
               + (f" (equilibrium by Newton: max |xdot| = {self.residual:.2e} after "
                  f"{self.newton_iterations} iterations)" if self.equilibrium else "")]
        out.append("operating point:")
        out += [f"  {s:>16s} = {v: .10g}" for s, v in zip(self.states, self.x0)]
        out += [f"  {s:>16s} = {v: .10g} (input)" for s, v in zip(self.inputs, self.u0)]
        for name, M, rows, cols in (("A = dxdot/dx", self.A, self.states, self.states),
                                    ("B = dxdot/du", self.B, self.states, self.inputs),
                                    ("C = dy/dx", self.C, self.outputs, self.states),
                                    ("D = dy/du", self.D, self.outputs, self.inputs)):
            out.append(_matrix_text(name, M, rows, cols))
        out.append("eigenvalues of A:")
        out.append(f"  {'real':>13s} {'imag':>13s} {'w_n rad/s':>11s} {'f_n Hz':>10s} "
                   f"{'zeta':>9s}")
        wn, zeta = modes(self.eigenvalues)
        for lam, w, z in zip(self.eigenvalues, wn, zeta):
            zt = "      nan" if math.isnan(z) else f"{z:9.4f}"
            out.append(f"  {lam.real:13.6g} {lam.imag:13.6g} {w:11.6g} {w / (2 * math.pi):10.5g} "
                       f"{zt}")
        return "\n".join(out) + "\n"

    def to_scipy(self):
        """A ``scipy.signal.StateSpace`` (inputs and outputs padded to one zero column/row
        when the model has none: scipy needs at least one)."""
        from scipy.signal import StateSpace

        return StateSpace(*_padded(self.A, self.B, self.C, self.D))

    def to_control(self):
        """A ``control.StateSpace`` (python-control, the optional ``control`` extra)."""
        try:
            import control
        except ImportError:
            raise ModelError("python-control is not installed; `pip install "
                             "'bondleg[control]'` (or `pip install control`)") from None
        return control.StateSpace(*_padded(self.A, self.B, self.C, self.D))


def _padded(A, B, C, D):
    n = A.shape[0]
    if B.shape[1] == 0:
        B = np.zeros((n, 1))
        D = np.zeros((D.shape[0], 1))
    if C.shape[0] == 0:
        C = np.zeros((1, n))
        D = np.zeros((1, D.shape[1]))
    return A, B, C, D


def _num(v):
    return None if not math.isfinite(float(v)) else float(v)


def _matrix_text(name, M, rows, cols):
    if M.size == 0:
        return f"{name}: (empty)"
    w = max(12, *(len(c) + 1 for c in cols))
    lines = [f"{name}:", " " * 18 + "".join(f"{c:>{w}s}" for c in cols)]
    for r, row in zip(rows, M):
        lines.append(f"  {r:>16s}" + "".join(f"{v:>{w}.5g}" for v in row))
    return "\n".join(lines)


@dataclass
class TrajectoryLinearization:
    """``A(t), B(t), C(t), D(t)`` along a run, at its output times.

    Attributes
    ----------
    t : ndarray (n_t,)
    x : ndarray (n_t, n)
    u : ndarray (n_t, n_u)
    A, B, C, D : ndarray, shapes (n_t, n, n), (n_t, n, n_u), (n_t, n_y, n), (n_t, n_y, n_u)
    eigenvalues : ndarray of complex (n_t, n)
    """

    model: str
    phase: str
    parameter_set: str
    states: tuple
    inputs: tuple
    outputs: tuple
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    eigenvalues: np.ndarray
    status: int = 0
    message: str = ""

    def at(self, k: int) -> Linearization:
        """The linearisation at output row `k`."""
        return Linearization(self.model, self.phase, self.parameter_set, self.states,
                             self.inputs, self.outputs, float(self.t[k]), self.x[k], self.u[k],
                             self.A[k], self.B[k], self.C[k], self.D[k], self.eigenvalues[k])

    def to_dict(self) -> dict:
        wn, zeta = modes(self.eigenvalues)
        return {
            "model": self.model, "phase": self.phase, "parameter_set": self.parameter_set,
            "trajectory": True, "states": list(self.states), "inputs": list(self.inputs),
            "outputs": list(self.outputs), "t": [float(v) for v in self.t],
            "x0": [float(v) for v in self.x[0]] if len(self.t) else [],
            "x": _rows(self.x), "u": _rows(self.u),
            "A": [_rows(a) for a in self.A], "B": [_rows(a) for a in self.B],
            "C": [_rows(a) for a in self.C], "D": [_rows(a) for a in self.D],
            "eigenvalues": [_pairs(e) for e in self.eigenvalues],
            "natural_frequencies": [[_num(v) for v in row] for row in wn],
            "damping_ratios": [[_num(v) for v in row] for row in zeta],
            "status": int(self.status), "message": self.message,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict()) + "\n"

    def to_text(self) -> str:
        wn, _ = modes(self.eigenvalues)
        out = [f"time-varying linearisation of {self.model}, phase {self.phase}, parameters "
               f"{self.parameter_set}: {len(self.t)} points, t = {self.t[0]:.6g} .. "
               f"{self.t[-1]:.6g} s" if len(self.t) else "no points"]
        out.append(f"  {'t':>10s} {'max Re(lambda)':>15s} {'max w_n rad/s':>14s}")
        step = max(1, len(self.t) // 20)
        for k in range(0, len(self.t), step):
            lam = self.eigenvalues[k]
            out.append(f"  {self.t[k]:10.5g} {np.max(lam.real):15.6g} {np.max(wn[k]):14.6g}")
        return "\n".join(out) + "\n"


def _output_names(model, outputs):
    cm = model.compiled()
    if outputs in (None, False):
        return ()
    if outputs == "named":
        return tuple(k for k in model.spec.outputs if k in cm.output_names)
    if outputs == "all":
        return tuple(cm.output_names)
    names = tuple(outputs.split(",")) if isinstance(outputs, str) else tuple(outputs)
    names = tuple(n.strip() for n in names if n.strip())
    bad = [n for n in names if n not in cm.output_names]
    if bad:
        import difflib

        close = difflib.get_close_matches(bad[0], cm.output_names, n=3)
        raise ModelError(f"model {model.name!r}: unknown output {bad[0]!r}"
                         + (f" (did you mean {', '.join(close)}?)" if close else "")
                         + "; `bondleg models --model M` lists them")
    return names


def _u_at(cm, u_table, t, u):
    """The input vector at `t`: the phase's table (or zero), with `u` (name -> value) over it."""
    u0 = np.zeros(cm.n_inputs)
    if u_table is not None and cm.n_inputs:
        ut, uv = u_table
        ut = np.asarray(ut, dtype=float)
        uv = np.asarray(uv, dtype=float).reshape(len(ut), -1)
        for j in range(cm.n_inputs):
            u0[j] = np.interp(t, ut, uv[:, j])
    for k, v in (u or {}).items():
        if k not in cm.input_names:
            raise ModelError(f"`--u {k}=...`: {k!r} is not an input of the model; inputs: "
                             f"{', '.join(cm.input_names) or '(none)'}")
        u0[cm.input_names.index(k)] = float(v)
    return u0


def newton_equilibrium(d, t, x0, p, u0, *, tol=1e-10, max_iter=60):
    """``(x, max |xdot|, iterations)``: Gauss-Newton on ``xdot(x) = 0`` from `x0`.

    Steps solve ``A dx = -xdot`` in the least-squares sense (minimum norm where ``A``
    is singular); each is halved until ``|xdot|`` decreases.
    """
    cm = d.model
    x = np.array(x0, dtype=float)
    n = cm.n_states

    def resid(z):
        return cm.rhs(t, z, p, u=u0 if cm.n_inputs else None)

    f = resid(x)
    norm = float(np.max(np.abs(f)))
    k = 0
    while norm > tol * max(1.0, float(np.max(np.abs(x)))) and k < max_iter:
        A = d.jacobian(t, x, p, u0 if cm.n_inputs else None)
        dx = np.linalg.lstsq(A.reshape(n, n), -f, rcond=1e-12)[0]
        lam = 1.0
        while lam > 1e-8:
            xt = x + lam * dx
            try:
                ft = resid(xt)
            except Exception:  # noqa: BLE001 - a singular point on the way: shorter step
                ft = None
            if ft is not None and np.all(np.isfinite(ft)) and float(np.max(np.abs(ft))) < norm:
                break
            lam *= 0.5
        else:
            break
        x, f = xt, ft
        norm = float(np.max(np.abs(f)))
        k += 1
    return x, norm, k


def linearize(model, phase=None, params=None, *, zero=(), overrides=None, x0=None,
              initial=None, u=None, t=None, equilibrium=False, trajectory=False, t_end=None,
              dt=None, rtol=None, atol=None, method="dopri5", max_steps=1_000_000,
              outputs="named", options=None, tol=1e-10):
    """Linearise a model's phase (see the module docstring).

    Parameters
    ----------
    model : Model
    phase, params, zero, overrides, x0, initial, options
        As :meth:`Model.simulate`: they fix the parameters and the operating point
        (the phase's initial state, with `x0` over it).
    u : dict, optional
        Input values ``{name: value}`` (default: the phase's input at `t`, else 0).
    t : float, optional
        The time of the point (default: the phase's start).
    equilibrium : bool
        Find the equilibrium by Newton from that state first.
    trajectory : bool
        Linearise along the run the other arguments describe, at its output times
        (`t_end`, `dt`, `rtol`, `atol`, `method`, `max_steps` as :meth:`Model.simulate`).
    outputs : {"named", "all"} or sequence of str or False
        The outputs of ``C`` and ``D``.
    tol : float
        Newton's tolerance on ``max |xdot|`` (relative to ``max(1, |x|)``).

    Returns
    -------
    Linearization, or TrajectoryLinearization with `trajectory`

    Raises
    ------
    ModelError
        On bad input, or when Newton does not find an equilibrium.
    """
    if equilibrium and trajectory:
        raise ModelError("`equilibrium` and `trajectory` exclude each other: linearise about "
                         "an equilibrium, or along a run")
    from bondgraph.model import Hybrid, PhaseSequence

    ph = model.spec.phase(phase)
    if isinstance(ph, (Hybrid, PhaseSequence)):
        raise ModelError(f"phase {ph.name!r} of {model.name!r} is a "
                         f"{'hybrid phase' if isinstance(ph, Hybrid) else 'phase sequence'}; "
                         "linearise one of its smooth phases (or a model with one mode)")
    cm = model.compiled()
    onames = _output_names(model, outputs)
    kinds = ("jac", "jac_all", "jac_out") if onames else ("jac", "jac_all")
    d = model.derivatives(kinds, outputs=onames or None)
    pset = model.parameter_set(params)
    duration = t_end
    if duration is None and not trajectory:
        duration = pset.durations.get(ph.name, ph.t_end) or 1.0
    run = model.prepare(ph.name, params, zero=zero, overrides=overrides, x0=x0, t_end=duration,
                        dt=dt, rtol=rtol, atol=atol, options=options, initial=initial,
                        outputs=False)
    p, utab = run["p"], run["u"]
    n, nu, ny = cm.n_states, cm.n_inputs, len(onames)
    if trajectory:
        if u:
            raise ModelError("`u` sets a constant input for a point; along a trajectory the "
                             "phase's own input is used")
        r = model.simulate(ph.name, params, zero=zero, overrides=overrides, x0=x0,
                           t_end=run["t_eval"][-1] - run["t_eval"][0], dt=dt, rtol=rtol,
                           atol=atol, method=method, max_steps=max_steps, options=options,
                           initial=initial, outputs=False)
        T, X = r.t, r.x
        U = np.array([_u_at(cm, utab, tk, None) for tk in T]).reshape(len(T), nu)
        J = d.evaluate("jac_all", T, X, p, utab).reshape(len(T), n, d.width)
        A, B = J[:, :, :n], J[:, :, n:n + nu]
        if ny:
            G = d.evaluate("jac_out", T, X, p, utab).reshape(len(T), ny, d.width)
            C, D = G[:, :, :n], G[:, :, n:n + nu]
        else:
            C, D = np.zeros((len(T), 0, n)), np.zeros((len(T), 0, nu))
        eig = np.array([_sorted_eigs(a) for a in A]).reshape(len(T), n)
        return TrajectoryLinearization(model.name, ph.name, pset.name, cm.state_names,
                                       cm.input_names, onames, T, X, U, A, B, C, D, eig,
                                       int(r.status), r.message)
    t0 = float(run["t_eval"][0]) if t is None else float(t)
    if not math.isfinite(t0):
        raise ModelError(f"`t` must be finite, got {t!r}")
    u0 = _u_at(cm, utab, t0, u)
    xp = np.asarray(run["x0"], dtype=float)
    uarg = u0 if nu else None
    residual, iters = None, 0
    if equilibrium:
        xp, residual, iters = newton_equilibrium(d, t0, xp, p, u0, tol=tol)
        if not residual <= tol * max(1.0, float(np.max(np.abs(xp)))):
            worst = cm.state_names[int(np.argmax(np.abs(cm.rhs(t0, xp, p, u=uarg))))]
            raise ModelError(f"model {model.name!r}: Newton found no equilibrium from the "
                             f"initial state: max |xdot| = {residual:.3g} after {iters} "
                             f"iterations (worst: d{worst}/dt); start nearer one with --x0, "
                             "or linearise about the state itself (without --equilibrium)")
    J = d.evaluate("jac_all", t0, xp, p, uarg).reshape(n, d.width)
    A, B = J[:, :n], J[:, n:n + nu]
    if ny:
        G = d.evaluate("jac_out", t0, xp, p, uarg).reshape(ny, d.width)
        C, D = G[:, :n], G[:, n:n + nu]
    else:
        C, D = np.zeros((0, n)), np.zeros((0, nu))
    return Linearization(model.name, ph.name, pset.name, cm.state_names, cm.input_names,
                         onames, t0, xp, u0, A, B, C, D, _sorted_eigs(A), bool(equilibrium),
                         residual, iters, dict(zip(cm.param_names, map(float, p))))
