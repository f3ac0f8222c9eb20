"""Levenberg-Marquardt least squares for the assembly of a mechanism, without scipy.

Reading a model with closed loops solves its loop equations for a reference
configuration (:meth:`mechanisms.numeric.NumericKinematics.solve`). That solve takes
milliseconds; importing ``scipy.optimize`` for it took 0.3-0.6 s, a quarter of
``bondleg equations``. :func:`levenberg_marquardt` is the algorithm scipy runs there
(``least_squares(method="lm")``, which calls MINPACK's ``lmder``): Moré's trust-region
form of Levenberg-Marquardt, with a QR factorisation with column pivoting of the
Jacobian, the Levenberg-Marquardt parameter found by Moré's iteration, and the damped
system solved by Givens rotations, in the same steps and with the same tests, so that
from the same start it follows the same path and finds the same solution (the branch
of a loop that the start leads to; ``tests/mechanisms/test_levmar.py`` compares them).

Reference: J. J. Moré, "The Levenberg-Marquardt algorithm: implementation and theory",
in Numerical Analysis, Lecture Notes in Mathematics 630, Springer (1978), 105-116.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["levenberg_marquardt"]

_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)


def _norm(v) -> float:
    return math.sqrt(float(np.dot(v, v)))


def _qr_pivoted(a):
    """Householder QR of `a` (m x n, m >= n) with column pivoting, in place.

    Returns ``(perm, rdiag, acnorm)``: `a` holds R above its diagonal and the
    Householder vectors on and below it; ``rdiag`` is R's diagonal, ``acnorm`` the
    column norms of the input, ``perm[j]`` the input column in position ``j``.
    """
    m, n = a.shape
    acnorm = np.sqrt(np.sum(a * a, axis=0))
    rdiag = acnorm.copy()
    wa = acnorm.copy()
    perm = np.arange(n)
    for j in range(min(m, n)):
        kmax = j
        for k in range(j, n):
            if rdiag[k] > rdiag[kmax]:
                kmax = k
        if kmax != j:
            a[:, [j, kmax]] = a[:, [kmax, j]]
            rdiag[kmax] = rdiag[j]
            wa[kmax] = wa[j]
            perm[j], perm[kmax] = perm[kmax], perm[j]
        ajnorm = _norm(a[j:, j])
        if ajnorm != 0.0:
            if a[j, j] < 0.0:
                ajnorm = -ajnorm
            a[j:, j] /= ajnorm
            a[j, j] += 1.0
            for k in range(j + 1, n):
                s = float(np.dot(a[j:, j], a[j:, k]))
                a[j:, k] -= (s / a[j, j]) * a[j:, j]
                if rdiag[k] != 0.0:
                    t = a[j, k] / rdiag[k]
                    rdiag[k] *= math.sqrt(max(0.0, 1.0 - t * t))
                    if 0.05 * (rdiag[k] / wa[k]) ** 2 <= _EPS:
                        rdiag[k] = _norm(a[j + 1:, k])
                        wa[k] = rdiag[k]
        rdiag[j] = -ajnorm
    return perm, rdiag, acnorm


def _solve_damped(r, perm, d, qtb, sdiag):
    """Solve ``[A; D] x = [b; 0]`` in the least-squares sense given ``A P = Q R``
    (R in the upper triangle of `r`, ``qtb`` = first n of ``Q^T b``, ``D = diag(d)``).

    Givens rotations reduce ``[R; P^T D P]`` to a triangle S: its diagonal goes to
    `sdiag`, its strict upper part to the strict lower triangle of `r` (transposed);
    R's upper triangle is kept. Returns x.
    """
    n = r.shape[1]
    x = np.empty(n)
    wa = np.array(qtb[:n], dtype=float)
    for j in range(n):
        r[j:, j] = r[j, j:]
        x[j] = r[j, j]
    for j in range(n):
        dj = d[perm[j]]
        if dj != 0.0:
            sdiag[j:] = 0.0
            sdiag[j] = dj
            qtbpj = 0.0
            for k in range(j, n):
                if sdiag[k] == 0.0:
                    continue
                if abs(r[k, k]) < abs(sdiag[k]):
                    cot = r[k, k] / sdiag[k]
                    sn = 0.5 / math.sqrt(0.25 + 0.25 * cot * cot)
                    cs = sn * cot
                else:
                    tn = sdiag[k] / r[k, k]
                    cs = 0.5 / math.sqrt(0.25 + 0.25 * tn * tn)
                    sn = cs * tn
                r[k, k] = cs * r[k, k] + sn * sdiag[k]
                t = cs * wa[k] + sn * qtbpj
                qtbpj = -sn * wa[k] + cs * qtbpj
                wa[k] = t
                if k + 1 < n:
                    rk = r[k + 1:, k].copy()
                    sk = sdiag[k + 1:].copy()
                    r[k + 1:, k] = cs * rk + sn * sk
                    sdiag[k + 1:] = -sn * rk + cs * sk
        sdiag[j] = r[j, j]
        r[j, j] = x[j]
    nsing = n
    for j in range(n):
        if sdiag[j] == 0.0 and nsing == n:
            nsing = j
        if nsing < n:
            wa[j] = 0.0
    for j in range(nsing - 1, -1, -1):
        s = float(np.dot(r[j + 1:nsing, j], wa[j + 1:nsing]))
        wa[j] = (wa[j] - s) / sdiag[j]
    out = np.empty(n)
    out[perm] = wa
    return out


def _lm_parameter(r, perm, d, qtb, delta, par):
    """Moré's iteration for the Levenberg-Marquardt parameter: the step x of
    ``min |[A; sqrt(par) D] x - [b; 0]|`` with ``|D x|`` within 10 % of `delta`
    (``par = 0`` when the Gauss-Newton step is already shorter). Returns ``(par, x)``."""
    n = r.shape[1]
    sdiag = np.zeros(n)
    wa1 = np.array(qtb[:n], dtype=float)
    nsing = n
    for j in range(n):
        if r[j, j] == 0.0 and nsing == n:
            nsing = j
        if nsing < n:
            wa1[j] = 0.0
    for j in range(nsing - 1, -1, -1):
        wa1[j] /= r[j, j]
        wa1[:j] -= r[:j, j] * wa1[j]
    x = np.empty(n)
    x[perm] = wa1
    wa2 = d * x
    dxnorm = _norm(wa2)
    fp = dxnorm - delta
    if fp <= 0.1 * delta:
        return 0.0, x
    parl = 0.0
    if nsing >= n:
        wa1 = d[perm] * (wa2[perm] / dxnorm)
        for j in range(n):
            wa1[j] = (wa1[j] - float(np.dot(r[:j, j], wa1[:j]))) / r[j, j]
        t = _norm(wa1)
        parl = ((fp / delta) / t) / t
    wa1 = np.array([float(np.dot(r[:j + 1, j], qtb[:j + 1])) for j in range(n)]) / d[perm]
    gnorm = _norm(wa1)
    paru = gnorm / delta
    if paru == 0.0:
        paru = _TINY / min(delta, 0.1)
    par = min(max(par, parl), paru)
    if par == 0.0:
        par = gnorm / dxnorm
    it = 0
    while True:
        it += 1
        if par == 0.0:
            par = max(_TINY, 0.001 * paru)
        x = _solve_damped(r, perm, math.sqrt(par) * d, qtb, sdiag)
        wa2 = d * x
        dxnorm = _norm(wa2)
        prev = fp
        fp = dxnorm - delta
        if abs(fp) <= 0.1 * delta or (parl == 0.0 and fp <= prev < 0.0) or it == 10:
            return par, x
        wa1 = d[perm] * (wa2[perm] / dxnorm)
        for j in range(n):
            wa1[j] /= sdiag[j]
            wa1[j + 1:] -= r[j + 1:, j] * wa1[j]
        t = _norm(wa1)
        parc = ((fp / delta) / t) / t
        if fp > 0.0:
            parl = max(parl, par)
        elif fp < 0.0:
            paru = min(paru, par)
        par = max(parl, par + parc)


def levenberg_marquardt(fun, jac, x0, *, max_nfev: int, ftol: float = 1e-15,
                        xtol: float = 1e-15, gtol: float = 1e-15, factor: float = 100.0):
    """Minimise ``|fun(x)|^2`` from `x0` (Moré's Levenberg-Marquardt, MINPACK's ``lmder``).

    Parameters
    ----------
    fun : callable
        ``fun(x) -> r``, shape (m,), with ``m >= n``.
    jac : callable
        ``jac(x) -> J``, shape (m, n).
    x0 : array_like, shape (n,)
    max_nfev : int
        At most this many evaluations of `fun`.
    ftol, xtol, gtol : float
        Stop when the relative reduction of the cost (actual and predicted), the
        trust region relative to ``|D x|``, or the cosine between the residual and
        the columns of J fall below these.
    factor : float
        The first trust region is ``factor |D x0|`` (`factor` when that is 0).

    Returns
    -------
    ndarray, shape (n,)
        The last point accepted.
    """
    x = np.array(x0, dtype=float)
    n = x.size
    fvec = np.asarray(fun(x), dtype=float)
    nfev = 1
    fnorm = _norm(fvec)
    par = 0.0
    first = True
    d = np.ones(n)
    delta = xnorm = 0.0
    while True:
        a = np.array(jac(x), dtype=float)
        m = a.shape[0]
        if m < n:
            raise ValueError("levenberg_marquardt needs at least as many residuals as unknowns")
        perm, rdiag, acnorm = _qr_pivoted(a)
        if first:
            d = np.where(acnorm != 0.0, acnorm, 1.0)
            xnorm = _norm(d * x)
            delta = factor * xnorm if xnorm != 0.0 else factor
        # Q^T f: the first n entries
        w = fvec.copy()
        for j in range(n):
            if a[j, j] != 0.0:
                t = -float(np.dot(a[j:, j], w[j:])) / a[j, j]
                w[j:] += t * a[j:, j]
            a[j, j] = rdiag[j]
        qtf = w[:n].copy()
        r = a[:n, :n]  # R on and above the diagonal
        gnorm = 0.0
        if fnorm != 0.0:
            for j in range(n):
                col = perm[j]
                if acnorm[col] != 0.0:
                    s = float(np.dot(r[:j + 1, j], qtf[:j + 1] / fnorm))
                    gnorm = max(gnorm, abs(s / acnorm[col]))
        if gnorm <= gtol:
            return x
        d = np.maximum(d, acnorm)
        while True:
            par, step = _lm_parameter(r, perm, d, qtf, delta, par)
            step = -step
            xn = x + step
            pnorm = _norm(d * step)
            if first:
                delta = min(delta, pnorm)
            fn = np.asarray(fun(xn), dtype=float)
            nfev += 1
            fnorm1 = _norm(fn)
            actred = 1.0 - (fnorm1 / fnorm) ** 2 if 0.1 * fnorm1 < fnorm else -1.0
            wa3 = np.zeros(n)  # R P^T step
            for j in range(n):
                wa3[:j + 1] += r[:j + 1, j] * step[perm[j]]
            t1 = _norm(wa3) / fnorm
            t2 = math.sqrt(par) * pnorm / fnorm
            prered = t1 * t1 + t2 * t2 / 0.5
            dirder = -(t1 * t1 + t2 * t2)
            ratio = actred / prered if prered != 0.0 else 0.0
            if ratio <= 0.25:
                t = 0.5 if actred >= 0.0 else 0.5 * dirder / (dirder + 0.5 * actred)
                if 0.1 * fnorm1 >= fnorm or t < 0.1:
                    t = 0.1
                delta = t * min(delta, pnorm / 0.1)
                par /= t
            elif par == 0.0 or ratio >= 0.75:
                delta = pnorm / 0.5
                par *= 0.5
            accepted = ratio >= 1e-4
            if accepted:
                x, fvec, fnorm = xn, fn, fnorm1
                xnorm = _norm(d * x)
                first = False
            small_f = abs(actred) <= ftol and prered <= ftol and 0.5 * ratio <= 1.0
            if small_f or delta <= xtol * xnorm:
                return x
            if nfev >= max_nfev:
                return x
            if (abs(actred) <= _EPS and prered <= _EPS and 0.5 * ratio <= 1.0) \
                    or delta <= _EPS * xnorm or gnorm <= _EPS:
                return x
            if accepted:
                break
