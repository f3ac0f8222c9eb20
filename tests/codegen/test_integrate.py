"""The compiled integrators against closed forms and scipy.

Errors are scaled by the tolerances as in scipy's ``test_ivp.compute_error``:
``e = (y - y_true) / (atol + rtol |y_true|)``, with ``|y_true|`` floored at a
quarter of its largest magnitude over the run (these trajectories cross zero,
where a pure relative scale measures nothing but atol), and ``rms(e) < 5`` is
required at every output time.
References: closed forms (msd, rlc, bouncing ball, x' = x^2, x' = u) and
``scipy.integrate.solve_ivp(method="DOP853", rtol=1e-12, atol=1e-12)``.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import RK45, solve_ivp


def scaled_error(y, y_true, rtol, atol):
    mag = np.maximum(np.abs(y_true), 0.25 * np.abs(y_true).max(axis=0))
    e = (y - y_true) / (atol + rtol * mag)
    return np.sqrt(np.mean(e**2, axis=-1))


def test_dense_output_coefficients_match_scipy():
    from codegen.integrators import source

    src = source()
    ns = {}
    start = src.index("DP_P = np.array(")
    end = src.index("])\n", start) + 2
    exec("import numpy as np\n" + src[start:end], ns)
    np.testing.assert_allclose(ns["DP_P"], RK45.P, rtol=1e-15, atol=0)


def test_dense_output_nested_form_is_scipys_interpolant(rng):
    """The compiled interpolant (Hairer's nested form, rows formed once per step) is scipy
    RK45's quartic y + h K^T P [s, s^2, s^3, s^4] on random stages: equal to 32 eps of the
    step's scale max|y| + h max|K| (measured: 13 eps at worst over 2000 draws, the P form's
    own rounding with its coefficients near 10), and y_new at s = 1."""
    from codegen import integrators

    K = integrators.module()
    n = 7
    for _ in range(20):
        y = rng.normal(size=n)
        S = rng.normal(size=(7, n))
        h = float(rng.uniform(1e-3, 0.5))
        y_new = y + h * (RK45.B @ S[:6])  # b7 = 0 (FSAL)
        S[6] = rng.normal(size=n)
        r = np.zeros((4, n))
        K.dp_dense_coeffs(h, y, y_new, S[0], S[2], S[3], S[4], S[5], S[6], r[0], r[1], r[2],
                          r[3])
        for s in (0.0, 0.1, 0.37, 0.5, 0.9, 1.0):
            out = np.empty(n)
            K.dense_eval(0, 0.0, h, y, r[0], r[1], r[2], r[3], s, out)
            ref = y + h * (S.T @ RK45.P @ (s ** np.arange(1, 5)))
            scale = np.abs(y).max() + h * np.abs(S).max()
            np.testing.assert_allclose(out, ref, rtol=0, atol=32 * 2.2e-16 * scale)
            if s == 1.0:
                np.testing.assert_allclose(out, y_new, rtol=0, atol=2 * 2.2e-16 * scale)


def test_msd_closed_form(compiled):
    model = compiled("msd")
    m, c, k = model.default_params()
    a = c / (2 * m)
    wd = np.sqrt(k / m - a**2)
    t = np.linspace(0, 2, 201)
    rtol, atol = 1e-6, 1e-9
    res = model.simulate([1.0, 0.0], t, rtol=rtol, atol=atol)
    assert res.success and res.status == 0, res.message
    x = np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))
    v = -np.exp(-a * t) * (a**2 + wd**2) / wd * np.sin(wd * t)
    e = scaled_error(res.x, np.column_stack([x, v]), rtol, atol)
    assert np.all(e < 5), e.max()
    assert res.n_rhs > 0 and res.n_steps > 0


def test_rlc_closed_form_constant_input(compiled):
    model = compiled("rlc")
    R, L, C = model.default_params()
    V0 = 5.0
    a = R / (2 * L)
    wd = np.sqrt(1 / (L * C) - a**2)
    t = np.linspace(0, 0.05, 101)
    rtol, atol = 1e-8, 1e-12
    res = model.simulate([0.0, 0.0], t, u=[V0], rtol=rtol, atol=atol, outputs=True)
    assert res.success, res.message
    q = C * V0 * (1 - np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t)))
    e = scaled_error(res.x[:, :1], q[:, None], rtol, atol)
    assert np.all(e < 5), e.max()
    # outputs: the voltages add up to the source (v_L uses the rate i_dot)
    np.testing.assert_allclose(res.y.sum(axis=1), V0, rtol=1e-9)
    # the same input as a 1-row table
    res2 = model.simulate([0.0, 0.0], t, u=(np.array([0.0]), np.array([[V0]])), rtol=rtol,
                          atol=atol)
    np.testing.assert_array_equal(res.x, res2.x)


@pytest.mark.parametrize("name, x0, t_end, params", [
    ("pendulum", [2.5, 0.0], 2.0, {}),
    ("vdp", [2.0, 0.0], 3.0, {"mu": 2.0}),
    ("double_pendulum", [1.2, -0.4, 0.0, 0.5], 1.5, {}),
])
def test_against_scipy_dop853(name, x0, t_end, params, S, compiled):
    system = S.ALL[name]()
    model = compiled(name)
    p = model.params(**params)
    args = (system.t, *system.states, *system.params)
    fM = sp.lambdify(args, system.M, "numpy")
    fF = sp.lambdify(args, system.F, "numpy")

    def f(t, x):
        a = (t, *x, *p)
        return np.linalg.solve(np.array(fM(*a), float), np.array(fF(*a), float)[:, 0])

    t = np.linspace(0, t_end, 101)
    ref = solve_ivp(f, (0, t_end), x0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-12)
    assert ref.success
    for rtol, atol in ((1e-6, 1e-9), (1e-9, 1e-12)):
        res = model.simulate(x0, t, p=p, rtol=rtol, atol=atol)
        assert res.success, res.message
        e = scaled_error(res.x, ref.y.T, rtol, atol)
        # global error grows past the local tolerance over a few swings: bound it by 10
        # and by scipy's own RK45 (the same method) on the same problem
        sc = solve_ivp(f, (0, t_end), x0, method="RK45", t_eval=t, rtol=rtol, atol=atol)
        e_sc = scaled_error(sc.y.T, ref.y.T, rtol, atol)
        assert np.all(e < 10), (rtol, e.max(), e_sc.max())
        assert e.max() <= 1.05 * e_sc.max() + 0.5, (rtol, e.max(), e_sc.max())


def test_step_control_as_scipy_rk45(S, compiled):
    """Same method, same controller: the evaluation count equals scipy RK45's (within 2%)."""
    model = compiled("vdp")
    mu = 1.5

    def f(t, x):
        return [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]]

    t = np.linspace(0, 15, 31)
    ref = solve_ivp(f, (0, 15), [2.0, 0.0], method="RK45", t_eval=t, rtol=1e-7, atol=1e-9)
    res = model.simulate([2.0, 0.0], t, p=[mu], rtol=1e-7, atol=1e-9)
    assert abs(res.n_rhs - ref.nfev) <= 0.02 * ref.nfev, (res.n_rhs, ref.nfev)
    np.testing.assert_allclose(res.x, ref.y.T, rtol=0, atol=1e-8)


