"""Calling the compiled driver from the user's own numba code and the kernels from C (ctypes).

The examples of docs/calling.md, checked against CompiledModel.simulate (the same bits).
"""

import ctypes

import numpy as np
import pytest

from codegen import _abi, compile_model, integrators
from tests.codegen import systems as S


@pytest.fixture(scope="module")
def ball():
    return compile_model(S.bouncing_ball())


def test_prepared_run_equals_simulate(ball):
    te = np.linspace(0.0, 0.5, 26)
    run = ball.prepare_run(te, outputs=True, rtol=1e-9, atol=1e-12)
    for h0 in (1.0, 2.0, 3.5):
        assert run.run_into([h0, 0.0]) == 0
        ref = ball.simulate([h0, 0.0], te, outputs=True, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(run.x[:run.n_out], ref.x)
        np.testing.assert_array_equal(run.y[:run.n_out], ref.y)
        got = run.result()
        assert got.status == ref.status and got.n_rhs == ref.n_rhs
    # the closed form h0 - g t^2 / 2 of the last run, at the tolerance
    np.testing.assert_allclose(run.x[:, 0], 3.5 - 9.81 * te**2 / 2, rtol=0, atol=1e-9)


def test_driver_from_user_numba_code(ball):
    numba = pytest.importorskip("numba")
    te = np.linspace(0.0, 0.4, 5)
    run = ball.prepare_run(te, rtol=1e-9, atol=1e-12)
    integrate = integrators.module().integrate

    @numba.njit
    def final_heights(x0s, kern, x0, p, te, ut, uv, atol, fopt, iopt, ev, modes, mode_p, trans,
                      ox, oy, om, el, tl, sl, info, finfo, xf):
        out = np.empty(x0s.shape[0])
        for i in range(x0s.shape[0]):
            x0[:] = x0s[i]
            integrate(kern, x0, p, te, ut, uv, atol, fopt, iopt, ev, modes, mode_p, trans,
                      ox, oy, om, el, tl, sl, info, finfo, xf)
            out[i] = xf[0]
        return out

    X0 = np.array([[1.0, 0.0], [2.0, 1.0], [5.0, -2.0]])
    got = final_heights(X0, *run.args)
    want = [ball.simulate(x, te, rtol=1e-9, atol=1e-12).x[-1, 0] for x in X0]
    np.testing.assert_array_equal(got, want)
    assert run.info[_abi.I_STATUS] == 0


def test_kernels_from_c_by_address(ball):
    D = ctypes.POINTER(ctypes.c_double)
    addr = ball.kernel_addresses()
    rhs = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, D, D, D, D)(addr["rhs"])
    outputs = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, D, D, D, D)(addr["outputs"])
    x = np.array([0.7, -1.3])
    u = np.zeros(1)
    p = ball.params(m=0.3, g=9.0)
    xdot, y = np.empty(2), np.empty(ball.n_outputs)
    assert rhs(0.0, *(v.ctypes.data_as(D) for v in (x, u, p, xdot))) == 0
    np.testing.assert_array_equal(xdot, ball.rhs(0.0, x, p))
    np.testing.assert_allclose(xdot, [-1.3, -9.0], rtol=0, atol=1e-15)  # h' = v, v' = -g
    assert outputs(0.0, *(v.ctypes.data_as(D) for v in (x, u, p, y))) == 0
    np.testing.assert_array_equal(y, ball.outputs(0.0, x, p))
    # a zero mass makes M singular: the kernel returns 1 + the state's index
    p0 = ball.params(m=0.0)
    assert rhs(0.0, *(v.ctypes.data_as(D) for v in (x, u, p0, xdot))) == 2


def test_build_args_are_in_the_abi_order(ball):
    """execute() calls the driver with build_args' values in order: it must be the ABI's."""

    run = ball.prepare_run(np.linspace(0, 1, 3))
    assert tuple(run.named) == _abi.INTEGRATE_ARGS
    assert run.args == tuple(run.named.values())


@pytest.mark.parametrize("x0, t_eval, p, what", [
    ("abc", [0.0, 1.0], None, "`x0` must be numbers"),
    ([0.0, "x"], [0.0, 1.0], None, "`x0` must be numbers"),
    ({"a": 1}, [0.0, 1.0], None, "`x0` must be numbers"),
    ([0.0, 0.0], ["a", "b"], None, "`t_eval` must be numbers"),
    ([0.0, 0.0], [0.0, 1.0], "xyz", "`p` must be numbers"),
])
def test_text_for_numbers_is_a_clear_error(ball, x0, t_eval, p, what):
    """Strings or a dict where the API takes numbers: a CodegenError naming the argument (it was
    numpy's bare 'could not convert string to float'), on the first call and on a repeat."""
    from codegen.errors import CodegenError

    ball.simulate(np.zeros(ball.n_states), [0.0, 1.0])  # a plan exists: the repeat path
    for _ in range(2):
        with pytest.raises(CodegenError, match=what):
            ball.simulate(x0, t_eval, p=p)
