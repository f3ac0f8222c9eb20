"""An independent Lagrangian of a planar chain of slender bars (imports nothing of bondleg).

Bar k (0-based) has length l_k, mass m_k, inertia J_k about its centre, absolute
angle q_k from +x; bar 0 is pinned to the origin at its first end, bar k + 1 to
bar k's second end; gravity g along -y. The centre of bar k is

    c_k = sum_{i<k} l_i e(q_i) + (l_k / 2) e(q_k),     e(q) = (cos q, sin q),

so with a_ki = l_i (i < k), l_k / 2 (i = k), 0 (i > k) and B_ij = sum_k m_k a_ki a_kj,
the Lagrange equations are M(q) q'' = F(q, q') with

    M_ij = B_ij cos(q_i - q_j) + delta_ij J_i
    F_i  = -sum_j B_ij sin(q_i - q_j) q'_j^2 - g cos(q_i) sum_k m_k a_ki

(derived by hand from T = sum_k (m_k |c_k'|^2 + J_k q_k'^2) / 2, V = g sum_k m_k c_k,y;
checked against sympy.physics.mechanics.LagrangesMethod in the tests).
"""

from __future__ import annotations

import numpy as np


def arms(lengths) -> np.ndarray:
    """a[k, i]: the arm of q_i in the centre of bar k."""
    n = len(lengths)
    a = np.zeros((n, n))
    for k in range(n):
        a[k, :k] = lengths[:k]
        a[k, k] = lengths[k] / 2
    return a


def mass_matrix(q, lengths, masses, inertias) -> np.ndarray:
    a = arms(np.asarray(lengths, float))
    B = np.einsum("k,ki,kj->ij", np.asarray(masses, float), a, a)
    return B * np.cos(q[:, None] - q[None, :]) + np.diag(inertias)


def forces(q, w, lengths, masses, g) -> np.ndarray:
    a = arms(np.asarray(lengths, float))
    m = np.asarray(masses, float)
    B = np.einsum("k,ki,kj->ij", m, a, a)
    return -(B * np.sin(q[:, None] - q[None, :])) @ (w ** 2) - g * np.cos(q) * (m @ a)


def accelerations(q, w, lengths, masses, inertias, g) -> np.ndarray:
    return np.linalg.solve(mass_matrix(q, lengths, masses, inertias),
                           forces(q, w, lengths, masses, g))
