"""The map's Jacobian: central differences of whole strides in one batch, or a full-state
Jacobian reduced through the holds; and the result types of evaluating the map.

See :mod:`gaits.returnmap` for the method (step sizes, one-sided fallbacks, the reduction
``DP = Phi[red, :] @ dX/dz`` with ``ds/dz = -(dh/ds)^-1 dh/dz`` for the held coordinates).
These functions take the :class:`gaits.ReturnMap` as their first argument; its methods of the
same names call them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import OK, STRIDE_FAILED, GaitError

__all__ = ["Evaluation", "JacobianEvaluation", "evaluate_with_jacobian", "hold_jacobian",
           "analytic_jacobian", "conserved_gradients"]


@dataclass(frozen=True)
class Evaluation:
    """The return map at a batch of points.

    Attributes
    ----------
    z, z_next : ndarray, shape (B, n_reduced)
    X, X_next : ndarray, shape (B, n_states)
        The assembled start on the section and the stride's end (NaN where not reached).
    period : ndarray, shape (B,)
    status : ndarray of int, shape (B,)
        :data:`gaits.errors.OK`, ``STRIDE_FAILED`` or ``LEFT_DOMAIN``.
    stride_status : ndarray of int, shape (B,)
        The stride function's own status (0 where it was not called).
    messages : tuple of str
        Empty where ok.
    """

    z: np.ndarray
    z_next: np.ndarray
    X: np.ndarray
    X_next: np.ndarray
    period: np.ndarray
    status: np.ndarray
    stride_status: np.ndarray
    messages: tuple

    @property
    def ok(self) -> np.ndarray:
        return self.status == OK

    @property
    def residual(self) -> np.ndarray:
        """``z_next - z``, shape (B, n_reduced)."""
        return self.z_next - self.z


@dataclass(frozen=True)
class JacobianEvaluation:
    """The map and its Jacobian at a batch of points.

    Attributes
    ----------
    base : Evaluation
    jacobian : ndarray, shape (B, n_reduced, n_reduced)
        ``DP`` (NaN where it could not be formed).
    ok : ndarray of bool, shape (B,)
        The base point and the Jacobian are usable.
    one_sided : ndarray of bool, shape (B,)
        Some column fell back to a one-sided difference.
    messages : tuple of str
    strides : int
        Strides evaluated.
    """

    base: Evaluation
    jacobian: np.ndarray
    ok: np.ndarray
    one_sided: np.ndarray
    messages: tuple
    strides: int


_SIGNS: dict = {}


def _signs(n: int) -> np.ndarray:
    """``(2 n + 1, n)``: the rows 0, then e_j, then -e_j (the central differences' points)."""
    e = _SIGNS.get(n)
    if e is None:
        e = _SIGNS[n] = np.concatenate((np.zeros((1, n)), np.eye(n), -np.eye(n)))
        e.flags.writeable = False
    return e


def evaluate_with_jacobian(rmap, Z, P=None, *, steps=None, finite_differences: bool = False,
                           targets=None, start=None) -> JacobianEvaluation:
    """The map and ``DP`` at every row of `Z`: ``2 n_reduced + 1`` strides per row in one call
    (or one call of `jacobian` when given and `finite_differences` is false).

    `steps` (``(B, n_reduced)``) overrides the central-difference steps :meth:`fd_steps`;
    `targets` and `start` (per row of `Z`) are passed to :meth:`assemble`.
    """
    Z = np.asarray(Z, dtype=float)
    if Z.ndim == 1:
        Z = Z[None, :]
    B, n = Z.shape
    P = rmap.param_rows(P, B)
    if rmap.jacobian is not None and not finite_differences:
        return analytic_jacobian(rmap, Z, P, targets, start)
    if steps is None:
        H = rmap.fd_steps(Z)
    else:
        H = np.asarray(steps, dtype=float)
        if H.shape != Z.shape:
            H = np.broadcast_to(H, Z.shape)
    k = 2 * n + 1
    # blocks of B rows: the points, then + h_j e_j for every j, then - h_j e_j (z + 1 h,
    # z + (-1) h and z + 0 h are exactly z + h, z - h and z)
    Zall = (Z[None, :, :] + _signs(n)[:, None, :] * H[None, :, :]).reshape(k * B, n)
    Pall = np.concatenate((P,) * k)  # np.tile(P, (k, 1)), without its Python-level overhead
    T = None if targets is None else np.concatenate((np.asarray(targets, float),) * k)
    S = None if start is None else np.concatenate((np.asarray(start, float),) * k)
    # perturbed points outside the bounds are not evaluated (their side is one-sided)
    inside = rmap.in_bounds(Zall)
    inside[:B] = True
    if inside.all():
        ev = rmap.evaluate(Zall, Pall, targets=T, start=S)
        full_next, full_ok = ev.z_next, ev.ok
    else:
        ev = rmap.evaluate(Zall[inside], Pall[inside],
                           targets=None if T is None else T[inside],
                           start=None if S is None else S[inside])
        full_next = np.full((Zall.shape[0], n), np.nan)
        full_ok = np.zeros(Zall.shape[0], dtype=bool)
        full_next[inside] = ev.z_next
        full_ok[inside] = ev.ok
    base = Evaluation(ev.z[:B], ev.z_next[:B], ev.X[:B], ev.X_next[:B], ev.period[:B],
                      ev.status[:B], ev.stride_status[:B], tuple(ev.messages[:B]))
    if full_ok.all():  # every stride ran: plain central differences, no bookkeeping
        R = full_next.reshape(k, B, n)
        J = np.transpose((R[1:1 + n] - R[1 + n:]) / (2.0 * H.T)[:, :, None], (1, 2, 0))
        return JacobianEvaluation(base, J, np.ones(B, dtype=bool), np.zeros(B, dtype=bool),
                                  base.messages, int(k * B))
    J = np.full((B, n, n), np.nan)
    ok = base.ok.copy()
    one_sided = np.zeros(B, dtype=bool)
    msgs = list(base.messages)
    z0 = base.z_next
    for j in range(n):
        sp = slice(B * (1 + j), B * (2 + j))
        sm = slice(B * (1 + n + j), B * (2 + n + j))
        okp, okm = full_ok[sp], full_ok[sm]
        zp, zm = full_next[sp], full_next[sm]
        h = H[:, j][:, None]
        both = okp & okm
        col = np.where(both[:, None], (zp - zm) / (2.0 * h),
                       np.where(okp[:, None], (zp - z0) / h, (z0 - zm) / h))
        J[:, :, j] = col
        one_sided |= ok & (okp ^ okm)
        none = ok & ~okp & ~okm
        for i in np.flatnonzero(none):
            msgs[i] = (f"the Jacobian cannot be formed: both strides {rmap._reduced[j]} "
                       f"+/- {H[i, j]:.3g} failed or left the bounds")
        ok &= ~none
    J[~ok] = np.nan
    return JacobianEvaluation(base, J, ok, one_sided, tuple(msgs), int(inside.sum()))

def hold_jacobian(rmap, X, P):
    """``dX/dz`` at assembled states (B, n_states, n_reduced): identity on the reduced
    coordinates, ``-(dh/ds)^-1 dh/dz`` on the held ones, zero elsewhere."""
    B = X.shape[0]
    n, m = rmap.n_reduced, len(rmap.hold)
    E = np.zeros((B, rmap.n_states, n))
    E[:, rmap._red_idx, np.arange(n)] = 1.0
    if not m:
        return E
    Hz = np.empty((B, m, n))
    Hs = np.empty((B, m, m))

    def grad(col, out_slice):
        d = 1e-6 * np.maximum(1.0, np.abs(X[:, col]))
        Xp, Xm = X.copy(), X.copy()
        Xp[:, col] += d
        Xm[:, col] -= d
        for i, h in enumerate(rmap.hold):
            out_slice[:, i] = (np.asarray(h.fn(Xp, P), float).reshape(-1)
                               - np.asarray(h.fn(Xm, P), float).reshape(-1)) / (2 * d)

    for j, col in enumerate(rmap._red_idx):
        grad(col, Hz[:, :, j])
    for j, col in enumerate(rmap._hold_idx):
        grad(col, Hs[:, :, j])
    with np.errstate(all="ignore"):
        dsdz = -np.linalg.solve(Hs, Hz)
    E[:, rmap._hold_idx, :] = dsdz
    return E

def analytic_jacobian(rmap, Z, P, targets=None, start=None, jacobian=None
                      ) -> JacobianEvaluation:
    """The map and ``DP`` from a full-state stride Jacobian: `jacobian` (default
    ``rmap.jacobian``; Newton passes ``rmap.multiplier_jacobian`` at converged points)."""
    fn = rmap.jacobian if jacobian is None else jacobian
    B, n = Z.shape
    X, status, msgs = rmap.assemble(Z, P, targets, start)
    X_next = np.full_like(X, np.nan)
    period = np.full(B, np.nan)
    sstat = np.zeros(B, dtype=np.int64)
    J = np.full((B, n, n), np.nan)
    go = np.flatnonzero(status == OK)
    if go.size:
        out = fn(X[go], P[go])
        try:
            xn, Phi, per, st = out
        except (TypeError, ValueError):
            raise GaitError("`jacobian` must return (X_next, Phi, period, status)") from None
        xn = np.asarray(xn, float)
        Phi = np.asarray(Phi, float)
        per = np.asarray(per, float).reshape(-1)
        st = np.asarray(st).reshape(-1).astype(np.int64)
        if xn.shape != X[go].shape or Phi.shape != (go.size, rmap.n_states, rmap.n_states):
            raise GaitError(f"`jacobian` returned X_next {xn.shape} and Phi {Phi.shape} for "
                            f"{go.size} strides of {rmap.n_states} states")
        X_next[go], period[go], sstat[go] = xn, per, st
        E = hold_jacobian(rmap, X[go], P[go])
        DP = np.einsum("bij,bjk->bik", Phi[:, rmap._red_idx, :], E)
        J[go] = DP
        for k, g in enumerate(go):
            if st[k] != 0:
                status[g] = STRIDE_FAILED
                msgs[g] = f"stride failed: {rmap.message(st[k])} (status {int(st[k])})"
            elif not (np.all(np.isfinite(xn[k])) and np.all(np.isfinite(DP[k]))):
                status[g] = STRIDE_FAILED
                msgs[g] = "`jacobian` returned non-finite values with status 0"
    bad = status != OK
    X_next[bad] = np.nan
    period[bad] = np.nan
    J[bad] = np.nan
    base = Evaluation(Z, rmap.reduce(X_next), X, X_next, period, status, sstat, tuple(msgs))
    return JacobianEvaluation(base, J, ~bad, np.zeros(B, dtype=bool), tuple(msgs), B)

def conserved_gradients(rmap, Z, P) -> dict:
    """The gradient of every conserved quantity with respect to the reduced coordinates
    (through `assemble`, so held coordinates follow), ``name -> (B, n_reduced)``."""
    if not rmap.conserved:
        return {}
    Z = np.asarray(Z, float)
    B, n = Z.shape
    P = rmap.param_rows(P, B)
    T = rmap.held_targets(P) if rmap.hold else None
    H = 1e-6 * np.maximum(np.abs(Z), rmap._scale)
    out = {k: np.zeros((B, n)) for k in rmap.conserved}
    for j in range(n):
        Zp, Zm = Z.copy(), Z.copy()
        Zp[:, j] += H[:, j]
        Zm[:, j] -= H[:, j]
        Xp = rmap.assemble(Zp, P, T)[0]
        Xm = rmap.assemble(Zm, P, T)[0]
        for k, fn in rmap.conserved.items():
            out[k][:, j] = (np.asarray(fn(Xp, P), float).reshape(-1)
                            - np.asarray(fn(Xm, P), float).reshape(-1)) / (2 * H[:, j])
    return out
