"""Drift of the loop residuals over 60 s, with and without the hold (Mechanism.stabilise).

The compiled runs are slow tests (a kernel compile each, about 20 s cold).
"""

import numpy as np
import pytest

from codegen import compile_model

from . import denominators


@pytest.fixture(scope="module")
def held(examples):
    mech = examples("fourbar")
    cm = compile_model(mech.derive(hold=2.0))
    return mech, cm


def _residual(mech, cm, k, t, rtol=1e-6, atol=1e-9):
    x0 = mech.state_vector(mech.initial_state(), cm.state_names)
    res = cm.simulate(x0, t, p=cm.params(loop_hold=k), rtol=rtol, atol=atol, outputs=True)
    assert res.success, res.message
    iy = [cm.output_names.index("loop_D_x"), cm.output_names.index("loop_D_y")]
    return np.hypot(res.y[:, iy[0]], res.y[:, iy[1]]), res


@pytest.mark.slow
def test_the_hold_bounds_the_drift_over_60_s(held):
    mech, cm = held
    t = np.linspace(0.0, 60.0, 6001)
    plain, _ = _residual(mech, cm, 0.0, t)
    hold, _ = _residual(mech, cm, 2.0, t)
    first, last = t <= 10, t >= 50
    # without: grows linearly (measured 1.3e-8 m in the first 10 s, 6.2e-8 m at 60 s)
    assert plain[last].max() > 3 * plain[first].max()
    # with k = 2/s: bounded (measured 1.1e-8 m in both windows; mean 1e-9 m against 2.8e-8 m)
    assert hold[last].max() < 2 * hold[first].max()
    assert hold[last].max() < 0.5 * plain[last].max()
    assert hold.mean() < 0.1 * plain.mean()


@pytest.mark.slow
def test_the_hold_leaves_the_motion_alone(held):
    mech, cm = held
    t = np.linspace(0.0, 5.0, 501)
    _, r0 = _residual(mech, cm, 0.0, t, rtol=1e-11, atol=1e-12)
    _, r1 = _residual(mech, cm, 2.0, t, rtol=1e-11, atol=1e-12)
    assert np.max(np.abs(r0.x - r1.x)) < 5e-9  # measured 8.5e-11: the same solution


def test_the_hold_adds_no_denominator_but_the_loop_determinant(examples):
    mech = examples("fourbar")
    rep = denominators.check(mech, mech.derive(hold=2.0), n=720)
    assert not rep.bad, rep.bad