def test_bouncing_ball_terminal_event(S, compiled):
    model = compiled("ball", events={"ground": S.EventSpecs.ground})
    g = model.params()[model.param_index["g"]]
    h0 = 1.7
    t = np.linspace(0, 2, 2001)
    res = model.simulate([h0, 0.0], t, rtol=1e-8, atol=1e-10)
    assert res.status == 1 and res.success, res.message
    te = np.sqrt(2 * h0 / g)
    assert abs(res.t_events["ground"][0] - te) < 1e-9
    assert abs(res.x_events["ground"][0, 0]) < 1e-9
    assert res.x_events["ground"][0, 1] == pytest.approx(-g * te, rel=1e-8)
    assert res.t[-1] <= te and res.t[-1] > te - 1e-3   # trajectory up to the event
    assert res.t_reached == pytest.approx(te, abs=1e-9)


def test_events_direction_and_non_terminal(S, compiled):
    model = compiled("ball", events={"level": "h - 1.0", "slow": "KE - 0.01"})
    g = model.params()[model.param_index["g"]]
    h0, v0 = 0.5, 6.0
    t = np.linspace(0, 1.2, 121)
    # h = h0 + v0 t - g t^2/2 = 1 at two times
    disc = np.sqrt(v0**2 - 2 * g * (1.0 - h0))
    roots = np.array([(v0 - disc) / g, (v0 + disc) / g])
    res = model.simulate([h0, v0], t, rtol=1e-8, atol=1e-10, events={"level": {}})
    assert res.status == 0
    np.testing.assert_allclose(res.t_events["level"], roots, rtol=0, atol=1e-9)
    assert len(res.t_events["slow"]) == 0  # not tracked
    for d, want in ((1, roots[:1]), (-1, roots[1:])):
        res = model.simulate([h0, v0], t, rtol=1e-8, atol=1e-10,
                             events={"level": {"direction": d}})
        np.testing.assert_allclose(res.t_events["level"], want, rtol=0, atol=1e-9)
    # an event on an output (KE = m v^2/2 = 0.01 at |v| = sqrt(0.1))
    m = model.params()[model.param_index["m"]]
    # both crossings lie 0.06 s apart: a step cap keeps them in different steps
    res = model.simulate([h0, v0], t, rtol=1e-8, atol=1e-10, events={"slow": {"terminal": True}},
                         max_step=0.01)
    vstar = np.sqrt(2 * 0.01 / m)
    assert res.status == 1
    assert res.t_events["slow"][0] == pytest.approx((v0 - vstar) / g, abs=1e-9)


