"""Batched stride functions with closed-form fixed points and multipliers (module-level, so that
worker processes can import them).

fold_stride
    States ``(s, x, v)``: ``s`` cyclic (advances by ``1 + x``), ``v`` the section coordinate
    (always 0 on the section), ``x -> x + mu - x^2``. Fixed points ``x = +/- sqrt(mu)`` for
    ``mu >= 0`` (none below: a saddle-node at ``mu = 0``); the upper one has the multiplier
    ``1 - 2 sqrt(mu)``: stable for ``0 < mu < 1``, a period doubling at ``mu = 1``. Parameters
    ``(mu, T)``; the period is ``T (1 + x^2)``. Status 7 where ``|x| > 10`` (a failed stride).
logistic_stride
    One state ``x``, parameter ``r``: ``x -> r x (1 - x)``; fixed point ``1 - 1/r``, multiplier
    ``2 - r`` (period doubling at ``r = 3``).
polar_stride
    States ``(x, y)``: in polar coordinates ``(rho, phi)`` the map keeps ``rho`` and moves
    ``phi -> phi + a (pi/2 - phi)`` with ``a = a0 + a1 rho^2`` (parameters ``(a0, a1)``; not
    homogeneous, so that Newton does not jump to the degenerate fixed point at the origin).
    ``E = x^2 + y^2`` is conserved; on a circle the fixed point is ``(0, rho)`` with multiplier
    ``1 - a(rho)``; the full 2-D map has the multipliers ``1`` (E) and ``1 - a(rho)``.
    ``polar_jacobian`` gives the exact ``dX_next/dX``.
shear_stride
    States ``(x, y)``: ``y`` conserved, fixed points on ``x = y``, multipliers ``1`` and ``1 - a``.
spiral_stride
    States ``(x, y)``, parameters ``(rho, theta, cx, cy)``: ``z -> c + rho R(theta) (z - c)``;
    fixed point ``c``, multipliers ``rho exp(+/- i theta)`` (a Neimark-Sacker point at ``rho = 1``).
"""

import numpy as np

FOLD_MESSAGES = {7: "x ran away (|x| > 10)"}


def fold_stride(X, P):
    X = np.asarray(X, float)
    mu, T = P[:, 0], P[:, 1]
    x = X[:, 1]
    xn = x + mu - x * x
    out = X.copy()
    out[:, 0] = X[:, 0] + 1.0 + x
    out[:, 1] = xn
    out[:, 2] = 0.0
    status = np.where(np.abs(xn) > 10.0, 7, 0)
    return out, T * (1.0 + x * x), status


def logistic_stride(X, P):
    x = X[:, 0]
    return (P[:, 0] * x * (1.0 - x))[:, None], np.ones(X.shape[0]), np.zeros(X.shape[0], int)


def _polar(X):
    rho = np.hypot(X[:, 0], X[:, 1])
    phi = np.arctan2(X[:, 1], X[:, 0])
    return rho, phi


def _rate(rho, P):
    return P[:, 0] + P[:, 1] * rho ** 2


def polar_stride(X, P):
    rho, phi = _polar(X)
    phn = phi + _rate(rho, P) * (0.5 * np.pi - phi)
    out = np.stack([rho * np.cos(phn), rho * np.sin(phn)], axis=1)
    return out, 2.0 + np.zeros(X.shape[0]), np.zeros(X.shape[0], int)


def polar_jacobian(X, P):
    Xn, per, st = polar_stride(X, P)
    rho, phi = _polar(X)
    a = _rate(rho, P)
    phn = phi + a * (0.5 * np.pi - phi)
    x, y = X[:, 0], X[:, 1]
    B = X.shape[0]
    d_rp = np.zeros((B, 2, 2))           # d(rho, phi)/d(x, y)
    d_rp[:, 0, 0], d_rp[:, 0, 1] = x / rho, y / rho
    d_rp[:, 1, 0], d_rp[:, 1, 1] = -y / rho**2, x / rho**2
    d_map = np.zeros((B, 2, 2))          # d(rho, phi')/d(rho, phi)
    d_map[:, 0, 0], d_map[:, 1, 1] = 1.0, 1.0 - a
    d_map[:, 1, 0] = 2.0 * P[:, 1] * rho * (0.5 * np.pi - phi)
    d_out = np.zeros((B, 2, 2))          # d(x', y')/d(rho, phi')
    d_out[:, 0, 0], d_out[:, 0, 1] = np.cos(phn), -rho * np.sin(phn)
    d_out[:, 1, 0], d_out[:, 1, 1] = np.sin(phn), rho * np.cos(phn)
    return Xn, d_out @ d_map @ d_rp, per, st


def radius2(X, P):
    return X[:, 0] ** 2 + X[:, 1] ** 2


def spiral_stride(X, P):
    rho, th, cx, cy = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
    dx, dy = X[:, 0] - cx, X[:, 1] - cy
    c, s = np.cos(th), np.sin(th)
    out = np.stack([cx + rho * (c * dx - s * dy), cy + rho * (s * dx + c * dy)], axis=1)
    return out, np.ones(X.shape[0]), np.zeros(X.shape[0], int)


def shear_stride(X, P):
    """``(x, y) -> (y + (1 - a)(x - y) + b (x - y)^2, y)``: ``E = y`` conserved, the fixed points
    the line ``x = y`` with the multipliers 1 (E) and ``1 - a``. Parameters ``(a, b)``."""
    x, y = X[:, 0], X[:, 1]
    a, b = P[:, 0], P[:, 1]
    d = x - y
    out = np.stack([y + (1.0 - a) * d + b * d * d, y], axis=1)
    return out, np.ones(X.shape[0]), np.zeros(X.shape[0], int)


def second(X, P):
    return X[:, 1].copy()
