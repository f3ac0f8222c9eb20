"""Forward sensitivities: the mass-spring-damper's closed form differentiated by sympy, and
central differences of whole runs of the Linkage Leg swing."""

import numpy as np
import pytest
import sympy as sp

from bondleg.runtime import load_model
from codegen import compile_model
from codegen.derivatives import compile_derivatives
from codegen.errors import CodegenError
from codegen.sensitivity import simulate_sensitivities
from tests.codegen import systems as S


def test_msd_closed_form():
    system = S.msd()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("sens", "jac_out"), sens_params=("m", "c", "k"))
    te = np.linspace(0, 5, 51)
    r = simulate_sensitivities(d, [1.0, 0.0], te, rtol=1e-10, atol=1e-12)
    assert r.success and r.S.shape == (51, 2, 3)
    t, m, c, k = sp.symbols("t m c k", positive=True)
    a = c / (2 * m)
    wd = sp.sqrt(k / m - a**2)
    x = sp.exp(-a * t) * (sp.cos(wd * t) + a / wd * sp.sin(wd * t))  # x(0) = 1, v(0) = 0
    vals = {m: 1.0, c: 0.4, k: 4.0}
    for j, q in enumerate((m, c, k)):
        dx = sp.lambdify(t, sp.diff(x, q).subs(vals))(te)
        dv = sp.lambdify(t, sp.diff(x, t, q).subs(vals))(te)
        # measured (error_control "state"): 2.3e-10 (m), 1.2e-10 (c), 5.8e-11 (k)
        np.testing.assert_allclose(r.S[:, 0, j], dx, atol=5e-9)
        np.testing.assert_allclose(r.S[:, 1, j], dv, atol=5e-9)
    # output sensitivity: F_spring = -k x -> d/dk = -x - k dx/dk
    i = r.output_names.index("F_spring")
    np.testing.assert_allclose(r.dy[:, i, 2], -r.x[:, 0] - 4.0 * r.S[:, 0, 2], atol=1e-12)


# measured largest errors against the closed form at rtol 1e-8 (m, c, k):
#   dopri5        state 2.3e-8, 1.3e-8, 6.0e-9     all 1.3e-8, 7.7e-9, 3.4e-9
#   radau5        state 1.9e-9, 6.4e-10, 4.7e-10   all 1.3e-9, 7.8e-10, 3.5e-10
#   rosenbrock23  state 1.6e-5, 6.3e-6, 4.0e-6     all 1.2e-5, 4.7e-6, 3.1e-6
# the tolerance is 5x the largest of each method
_TOL = {"dopri5": 1.2e-7, "radau5": 1e-8, "rosenbrock23": 8e-5}


@pytest.mark.parametrize("method", ["dopri5", "radau5", "rosenbrock23"])
@pytest.mark.parametrize("control", ["state", "all"])
def test_msd_error_control(control, method):
    """Both step-size controls of every method against the closed form at rtol 1e-8;
    "state" takes the plain run's steps exactly (the same states, bit for bit: the
    integrators leave entries of infinite atol out of every norm), "all" more steps."""
    system = S.msd()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("sens",), sens_params=("m", "c", "k"))
    te = np.linspace(0, 5, 51)
    kw = dict(rtol=1e-8, atol=1e-10, method=method)
    r = simulate_sensitivities(d, [1.0, 0.0], te, error_control=control, **kw)
    plain = cm.simulate([1.0, 0.0], te, **kw)
    assert r.success
    if control == "state":
        assert r.n_steps == plain.n_steps
        np.testing.assert_array_equal(r.x, plain.x)
    else:
        assert r.n_steps > plain.n_steps
    t, m, c, k = sp.symbols("t m c k", positive=True)
    a = c / (2 * m)
    wd = sp.sqrt(k / m - a**2)
    x = sp.exp(-a * t) * (sp.cos(wd * t) + a / wd * sp.sin(wd * t))
    vals = {m: 1.0, c: 0.4, k: 4.0}
    for j, q in enumerate((m, c, k)):
        dx = sp.lambdify(t, sp.diff(x, q).subs(vals))(te)
        np.testing.assert_allclose(r.S[:, 0, j], dx, atol=_TOL[method])


def test_bad_error_control():
    system = S.msd()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("sens",), sens_params=("k",))
    with pytest.raises(CodegenError, match="error_control"):
        simulate_sensitivities(d, [1.0, 0.0], [0.0, 1.0], error_control="none")


def test_leg_swing_against_run_differences():
    leg = load_model("linkage-leg")
    wrt = ("m1", "m3", "I4", "kp", "kd")
    sr = leg.sensitivities("swing", 3, wrt=wrt, dt=0.05, rtol=1e-10, atol=1e-12)
    assert sr.success
    cm = leg.compiled()
    base = dict(zip(cm.param_names, leg.prepare("swing", 3)["p"]))
    for j, w in enumerate(wrt):
        h = 1e-5 * abs(base[w])
        runs = [leg.simulate("swing", 3, overrides={w: base[w] + s * h}, dt=0.05, rtol=1e-12,
                             atol=1e-14) for s in (1, -1)]
        n = min(len(runs[0].t), len(runs[1].t), len(sr.t))
        ref = (runs[0].x[:n] - runs[1].x[:n]) / (2 * h)
        scale = np.abs(ref).max()
        # measured: up to 3e-6 of the largest entry (the differences of two runs)
        np.testing.assert_allclose(sr.S[:n, :, j], ref, atol=2e-5 * scale)


def test_bad_wrt():
    from bondgraph.errors import ModelError

    with pytest.raises(ModelError, match="unknown parameter"):
        load_model("msd").sensitivities(wrt=["kk"])
