"""The small oscillations of a double pendulum of two uniform rigid links, in closed form.

Independent of the project: about the hanging equilibrium the linearised equations
``M0 th'' + K th = 0`` in the absolute link angles (each link's centre of mass at
mid-length, ``J`` about the centre) have

    M0 = [[J1 + m1 l1^2/4 + m2 l1^2,  m2 l1 l2/2],
          [m2 l1 l2/2,                J2 + m2 l2^2/4]]
    K  = diag(g (m1 l1/2 + m2 l1),  g m2 l2/2)

and the natural frequencies are the roots ``w`` of ``det(K - w^2 M0) = 0``,
a quadratic in ``w^2`` solved here by its formula.
"""

import math


def double_pendulum_frequencies(m1, m2, l1, l2, J1, J2, g):
    """The two natural frequencies (rad/s), ascending."""
    a = J1 + m1 * l1**2 / 4 + m2 * l1**2
    b = m2 * l1 * l2 / 2
    c = J2 + m2 * l2**2 / 4
    k1 = g * (m1 * l1 / 2 + m2 * l1)
    k2 = g * m2 * l2 / 2
    # det([[k1 - s a, -s b], [-s b, k2 - s c]]) = (a c - b^2) s^2 - (k1 c + k2 a) s + k1 k2
    A = a * c - b * b
    B = -(k1 * c + k2 * a)
    C = k1 * k2
    disc = math.sqrt(B * B - 4 * A * C)
    s1, s2 = (-B - disc) / (2 * A), (-B + disc) / (2 * A)
    return math.sqrt(s1), math.sqrt(s2)