def test_piecewise_linear_input_table(compiled):
    model = compiled("integrator")
    ut = np.array([0.0, 0.3, 0.3, 1.0, 2.0])
    uv = np.array([[1.0], [2.0], [-1.0], [0.5], [0.5]])
    t = np.linspace(0, 2.5, 26)
    # exact integral of the table (linear pieces, a jump at 0.3, held constant after 2.0)
    def exact(tq):
        total = 0.0
        for a, b, ua, ub in zip(ut[:-1], ut[1:], uv[:-1, 0], uv[1:, 0], strict=True):
            if b <= a or tq <= a:
                continue
            e = min(b, tq)
            ue = ua + (ub - ua) * (e - a) / (b - a)
            total += 0.5 * (ua + ue) * (e - a)
        return total + max(tq - ut[-1], 0.0) * uv[-1, 0]

    want = np.array([exact(tq) for tq in t])
    res = model.simulate([0.0], t, u=(ut, uv), rtol=1e-10, atol=1e-12)
    assert res.success, res.message
    np.testing.assert_allclose(res.x[:, 0], want, rtol=0, atol=1e-7)  # the jump costs ~1e-9
    # a table that is exactly linear: integrated to rounding
    res = model.simulate([0.0], t, u=(np.array([0.0, 3.0]), np.array([[0.0], [3.0]])),
                         rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.x[:, 0], t**2 / 2, rtol=1e-9, atol=1e-12)


def test_stiff_light_mass_on_ground_spring(compiled):
    """m = 1e-4, k = 1e4, c = 100: eigenvalues about -1e6 and -100 (overdamped)."""
    model = compiled("msd")
    m, c, k = 1e-4, 100.0, 1e4
    p = np.array([m, c, k])
    t = np.linspace(0, 0.1, 51)
    rtol, atol = 1e-6, 1e-9
    disc = np.sqrt(c**2 - 4 * m * k)
    l1, l2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
    A = 0.01 * l2 / (l2 - l1)
    x = A * np.exp(l1 * t) + (0.01 - A) * np.exp(l2 * t)
    # order 2 with local error control: the global error is a modest multiple of rtol
    # and falls with it
    errs = []
    for tol in (1e-4, 1e-6):
        r = model.simulate([0.01, 0.0], t, p=p, rtol=tol, atol=tol * 1e-3, method="rosenbrock23")
        assert r.success, r.message
        errs.append(np.abs(r.x[:, 0] - x).max() / 0.01)
    assert errs[1] < 30 * 1e-6 and errs[0] > 10 * errs[1], errs
    res = model.simulate([0.01, 0.0], t, p=p, rtol=rtol, atol=atol, method="rosenbrock23")
    assert res.n_rhs < 5000 and res.n_jac > 0
    # the explicit method needs ~1e5 steps here: the step cap stops it with a status
    res = model.simulate([0.01, 0.0], t, p=p, rtol=rtol, atol=atol, max_steps=2000)
    assert res.status == -3 and "max_steps" in res.message
    assert res.n_steps == 2000
    assert np.all(np.isfinite(res.x)) and len(res.t) < len(t)


