"""Fixed points of a return map by damped Newton, many parameter points at once.

For reduced coordinates ``z`` the residual is ``F(z) = P(z) - z``. Each iteration evaluates the
map and its Jacobian ``J = DP`` at the current iterate (``2 n + 1`` strides in one call of the
stride function, for every point of the batch together) and steps::

    (I - J) delta = F(z),        z <- z + lam delta

with ``lam = 1, 1/2, 1/4, ...`` until the scaled residual ``|F / s|_2`` (``s = max(|z|, scale)``)
decreases by the factor ``1 - 1e-4 lam``, or is already at the strides' noise floor
``100 stride_tol |s|_2`` (backtracking; at most ``max_halvings`` halvings). A step that would
leave the coordinates' bounds is halved before it is evaluated.

Convergence: ``|delta / s|_inf <= xtol`` (default ``max(1e-10, 100 stride_tol)``); the fixed
point reported is the iterate at which this was measured, with the multipliers of its own
Jacobian, so it is within about ``xtol`` of the true fixed point (Newton converges
quadratically: the step taken before was about ``sqrt(xtol)``).

Failures (each a status with a reason, never an exception): ``NO_CONVERGENCE`` (``max_iter``
iterations, or no step along the Newton direction reduced the residual), ``STRIDE_FAILED`` (at
the guess, or at every trial point along the step: the stride's own message is quoted),
``SINGULAR`` (``I - J`` has a singular value below ``singular_tol``: a multiplier is 1 within the
Jacobian's accuracy; with conserved quantities declared, as many singular directions as there are
conserved quantities are expected and the minimum-norm step along the family of fixed points is
taken instead), ``LEFT_DOMAIN`` (a held quantity cannot be met, or the bounds cannot be kept),
``NOT_PERIODIC`` (converged, but the full state does not come back: for the runner's
fixed-energy map, a slow high apex whose stance throws the body backwards, ``body_vx`` returning
reversed, is a fixed point of ``y -> P(y)`` and no gait).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import (
    LEFT_DOMAIN,
    NO_CONVERGENCE,
    NOT_PERIODIC,
    OK,
    SINGULAR,
    STATUS_NAMES,
    STRIDE_FAILED,
    GaitError,
)
from .jacobians import Evaluation, JacobianEvaluation, analytic_jacobian
from .multipliers import DEFAULT_MARGIN, Floquet, floquet, format_multiplier
from .returnmap import ReturnMap

__all__ = ["NewtonOptions", "FixedPoint", "find_fixed_point", "find_fixed_points"]


@dataclass(frozen=True)
class NewtonOptions:
    """Settings of the Newton iteration (module docstring).

    Parameters
    ----------
    xtol : float, optional
        Convergence on the scaled step; default ``max(1e-10, 100 stride_tol)``.
    max_iter : int
        Newton steps accepted before ``NO_CONVERGENCE``.
    max_halvings : int
        Backtracking halvings of one step.
    singular_tol : float, optional
        ``I - J`` is singular below this smallest singular value; default
        ``10 stride_tol ** (2/3)`` (ten times the finite-difference Jacobian's accuracy).
    margin : float
        Stability margin (:mod:`gaits.multipliers`).
    trivial_tol : float
        How close to 1 a conserved quantity's multiplier must be to be named trivial.
    richardson : bool
        At a converged point, take the Jacobian once more with half the steps (``2 n + 1``
        more strides) and extrapolate, ``(4 J(h/2) - J(h)) / 3``: error ``O(h^4)`` instead of
        ``O(h^2)`` (module docstring); ``|J(h) - J(h/2)| / 3`` is reported as the Jacobian's
        error estimate. Ignored with an analytic Jacobian, and where the map's
        ``multiplier_jacobian`` gives the converged point's Jacobian.
    closure_tol : float
        At a converged point every coordinate that is not ignored (the held and section ones
        too) must come back to within ``closure_tol * max(1, |x|)``; else ``NOT_PERIODIC``.
    """

    xtol: float | None = None
    max_iter: int = 30
    max_halvings: int = 8
    singular_tol: float | None = None
    margin: float = DEFAULT_MARGIN
    trivial_tol: float = 1e-4
    richardson: bool = True
    closure_tol: float = 1e-6

    def resolved(self, rmap: ReturnMap) -> "NewtonOptions":
        xtol = self.xtol if self.xtol is not None else max(1e-10, 100.0 * rmap.stride_tol)
        stol = (self.singular_tol if self.singular_tol is not None
                else 10.0 * rmap.stride_tol ** (2.0 / 3.0))
        if not (xtol > 0 and stol > 0 and self.max_iter >= 1 and self.max_halvings >= 0):
            raise GaitError(f"Newton options out of range: {self}")
        return NewtonOptions(float(xtol), int(self.max_iter), int(self.max_halvings),
                             float(stol), float(self.margin), float(self.trivial_tol),
                             bool(self.richardson), float(self.closure_tol))


@dataclass(frozen=True, repr=False, eq=False)
class FixedPoint:
    """One fixed point of a return map (or why there is none from this guess).

    Attributes
    ----------
    status : int
        0 (``OK``) where Newton converged; see :mod:`gaits.errors`.
    message : str
        Empty where ok, else the reason.
    state_names, reduced_names, param_names : tuple of str
    params : ndarray, shape (n_params,)
    state : ndarray, shape (n_states,)
        The full state on the section at the fixed point (NaN where it failed).
    period : float
        The time from one section crossing to the next.
    advance : dict
        Ignored coordinate -> its advance over the stride (the stride length).
    jacobian : ndarray, shape (n_reduced, n_reduced)
    floquet : Floquet or None
    iterations, strides : int
        Newton steps taken, and strides evaluated (``2 n + 1`` per round and point, ``1`` with an
        analytic Jacobian; neighbours outside the bounds are counted though not run).
    step : float
        The last Newton step (scaled infinity norm).
    residual : float
        ``|P(z) - z|`` at the fixed point (scaled 2-norm).
    one_sided : bool
        The Jacobian used a one-sided difference somewhere.
    guess, last : ndarray, shape (n_reduced,)
        The initial guess and the last accepted iterate.
    held : dict
        Held quantity -> the value held.
    jacobian_error : float
        Estimated error of the Jacobian's entries (Richardson; NaN when not estimated).
    jacobian_source : str
        Where the fixed point's Jacobian (and so its multipliers) came from:
        ``"richardson"`` (extrapolated central differences of strides, the default),
        ``"differences"`` (plain central differences: one-sided somewhere, or Richardson
        off), ``"variational"`` (the map's ``multiplier_jacobian``) or ``"analytic"`` (its
        ``jacobian``).
    """

    status: int
    message: str
    state_names: tuple
    reduced_names: tuple
    param_names: tuple
    params: np.ndarray
    state: np.ndarray
    period: float
    advance: dict
    jacobian: np.ndarray
    floquet: Floquet | None
    iterations: int
    strides: int
    step: float
    residual: float
    one_sided: bool
    guess: np.ndarray
    last: np.ndarray
    held: dict
    jacobian_error: float = math.nan
    jacobian_source: str = "differences"

    @property
    def ok(self) -> bool:
        return self.status == OK

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status, str(self.status))

    @property
    def z(self) -> np.ndarray:
        """The fixed point's reduced coordinates."""
        return np.array([self.state[self.state_names.index(n)] for n in self.reduced_names])

    @property
    def multipliers(self) -> np.ndarray:
        return (self.floquet.multipliers if self.floquet is not None
                else np.full(len(self.reduced_names), np.nan + 0j))

    @property
    def max_multiplier(self) -> float:
        return self.floquet.max_multiplier if self.floquet is not None else math.nan

    @property
    def stable(self) -> bool:
        return bool(self.ok and self.floquet is not None and self.floquet.stable)

    def value(self, name: str) -> float:
        """A state's value at the fixed point, or a parameter's."""
        if name in self.state_names:
            return float(self.state[self.state_names.index(name)])
        if name in self.param_names:
            return float(self.params[self.param_names.index(name)])
        raise GaitError(f"`{name}` is neither a state {list(self.state_names)} nor a parameter "
                        f"{list(self.param_names)}")

    def __repr__(self) -> str:
        head = ", ".join(f"{k}={v:.6g}" for k, v in zip(self.param_names, self.params))
        if not self.ok:
            return (f"FixedPoint({self.status_name}: {self.message}"
                    + (f"; {head}" if head else "") + ")")
        coords = ", ".join(f"{n}={self.state[self.state_names.index(n)]:.10g}"
                           for n in self.reduced_names)
        adv = "".join(f", {k} advance {v:.6g}" for k, v in self.advance.items())
        verdict = "stable" if self.stable else "unstable"
        return (f"FixedPoint({coords}, period={self.period:.6g}{adv}, multipliers "
                f"[{self.floquet.describe(6)}], max |mu|={self.max_multiplier:.6g} {verdict}, "
                f"{self.iterations} iterations, {self.strides} strides"
                + (f"; {head}" if head else "") + ")")


def find_fixed_point(rmap: ReturnMap, guess=None, params=None, *,
                     options: NewtonOptions | None = None, **kw) -> FixedPoint:
    """The fixed point of `rmap` from one guess (None: `rmap.x_ref`) at one parameter row.

    Parameters
    ----------
    rmap : ReturnMap
    guess : array_like, shape (n_reduced,) or (n_states,), optional
    params : array_like, shape (n_params,), optional
        Default: ``rmap.params``.
    options : NewtonOptions, optional
        Or its fields as keywords.
    """
    return find_fixed_points(rmap, guess, params, options=options, **kw)[0]


def _step_rows(A, F, singular_tol, n_conserved):
    """Newton steps ``A delta = F`` for stacked rows; minimum-norm over up to `n_conserved`
    singular directions. Returns (delta, singular mask, smallest singular value)."""
    B, n, _ = A.shape
    if n == 1:  # one coordinate (a fixed-energy apex map): no SVD needed
        a = A[:, 0, 0]
        smin = np.abs(a)
        small = smin <= singular_tol
        singular = small & (n_conserved < 1)
        # F / a where a is not small (no warning), 0 where it is
        delta = np.divide(F[:, 0], a, out=np.zeros(B), where=~small)[:, None]
        delta[singular] = np.nan
        return delta, singular, smin
    sv = np.linalg.svd(A, compute_uv=False)
    smin = sv[:, -1]
    n_small = np.sum(sv <= singular_tol, axis=1)
    singular = n_small > n_conserved
    delta = np.full((B, n), np.nan)
    regular = (n_small == 0) & ~singular
    if regular.any():
        delta[regular] = np.linalg.solve(A[regular], F[regular][..., None])[..., 0]
    family = (n_small > 0) & ~singular
    for i in np.flatnonzero(family):
        U, s, Vt = np.linalg.svd(A[i])
        keep = s > singular_tol
        delta[i] = Vt[keep].T @ ((U[:, keep].T @ F[i]) / s[keep])
    return delta, singular, smin


def _split(je: JacobianEvaluation, m: int):
    """A JacobianEvaluation of stacked points as two: rows ``[:m]`` and ``[m:]``."""
    out = []
    for sl in (slice(None, m), slice(m, None)):
        b = je.base
        base = Evaluation(b.z[sl], b.z_next[sl], b.X[sl], b.X_next[sl], b.period[sl],
                          b.status[sl], b.stride_status[sl], tuple(b.messages[sl]))
        out.append(JacobianEvaluation(base, je.jacobian[sl], je.ok[sl], je.one_sided[sl],
                                      tuple(je.messages[sl]), je.strides))
    return out


def find_fixed_points(rmap: ReturnMap, guess=None, params=None, *,
                      options: NewtonOptions | None = None, **kw) -> list:
    """Fixed points for a batch: one Newton per row of `guess` / `params`, iterated in lockstep.

    Parameters
    ----------
    rmap : ReturnMap
    guess : array_like, shape (B, n_reduced) or (B, n_states), optional
        One row is repeated for every parameter row; None: `rmap.x_ref`.
    params : array_like, shape (B, n_params), optional
        One row is repeated for every guess; None: `rmap.params`.
    options : NewtonOptions, optional
        Or its fields as keywords (``xtol=1e-9``).

    Returns
    -------
    list of FixedPoint
        In row order; every row has a status (0 where it converged).

    Each round evaluates every unfinished row's candidate together: one call of the stride
    function with ``(2 n + 1)`` strides per row.
    """
    if options is None:
        options = NewtonOptions(**kw)
    elif kw:
        raise GaitError(f"give `options` or keywords {sorted(kw)}, not both")
    opt = options.resolved(rmap)
    Z0 = rmap.guess_rows(guess)
    P = rmap.param_rows(params)
    B = max(Z0.shape[0], P.shape[0])
    Z0 = rmap.guess_rows(Z0, B)
    P = rmap.param_rows(P, B)
    n, ns = rmap.n_reduced, rmap.n_states
    scale = rmap.scale_vector
    n_cons = len(rmap.conserved)
    per_eval = 1 if rmap.jacobian is not None else 2 * n + 1

    z = Z0.copy()
    cand = Z0.copy()
    delta = np.zeros((B, n))
    lam = np.ones(B)
    have = np.zeros(B, dtype=bool)
    fnorm = np.full(B, np.inf)
    done = np.zeros(B, dtype=bool)
    status = np.full(B, OK, dtype=np.int64)
    msgs = [""] * B
    iters = np.zeros(B, dtype=np.int64)
    strides = np.zeros(B, dtype=np.int64)
    halv = np.zeros(B, dtype=np.int64)
    last_step = np.full(B, np.nan)
    Xs = np.full((B, ns), np.nan)
    Xn = np.full((B, ns), np.nan)
    per = np.full(B, np.nan)
    Jac = np.full((B, n, n), np.nan)
    onesided = np.zeros(B, dtype=bool)
    cand_fail = [""] * B
    cand_status = np.zeros(B, dtype=np.int64)

    bad_guess = ~rmap.in_bounds(Z0) | ~np.all(np.isfinite(Z0), axis=1)
    for i in np.flatnonzero(bad_guess):
        done[i], status[i] = True, LEFT_DOMAIN
        msgs[i] = "the initial guess is outside the bounds or not finite: " + ", ".join(
            f"{nm}={v:.6g}" for nm, v in zip(rmap.reduced_names, Z0[i]))

    def fail(i, code, text):
        done[i], status[i], msgs[i] = True, code, text

    def next_candidate(i):
        """Halve lam until z + lam delta is inside the bounds; False if it cannot be."""
        while True:
            c = z[i] + lam[i] * delta[i]
            if (np.isfinite(c).all() if unbounded
                    else rmap.in_bounds(c[None, :])[0] and np.isfinite(c).all()):
                cand[i] = c
                return True
            halv[i] += 1
            lam[i] *= 0.5
            if halv[i] > opt.max_halvings:
                worst = int(np.argmax(np.maximum(rmap.lower_bounds - (z[i] + delta[i]),
                                                 (z[i] + delta[i]) - rmap.upper_bounds)))
                nm = rmap.reduced_names[worst]
                fail(i, LEFT_DOMAIN, f"the Newton step leaves the bounds of `{nm}` "
                                     f"({rmap.lower_bounds[worst]:g}, "
                                     f"{rmap.upper_bounds[worst]:g}) from {nm}="
                                     f"{z[i, worst]:.6g} even when shortened {opt.max_halvings} "
                                     "times")
                return False

    targets = rmap.held_targets(P) if rmap.hold else np.zeros((B, 0))
    unbounded = rmap._unbounded
    eye = np.eye(n)[None, :, :]
    noise_factor = 100.0 * rmap.stride_tol
    # Richardson's half-step Jacobian is taken with the evaluation that will, by the last
    # step's size, be the final one (quadratic convergence: a step below 1e-2 sqrt(xtol)
    # leaves one below xtol): one call of the stride function fewer per fixed point
    fd_rich = opt.richardson and rmap.jacobian is None
    # the converged points' Jacobian from the multiplier Jacobian (Richardson only where it fails)
    var_mult = rmap.multiplier_jacobian is not None and rmap.jacobian is None
    predict = 1e-2 * math.sqrt(opt.xtol)
    half_J = np.full((B, n, n), np.nan)
    half_at = np.full((B, n), np.nan)  # where half_J was taken (NaN: not taken)
    while not done.all():
        rows = np.flatnonzero(~done)
        # every row still iterating (always so for one point): slices, not gathers
        sel = slice(None) if rows.size == B else rows
        pre = rows[last_step[sel] <= predict] if fd_rich and not var_mult else rows[:0]
        # the held coordinates start from the last accepted iterate's (x_ref's at first)
        if pre.size:
            zr, zp = cand[rows], cand[pre]
            both = rmap.evaluate_with_jacobian(
                np.vstack([zr, zp]), np.vstack([P[rows], P[pre]]),
                steps=np.vstack([rmap.fd_steps(zr), 0.5 * rmap.fd_steps(zp)]),
                finite_differences=True, targets=np.vstack([targets[rows], targets[pre]]),
                start=np.vstack([Xs[rows], Xs[pre]]) if rmap.hold else None)
            je, jh = _split(both, rows.size)
            good = jh.ok & ~jh.one_sided
            half_J[pre[good]] = jh.jacobian[good]
            half_at[pre[good]] = zp[good]
            strides[pre] += per_eval
        else:
            je = rmap.evaluate_with_jacobian(cand[sel], P[sel], targets=targets[sel],
                                             start=Xs[sel] if rmap.hold else None)
        strides[sel] += per_eval
        c_r = cand[sel]
        s_c = np.maximum(np.abs(c_r), scale)
        Fc = je.base.z_next - c_r
        q = Fc / s_c  # s_c > 0: no warning (NaN where a stride failed)
        nc = np.sqrt((q * q).sum(axis=1))  # np.linalg.norm(q, axis=1)
        noise = noise_factor * np.sqrt((s_c * s_c).sum(axis=1))
        accept_rows = []
        je_ok = je.ok.tolist()
        nc_l = nc.tolist()
        for k, i in enumerate(rows.tolist()):
            okc = je_ok[k] and math.isfinite(nc_l[k])
            if not okc:
                bstat = int(je.base.status[k])
                cand_status[i] = bstat if bstat != OK else STRIDE_FAILED
                cand_fail[i] = je.messages[k] or je.base.messages[k] or "the Jacobian failed"
            if not have[i]:
                if not okc:
                    fail(i, int(cand_status[i]), "at the initial guess: " + cand_fail[i])
                    continue
                accept_rows.append(k)
                continue
            if okc and (nc_l[k] <= (1.0 - 1e-4 * lam[i]) * fnorm[i] or nc_l[k] <= noise[k]):
                accept_rows.append(k)
                continue
            halv[i] += 1
            lam[i] *= 0.5
            if halv[i] > opt.max_halvings:
                if cand_fail[i] and not okc:
                    code = int(cand_status[i])
                    fail(i, code, f"every trial point along the Newton step failed "
                                  f"({opt.max_halvings} halvings); the last: {cand_fail[i]}")
                else:
                    fail(i, NO_CONVERGENCE, f"no step along the Newton direction reduced the "
                                            f"residual {fnorm[i]:.3g} ({opt.max_halvings} "
                                            f"halvings, {iters[i]} iterations)")
                continue
            next_candidate(i)
        if not accept_rows:
            continue
        if len(accept_rows) == rows.size:  # every row accepted: slices, not gathers
            acc, ia = slice(None), sel
            ia_list = rows.tolist()
        else:
            acc = np.array(accept_rows, dtype=int)
            ia = rows[acc]
            ia_list = ia.tolist()
        z[ia] = cand[ia]
        have[ia] = True
        halv[ia] = 0
        fnorm[ia] = nc[acc]
        base = je.base
        Xs[ia], Xn[ia], per[ia] = base.X[acc], base.X_next[acc], base.period[acc]
        Ja = je.jacobian[acc]
        Jac[ia] = Ja
        onesided[ia] = je.one_sided[acc]
        F = Fc[acc]
        A = eye - Ja
        d, singular, smin = _step_rows(A, F, opt.singular_tol, n_cons)
        s_a = s_c[acc]
        stepn = (np.abs(d) / s_a).max(axis=1)  # s_a > 0: no warning
        stepn_l = stepn.tolist()
        singular_l = singular.tolist()
        for k, i in enumerate(ia_list):
            if singular_l[k]:
                mus = np.linalg.eigvals(Jac[i])
                near = mus[np.argmin(np.abs(mus - 1.0))]
                fail(i, SINGULAR, f"I - DP is singular (smallest singular value {smin[k]:.2g} <= "
                                  f"{opt.singular_tol:.2g}): the multiplier "
                                  f"{format_multiplier(near, 8)} is 1 within the Jacobian's "
                                  "accuracy (a fold, or a conserved quantity neither held nor "
                                  "declared conserved)")
                continue
            last_step[i] = stepn_l[k]
            if stepn_l[k] <= opt.xtol:
                done[i] = True
                continue
            if iters[i] >= opt.max_iter:
                fail(i, NO_CONVERGENCE, f"Newton did not converge in {opt.max_iter} iterations "
                                        f"(last step {stepn_l[k]:.3g}, residual {fnorm[i]:.3g})")
                continue
            iters[i] += 1
            delta[i] = d[k]
            lam[i] = 1.0
            next_candidate(i)

    # a fixed point of the reduced map must be a periodic orbit: the held and section
    # coordinates come back too
    keep = np.array([k for k, nm in enumerate(rmap.state_names) if nm not in rmap.ignore],
                    dtype=int)
    for i in np.flatnonzero(status == OK):
        gap = np.abs(Xn[i, keep] - Xs[i, keep]) / np.maximum(1.0, np.abs(Xs[i, keep]))
        worst = int(np.argmax(gap))
        if gap[worst] > opt.closure_tol:
            c = keep[worst]
            fail(i, NOT_PERIODIC,
                 f"a fixed point of the map is no periodic orbit: `{rmap.state_names[c]}` comes "
                 f"back as {Xn[i, c]:.10g}, not {Xs[i, c]:.10g} (the stride leaves the branch "
                 "the hold or section assumes); at " + ", ".join(
                     f"{nm}={v:.10g}" for nm, v in zip(rmap.reduced_names, z[i])))
    # multipliers of the converged points
    conv = np.flatnonzero(status == OK)
    jac_err = np.full(B, np.nan)
    source = np.array(["analytic" if rmap.jacobian is not None else "differences"] * B,
                      dtype=object)
    var_done = np.zeros(B, dtype=bool)
    if conv.size and var_mult:
        ve = analytic_jacobian(rmap, z[conv], P[conv], targets[conv],
                               Xs[conv] if rmap.hold else None,
                               jacobian=rmap.multiplier_jacobian)
        strides[conv] += 1
        good = ve.ok & np.all(np.isfinite(ve.jacobian), axis=(1, 2))
        Jac[conv[good]] = ve.jacobian[good]
        var_done[conv[good]] = True
        source[conv[good]] = "variational"
    if conv.size and fd_rich:
        central = conv[~onesided[conv] & ~var_done[conv]]
        taken = np.all(half_at[central] == z[central], axis=1)
        todo = central[~taken]
        if todo.size:
            zc = z[todo]
            half = rmap.evaluate_with_jacobian(zc, P[todo], steps=0.5 * rmap.fd_steps(zc),
                                               finite_differences=True,
                                               targets=targets[todo],
                                               start=Xs[todo] if rmap.hold else None)
            strides[todo] += per_eval
            good = half.ok & ~half.one_sided
            half_J[todo[good]] = half.jacobian[good]
            half_at[todo[good]] = zc[good]
        g = central[np.all(half_at[central] == z[central], axis=1)]
        if g.size:
            Jh = half_J[g]
            jac_err[g] = np.max(np.abs(Jh - Jac[g]), axis=(1, 2)) / 3.0
            Jac[g] = (4.0 * Jh - Jac[g]) / 3.0
            source[g] = "richardson"
    grads = rmap.conserved_gradients(z[conv], P[conv]) if conv.size and n_cons else {}
    out = []
    ci = {int(i): k for k, i in enumerate(conv)}
    ign = [rmap.state_index(nm) for nm in rmap.ignore]
    nan_state = np.full(ns, np.nan)
    for i in range(B):
        held = {h.name: float(targets[i, j]) for j, h in enumerate(rmap.hold)}
        if status[i] == OK:
            fl = floquet(Jac[i], conserved={k: g[ci[i]] for k, g in grads.items()},
                         margin=opt.margin, trivial_tol=opt.trivial_tol)
            adv = {nm: float(Xn[i, c] - Xs[i, c]) for nm, c in zip(rmap.ignore, ign)}
            out.append(FixedPoint(OK, "", rmap.state_names, rmap.reduced_names,
                                  rmap.param_names, P[i].copy(), Xs[i].copy(), float(per[i]),
                                  adv, Jac[i].copy(), fl, int(iters[i]), int(strides[i]),
                                  float(last_step[i]), float(fnorm[i]), bool(onesided[i]),
                                  Z0[i].copy(), z[i].copy(), held, float(jac_err[i]),
                                  str(source[i])))
        else:
            out.append(FixedPoint(int(status[i]), msgs[i], rmap.state_names, rmap.reduced_names,
                                  rmap.param_names, P[i].copy(), nan_state.copy(), math.nan,
                                  {nm: math.nan for nm in rmap.ignore},
                                  np.full((n, n), np.nan), None, int(iters[i]),
                                  int(strides[i]), float(last_step[i]), float(fnorm[i]),
                                  bool(onesided[i]), Z0[i].copy(), z[i].copy(), held))
    return out
