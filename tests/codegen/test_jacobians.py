"""Compiled Jacobians against outside references: a closed form (the mass-spring-damper) and
Richardson-extrapolated central differences of the compiled rhs (closed chains: the four-bar
with its drift hold, the Linkage Leg); the looped solve; Radau IIA and Rosenbrock with them."""

import numpy as np
import pytest
import sympy as sp

from codegen import compile_model
from codegen.derivatives import compile_derivatives
from tests.codegen import systems as S


def richardson(f, x, h):
    """df/dx by central differences at steps h and h/2, extrapolated (error O(h^4))."""
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        def d(hh, j=j):
            e = np.zeros_like(x)
            e[j] = hh
            return (f(x + e) - f(x - e)) / (2 * hh)
        hj = h * max(1.0, abs(x[j]))
        cols.append((4 * d(hj / 2) - d(hj)) / 3)
    return np.stack(cols, axis=-1)


def test_msd_closed_form():
    system = S.msd()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("jac", "jac_all", "jac_out"))
    m, c, k = 1.0, 0.4, 4.0
    x = np.array([0.3, -0.7])
    J = d.jacobian(0.0, x)
    np.testing.assert_array_equal(J, [[0.0, 1.0], [-k / m, -c / m]])
    A, B, P = d.rates(0.0, x)
    # dxdot/d(m, c, k) with v' = (-k x - c v)/m: d/dm = -(-k x - c v)/m^2
    vdot = (-k * x[0] - c * x[1]) / m
    np.testing.assert_allclose(P, [[0, 0, 0], [-vdot / m, -x[1] / m, -x[0] / m]], rtol=1e-15,
                               atol=1e-15)
    # outputs F_spring = -k x, F_inertia = m v' (through the rate), P_damper = c v^2
    Cx, _, Cp = d.outputs_jacobian(0.0, x)
    np.testing.assert_allclose(Cx, [[-k, 0], [-k, -c], [0, 2 * c * x[1]]], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(Cp[1], [vdot + m * (-vdot / m), -x[1], -x[0]], atol=1e-15)


@pytest.mark.parametrize("unroll", [None, 0])
def test_double_pendulum_against_sympy(unroll, monkeypatch):
    """The descriptor system differentiated by sympy itself (M^-1 F formed symbolically, an
    independent route), with the unrolled and the looped solve."""
    import codegen._symbolic as sym

    if unroll is not None:
        monkeypatch.setattr(sym, "UNROLL_MAX", unroll)
    system = S.double_pendulum()
    cm = compile_model(system)
    assert cm.spec["solve"] == ("loops" if unroll == 0 else "unrolled")
    d = compile_derivatives(system, cm, ("jac", "jac_all"))
    xdot = sp.Matrix(system.M).LUsolve(sp.Matrix(system.F))
    Jsym = xdot.jacobian(sp.Matrix(system.states))
    Psym = xdot.jacobian(sp.Matrix(system.params))
    f = sp.lambdify([system.states, system.params], [Jsym, Psym])
    rng = np.random.default_rng(3)
    p = cm.default_params()
    for _ in range(4):
        x = rng.uniform(-1.5, 1.5, 4)
        Jr, Pr = (np.array(a, dtype=float) for a in f(x, p))
        np.testing.assert_allclose(d.jacobian(0.0, x), Jr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(d.rates(0.0, x)[2], Pr, rtol=1e-12, atol=1e-11)


def test_nonsymmetric_lu_looped(monkeypatch):
    import codegen._symbolic as sym

    monkeypatch.setattr(sym, "UNROLL_MAX", 0)
    system = S.nonsymmetric()
    cm = compile_model(system)
    assert cm.spec["factorisation"] == "LU" and cm.spec["solve"] == "loops"
    d = compile_derivatives(system, cm, ("jac_all",))
    x = np.array([0.4, -0.2, 0.9])
    p = cm.default_params()
    u = np.array([0.3])
    W = d.width
    J = d.evaluate("jac_all", 0.2, x, p, u).reshape(3, W)
    ref = richardson(lambda z: cm.rhs(0.2, z, p, u), x, 1e-3)
    np.testing.assert_allclose(J[:, :3], ref, rtol=1e-9, atol=1e-10)
    refu = richardson(lambda z: cm.rhs(0.2, x, p, z), u, 1e-3)
    np.testing.assert_allclose(J[:, 3:4], refu, rtol=1e-9, atol=1e-10)


@pytest.fixture(scope="module")
def fourbar():
    from bondleg.runtime import load_model

    return load_model("fourbar")


def test_fourbar_loop_solve_and_hold(fourbar):
    """The closed chain: the loop solve and the drift hold (loop_hold) are in the Jacobian;
    compared off the loop (where the hold acts) and on it."""
    cm = fourbar.compiled()
    d = fourbar.derivatives(("jac", "jac_all"))
    x = fourbar.initial_state()
    p = cm.params(loop_hold=3.0)
    for xx in (x, x + np.array([0.7, 0.0, 0.01, -0.02])):
        ref = richardson(lambda z: cm.rhs(0.0, z, p), xx, 1e-4)
        np.testing.assert_allclose(d.jacobian(0.0, xx, p), ref, rtol=1e-8,
                                   atol=1e-8 * np.abs(ref).max())
        refp = richardson(lambda q, xx=xx: cm.rhs(0.0, xx, q), p, 1e-4)
        np.testing.assert_allclose(d.rates(0.0, xx, p)[2], refp, rtol=1e-8,
                                   atol=1e-8 * np.abs(refp).max())
    # the hold's column: zero on the loop, not off it
    col = cm.param_index["loop_hold"]
    assert np.abs(d.rates(0.0, x, p)[2][:, col]).max() < 1e-9
    assert np.abs(d.rates(0.0, x + [0, 0, 0.01, -0.02], p)[2][:, col]).max() > 1e-3


def test_linkage_leg_jacobian(leg_model):
    """dxdot/dx of the Linkage Leg (13 states, its four-bar solved symbolically) against
    differences of the compiled rhs, at the swing's start and along the swing."""
    cm = leg_model.compiled()
    d = leg_model.derivatives(("jac",))
    run = leg_model.prepare("swing", 3)
    r = cm.simulate(run["x0"], run["t_eval"][::100], run["p"], u=run["u"])
    for k in range(0, len(r.t), 3):
        x, t = r.x[k], r.t[k]
        ref = richardson(lambda z, t=t: cm.rhs(t, z, run["p"], run["u"]), x, 1e-4)
        J = d.jacobian(t, x, run["p"], run["u"])
        # measured: 2e-9 of the largest entry (the differences' own error)
        np.testing.assert_allclose(J, ref, rtol=1e-7, atol=2e-8 * np.abs(ref).max())


@pytest.fixture(scope="module")
def leg_model():
    from bondleg.runtime import load_model

    return load_model("linkage-leg")


def test_implicit_methods_with_the_analytic_jacobian():
    """Robertson's kinetics: the same solution as with finite differences (within the
    tolerance), with fewer rhs evaluations; without it the run is unchanged to the bit."""
    system = S.robertson()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("jac",))
    te = np.concatenate([[0.0], np.logspace(-5, 3, 17)])
    for method in ("radau5", "rosenbrock23"):
        fd = cm.simulate([1.0, 0.0, 0.0], te, method=method, rtol=1e-7, atol=1e-11)
        an = cm.simulate([1.0, 0.0, 0.0], te, method=method, rtol=1e-7, atol=1e-11, jacobian=d)
        again = cm.simulate([1.0, 0.0, 0.0], te, method=method, rtol=1e-7, atol=1e-11,
                            jacobian=False)
        assert fd.success and an.success
        np.testing.assert_array_equal(fd.x, again.x)
        assert fd.n_rhs == again.n_rhs
        np.testing.assert_allclose(an.x, fd.x, rtol=2e-5, atol=1e-11)
        assert an.n_rhs < fd.n_rhs
    cm.jacobian = d  # the model's default from now on
    r = cm.simulate([1.0, 0.0, 0.0], te, method="rosenbrock23", rtol=1e-7, atol=1e-11)
    assert r.n_rhs == an.n_rhs
    cm.jacobian = None


def test_bad_selection():
    from codegen.errors import CodegenError

    system = S.msd()
    cm = compile_model(system)
    with pytest.raises(CodegenError, match="unknown derivative kernel 'hessian'"):
        compile_derivatives(system, cm, ("hessian",))
    with pytest.raises(CodegenError, match="`sens_params`: 'q' is not a parameter of 'msd'"):
        compile_derivatives(system, cm, ("sens",), sens_params=("q",))
    other = S.rlc()
    with pytest.raises(CodegenError, match="not those model 'msd' was compiled from"):
        compile_derivatives(other, cm, ("jac",))