def test_rosenbrock_converges_at_order_two(compiled):
    """On an oscillator the 2nd-order method's global error falls like rtol^(2/3)."""
    model = compiled("msd")
    t = np.linspace(0, 2, 21)
    ref = model.simulate([1.0, 0.0], t, rtol=1e-12, atol=1e-14)
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        res = model.simulate([1.0, 0.0], t, rtol=rtol, atol=rtol * 1e-3, method="rosenbrock23")
        assert res.success, res.message
        errs.append(np.abs(res.x - ref.x).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    # 100x tighter tolerance: 100^(2/3) = 21.5 expected
    assert np.all((ratios > 10) & (ratios < 50)), (errs, ratios)
    assert errs[-1] < 1e-6


def test_blow_up_is_reported(compiled):
    model = compiled("blowup")
    t = np.linspace(0, 2, 21)
    res = model.simulate([1.0], t)
    assert res.status in (-2, -4), res.message
    assert not res.success
    assert res.t_reached == pytest.approx(1.0, abs=1e-3)
    assert np.all(np.isfinite(res.x)) and res.t[-1] <= 1.0
    ok = res.t < 0.95
    np.testing.assert_allclose(res.x[ok, 0], 1 / (1 - res.t[ok]), rtol=1e-4)


def test_batch_equals_single_runs(compiled, rng):
    model = compiled("double_pendulum")
    B = 127
    P = np.tile(model.default_params(), (B, 1))
    idx = model.param_index
    P[:, idx["m2"]] *= rng.uniform(0.5, 2.0, B)
    P[:, idx["l1"]] *= rng.uniform(0.5, 2.0, B)
    P[5, idx["m2"]] = 0.0
    P[5, idx["J2"]] = 0.0          # singular: the w2 row vanishes
    P[17, idx["g"]] = 1e12         # hits the step cap
    X0 = rng.uniform(-1, 1, (B, 4))
    t = np.linspace(0, 2, 41)
    batch = model.simulate_batch(X0, t, p=P, rtol=1e-8, atol=1e-10, outputs=True,
                                 max_steps=3000)
    assert batch.status[5] == -1 and "`w2`" in batch.messages[5]
    assert batch.status[17] == -3
    assert np.sum(batch.success) == B - 2
    for b in range(B):
        single = model.simulate(X0[b], t, p=P[b], rtol=1e-8, atol=1e-10, outputs=True,
                                max_steps=3000)
        run = batch.run(b)
        assert run.status == single.status
        np.testing.assert_array_equal(run.x, single.x, err_msg=f"run {b}")
        np.testing.assert_array_equal(run.y, single.y, err_msg=f"run {b}")
        assert run.n_rhs == single.n_rhs and run.n_steps == single.n_steps


# ---------------------------------------------------------------- Radau IIA 5
def _radau_constants():
    from codegen import integrators

    return integrators.module()


def test_radau_coefficients():
    """The tableau constants against the Radau IIA (s = 3) definition (Hairer & Wanner IV.5)."""
    K = _radau_constants()
    s6 = np.sqrt(6.0)
    c = np.array([(4 - s6) / 10, (4 + s6) / 10, 1.0])
    A = np.array([[(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800, (-2 + 3 * s6) / 225],
                  [(296 + 169 * s6) / 1800, (88 + 7 * s6) / 360, (-2 - 3 * s6) / 225],
                  [(16 - s6) / 36, (16 + s6) / 36, 1 / 9]])
    # collocation: A c^(k-1) = c^k / k for k = 1, 2, 3 (stage order 3)
    for k in (1, 2, 3):
        np.testing.assert_allclose(A @ c ** (k - 1), c**k / k, rtol=0, atol=1e-15)
    assert (K.RD_C1, K.RD_C2) == pytest.approx(tuple(c[:2]), abs=1e-16)
    np.testing.assert_allclose(K.RD_T @ K.RD_TI, np.eye(3), rtol=0, atol=1e-14)
    block = K.RD_TI @ np.linalg.inv(A) @ K.RD_T
    want = np.array([[K.RD_GAMMA, 0, 0], [0, K.RD_ALPHA, K.RD_BETA], [0, -K.RD_BETA, K.RD_ALPHA]])
    np.testing.assert_allclose(block, want, rtol=0, atol=1e-12)
    # the interpolant y + Q [s, s^2, s^3] with Q = Z^T P passes through every stage: at s = c_k
    # it gives Z_k, i.e. sum_j P[i, j] c_k^(j+1) = delta_ik
    V = np.array([[ck ** (j + 1) for j in range(3)] for ck in c])
    np.testing.assert_allclose(K.RD_P @ V.T, np.eye(3), rtol=0, atol=1e-13)


def test_radau_stiff_light_mass_closed_form(compiled):
    """m = 1e-4, k = 1e4, c = 100 (eigenvalues about -1e6 and -100) against the closed form."""
    model = compiled("msd")
    m, c, k = 1e-4, 100.0, 1e4
    t = np.linspace(0, 0.1, 51)
    disc = np.sqrt(c**2 - 4 * m * k)
    l1, l2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
    A = 0.01 * l2 / (l2 - l1)
    x = A * np.exp(l1 * t) + (0.01 - A) * np.exp(l2 * t)
    for tol in (1e-4, 1e-6, 1e-8, 1e-10):
        r = model.simulate([0.01, 0.0], t, p=[m, c, k], rtol=tol, atol=tol * 1e-3,
                           method="radau5")
        ros = model.simulate([0.01, 0.0], t, p=[m, c, k], rtol=tol, atol=tol * 1e-3,
                             method="rosenbrock23")
        assert r.status == 0 and r.n_jac > 0, r.message
        err = np.abs(r.x[:, 0] - x).max() / 0.01
        # measured err / tol: 0.097, 0.052, 0.084, 0.068 (order 5: it falls with the tolerance)
        assert err < tol, (tol, err)
        # the 2nd-order method needs more evaluations for a larger error (measured 1.1-3.9x)
        err_ros = np.abs(ros.x[:, 0] - x).max() / 0.01
        assert r.n_rhs < ros.n_rhs and err < err_ros, (tol, r.n_rhs, ros.n_rhs, err, err_ros)


def _scipy_robertson():
    k1, k2, k3 = 0.04, 3e7, 1e4

    def f(t, x):
        a, b, c = x
        return [-k1 * a + k3 * b * c, k1 * a - k3 * b * c - k2 * b * b, k2 * b * b]

    def jac(t, x):
        a, b, c = x
        return [[-k1, k3 * c, k3 * b], [k1, -k3 * c - 2 * k2 * b, -k3 * b], [0, 2 * k2 * b, 0]]

    return f, jac


def test_radau_robertson_against_scipy_radau(compiled):
    """Robertson on [0, 1e5] against scipy's Radau (analytic Jacobian, rtol 1e-12)."""
    model = compiled("robertson")
    f, jac = _scipy_robertson()
    te = np.concatenate([[0.0], np.logspace(-5, 5, 41)])
    x0 = [1.0, 0.0, 0.0]
    ref = solve_ivp(f, (0, te[-1]), x0, method="Radau", t_eval=te, rtol=1e-12, atol=1e-16,
                    jac=jac)
    assert ref.success
    for rtol, atol in ((1e-6, 1e-10), (1e-10, 1e-14)):
        r = model.simulate(x0, te, rtol=rtol, atol=atol, method="radau5")
        sc = solve_ivp(f, (0, te[-1]), x0, method="Radau", t_eval=te, rtol=rtol, atol=atol)
        assert r.status == 0, r.message
        e = np.abs(r.x - ref.y.T) / (np.abs(ref.y.T) * rtol + atol)
        e_sc = np.abs(sc.y.T - ref.y.T) / (np.abs(ref.y.T) * rtol + atol)
        # the same method and controller as scipy's Radau: measured max e 0.2430388 (scipy
        # 0.2430388) at 1e-6 and 0.18791 (scipy 0.18790) at 1e-10
        assert e.max() < 1.0, (rtol, e.max())
        assert abs(e.max() / e_sc.max() - 1.0) < 0.05, (rtol, e.max(), e_sc.max())
        # a + b + c = 1 (the method conserves linear invariants): measured 1.6e-15
        assert np.abs(r.x.sum(axis=1) - 1.0).max() < 1e-13
        # Jacobians 41/41 and 167/168; rhs evaluations without the Jacobian's 1483/1483 and
        # 12995/13001 (scipy does not count its finite-difference evaluations)
        assert abs(r.n_jac - sc.njev) <= 2, (r.n_jac, sc.njev)
        n_newton = r.n_rhs - 3 * r.n_jac
        assert abs(n_newton - sc.nfev) <= 0.01 * sc.nfev, (n_newton, sc.nfev)


def test_radau_van_der_pol_mu_1000_against_scipy_radau(compiled):
    model = compiled("vdp")
    mu = 1000.0

    def f(t, x):
        return [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]]

    def jac(t, x):
        return [[0.0, 1.0], [-2 * mu * x[0] * x[1] - 1.0, mu * (1 - x[0] ** 2)]]

    T = 2000.0
    te = np.linspace(0, T, 201)
    ref = solve_ivp(f, (0, T), [2.0, 0.0], method="Radau", t_eval=te, rtol=1e-12, atol=1e-12,
                    jac=jac)
    assert ref.success
    for tol in (1e-6, 1e-10):
        r = model.simulate([2.0, 0.0], te, p=[mu], rtol=tol, atol=tol, method="radau5")
        sc = solve_ivp(f, (0, T), [2.0, 0.0], method="Radau", t_eval=te, rtol=tol, atol=tol)
        assert r.status == 0, r.message
        err = np.abs(r.x[:, 0] - ref.y[0]).max()
        err_sc = np.abs(sc.y[0] - ref.y[0]).max()
        # measured (T = 3000, Intel Xeon): 7.17e-6 (scipy 7.17e-6) at 1e-6, 2.13e-10 (2.08e-10)
        # at 1e-10; Jacobians 184/184 and 896/897. On an AMD EPYC (other rounding of the
        # compiled code) at 1e-10: 7.6e-11 against scipy's 5.3e-11, both below tol: at that
        # tolerance the global error is of the order of tol and the platform's rounding, so
        # the bound allows one tol beyond scipy's error.
        assert err < 1.2 * err_sc + tol, (tol, err, err_sc)
        assert abs(r.n_jac - sc.njev) <= 0.01 * sc.njev + 2, (r.n_jac, sc.njev)


def test_radau_events_dense_output_and_batch(S, compiled, rng):
    """Events on Radau's collocation polynomial; a batch equals its single runs bitwise."""
    ball = compiled("ball", events={"ground": S.EventSpecs.ground})
    g = ball.params()[ball.param_index["g"]]
    h0 = 1.7
    res = ball.simulate([h0, 0.0], np.linspace(0, 2, 201), rtol=1e-8, atol=1e-10,
                        method="radau5")
    assert res.status == 1, res.message
    # the fall is a quadratic in t: the cubic collocation polynomial holds it exactly
    assert abs(res.t_events["ground"][0] - np.sqrt(2 * h0 / g)) < 1e-10
    model = compiled("double_pendulum")
    B = 12
    P = np.tile(model.default_params(), (B, 1))
    P[:, model.param_index["m2"]] *= rng.uniform(0.5, 2.0, B)
    P[3, model.param_index["m2"]] = 0.0
    P[3, model.param_index["J2"]] = 0.0          # singular
    X0 = rng.uniform(-1, 1, (B, 4))
    t = np.linspace(0, 1, 21)
    batch = model.simulate_batch(X0, t, p=P, rtol=1e-7, atol=1e-9, method="radau5",
                                 outputs=True)
    assert batch.status[3] == -1 and "`w2`" in batch.messages[3]
    for b in range(B):
        single = model.simulate(X0[b], t, p=P[b], rtol=1e-7, atol=1e-9, method="radau5",
                                outputs=True)
        run = batch.run(b)
        assert run.status == single.status and run.n_rhs == single.n_rhs
        np.testing.assert_array_equal(run.x, single.x)
        np.testing.assert_array_equal(run.y, single.y)
    # and against the explicit method at a tight tolerance
    dp = model.simulate(X0[0], t, p=P[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(batch.run(0).x, dp.x, rtol=0, atol=1e-5)
