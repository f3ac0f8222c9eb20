"""The Jacobian of a hybrid stride (variational equations with saltation at touchdown and
lift-off) against central differences of compiled strides, on the spring-mass runner; and
the same Jacobian given to the gaits package."""

import numpy as np
import pytest

from codegen import compile_model
from codegen.hybrid import compile_hybrid
from codegen.hybrid_jacobian import stride_jacobian
from tests.codegen.hybrid_models import slip


@pytest.fixture(scope="module")
def runner():
    system, events, hy = slip()
    cm = compile_model(system, events=events)
    ch = compile_hybrid(cm, hy, system)
    jac = stride_jacobian(ch, system, events=events, rtol=1e-11, atol=1e-13)
    return cm, ch, jac


def _strides(ch, X, p):
    r = ch.strides(X, np.repeat(p[None], len(X), axis=0), n=1, rtol=1e-12, atol=1e-14)
    assert np.all(r.status == 2)
    return r.x


def test_against_central_differences(runner):
    cm, ch, jac = runner
    p = cm.default_params()
    for x0 in ([0.0, 1.0, 5.0, 0.0], [0.3, 1.05, 4.6, 0.0]):
        x0 = np.array(x0)
        Xn, Phi, per, st = jac(x0[None], p[None])
        assert st[0] == 0 and per[0] > 0
        np.testing.assert_allclose(Xn[0], _strides(ch, x0[None], p)[0], atol=1e-9)
        # columns of the coordinates that stay on the apex section (body_vy = 0 there)
        for j in range(3):
            h = 1e-5
            a, b = x0.copy(), x0.copy()
            a[j] += h
            b[j] -= h
            Xa, Xb = _strides(ch, np.stack([a, b]), p)
            ref = (Xa - Xb) / (2 * h)
            # measured: 1.6e-9 (the differences' truncation and the strides' tolerance)
            np.testing.assert_allclose(Phi[0][:, j], ref, atol=2e-7 * max(1, np.abs(ref).max()))
        # the section's own row: body_vy stays 0 on the next apex
        np.testing.assert_allclose(Phi[0][3], 0.0, atol=1e-9)


def test_gaits_uses_it(runner):
    from gaits import ReturnMap
    from gaits.jacobians import evaluate_with_jacobian

    cm, ch, jac = runner
    p = cm.default_params()

    def stride(X, P):
        r = ch.strides(X, P, n=1, rtol=1e-11, atol=1e-13)
        return r.x, r.t, np.where(r.status == 2, 0, r.status)

    names = cm.state_names
    x_ref = [0.0, 1.0, 5.0, 0.0]
    common = dict(section={"body_vy": 0.0}, ignore=("body_x",), param_names=cm.param_names,
                  params=p)
    fd = ReturnMap(stride, names, x_ref, **common)
    an = ReturnMap(stride, names, x_ref, jacobian=jac, **common)
    Z = np.array([[1.0, 5.0]])
    Jfd = evaluate_with_jacobian(fd, Z).jacobian
    Jan = evaluate_with_jacobian(an, Z).jacobian
    # gaits' own differences (its default steps) are the less accurate here: measured 1.1e-5
    # relative from the variational Jacobian, which matches 2e-7 differences above
    np.testing.assert_allclose(Jan, Jfd, rtol=5e-5, atol=1e-7)
    # the runner conserves its energy E = m g y + m vx^2 / 2 at the apex: grad E(P(z)) DP(z)
    # = grad E(z) (the identity differentiated), to the strides' tolerance
    m, g = p[cm.param_index["m"]], p[cm.param_index["g"]]
    Xn = jac(np.array([[0.0, 1.0, 5.0, 0.0]]), p[None])[0][0]
    np.testing.assert_allclose(np.array([m * g, m * Xn[2]]) @ Jan[0], [m * g, m * 5.0],
                               rtol=1e-8)
