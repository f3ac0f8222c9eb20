"""The double pendulum of two planar bodies against sympy.physics.mechanics.LagrangesMethod.

The reference is derived here independently (no bondleg code): links hang from a
fixed pivot, absolute angles q1, q2 measured from the world x axis (the same
coordinates bondleg uses, so the coordinate map is the identity), centres of
mass at mid-link, J about the centre. Tolerance: 1e-10 at 100 seeded random
states and parameter sets.
"""

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

from bondgraph import derive
from leg_models.double_pendulum import double_pendulum


def lagrange_reference():
    q1, q2 = me.dynamicsymbols("q1 q2")
    u1, u2 = me.dynamicsymbols("q1 q2", 1)
    l1, l2, m1, m2, J1, J2, g = sp.symbols("l1 l2 m1 m2 J1 J2 g", positive=True)
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (q1, N.z))
    B = N.orientnew("B", "Axis", (q2, N.z))
    O = me.Point("O")
    O.set_vel(N, 0)
    G1 = O.locatenew("G1", l1 / 2 * A.x)
    E1 = O.locatenew("E1", l1 * A.x)
    G2 = E1.locatenew("G2", l2 / 2 * B.x)
    for P in (G1, E1, G2):
        P.v2pt_theory(O if P is not G2 else E1, N, A if P is not G2 else B)
    body1 = me.RigidBody("b1", G1, A, m1, (me.inertia(A, 0, 0, J1), G1))
    body2 = me.RigidBody("b2", G2, B, m2, (me.inertia(B, 0, 0, J2), G2))
    body1.potential_energy = m1 * g * G1.pos_from(O).dot(N.y)
    body2.potential_energy = m2 * g * G2.pos_from(O).dot(N.y)
    L = me.Lagrangian(N, body1, body2)
    lm = me.LagrangesMethod(L, [q1, q2])
    lm.form_lagranges_equations()
    th1, th2, w1, w2 = sp.symbols("th1 th2 w1 w2")
    sub = {u1: w1, u2: w2, q1: th1, q2: th2}
    Mm = me.msubs(lm.mass_matrix, sub)
    Fm = me.msubs(lm.forcing, sub)
    args = [th1, th2, w1, w2, l1, l2, m1, m2, J1, J2, g]
    return sp.lambdify(args, Mm, "numpy"), sp.lambdify(args, Fm, "numpy")


def test_double_pendulum_matches_lagranges_method(rng):
    s = derive(double_pendulum())
    assert s.state_names == ("link1_omega", "link2_omega", "link1_theta", "link2_theta")
    assert s.param_names == ("l1", "l2", "m1", "m2", "J1", "J2", "g")
    assert set(s.dependent) == {"link1.mx", "link1.my", "link2.mx", "link2.my"}
    fM = sp.lambdify([s.states, s.params], s.M, "numpy")
    fF = sp.lambdify([s.states, s.params], s.F, "numpy")
    rM, rF = lagrange_reference()
    for k in range(100):
        th = rng.uniform(-np.pi, np.pi, 2)
        w = rng.uniform(-5, 5, 2)
        l1, l2 = rng.uniform(0.1, 1.0, 2)
        m1, m2 = rng.uniform(0.1, 2.0, 2)
        J1, J2 = rng.uniform(0.0, 0.1, 2)
        p = [l1, l2, m1, m2, J1, J2, 9.81]
        x = [w[0], w[1], th[0], th[1]]
        M = np.array(fM(x, p), float)
        F = np.array(fF(x, p), float).ravel()
        Mr = np.array(rM(th[0], th[1], w[0], w[1], *p), float)
        Fr = np.array(rF(th[0], th[1], w[0], w[1], *p), float).ravel()
        np.testing.assert_allclose(M[:2, :2], Mr, rtol=1e-10, atol=1e-12, err_msg=f"state {k}")
        np.testing.assert_allclose(F[:2], Fr, rtol=1e-10, atol=1e-10, err_msg=f"state {k}")
        np.testing.assert_allclose(M[2:, 2:], np.eye(2), err_msg=f"state {k}")
        np.testing.assert_allclose(F[2:], w, err_msg=f"state {k}")


def test_double_pendulum_defaults():
    s = derive(double_pendulum())
    d = s.param_defaults
    assert d["l1"] == 0.45 and d["l2"] == 0.56 and d["m1"] == 0.5 and d["m2"] == 0.5 and d["g"] == 9.81
    assert np.isclose(d["J1"], 0.5 * 0.45**2 / 12, rtol=1e-15)
    assert np.isclose(d["J2"], 0.5 * 0.56**2 / 12, rtol=1e-15)
    assert str(s.param_default_exprs["J1"]) == "l1**2*m1/12"


def test_double_pendulum_zero_mass_drops_out():
    # a dependent inertia whose parameter is 0 simply drops out: no division anywhere
    s = derive(double_pendulum())
    m1 = sp.Symbol("m1", real=True)
    M0 = sp.Matrix(s.M).subs(m1, 0)
    F0 = sp.Matrix(s.F).subs(m1, 0)
    assert not any(e.has(sp.zoo, sp.nan, sp.oo) for e in list(M0) + list(F0))
