"""The fixed point's multipliers from the compiled stride Jacobian (``multipliers="variational"``,
``--multipliers variational``) against the default differences and the scipy reference.

References: :mod:`tests.reference.slip_runner` (``solve_ivp`` with events; its multiplier is a
Richardson-extrapolated difference of brentq-refined strides at rtol 1e-12) and the logistic map's
closed form ``x* = 1 - 1/r``, ``mu = 2 - r``.

Measured on the shipped ``slip-runner`` at k = 20 kN/m, alpha = 68 deg and the gait's default
strides (rtol 1e-10): the variational multiplier -0.1613076299 is 5.5e-10 from the reference's
-0.1613076305, the differences' -0.1613074406 1.9e-7 from it; both take the same Newton
iterates (the fixed point is the same to the last bit). Asserted: 1e-8 and the issue's 1e-6.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bondgraph.errors import ModelError
from bondleg.cli import main
from bondleg.gait import analyse, setup_gait
from bondleg.runtime import load_model
from gaits import ReturnMap, find_fixed_point
from tests.gaits.maps import logistic_stride
from tests.reference import slip_runner as ref

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def runner():
    return load_model("slip-runner")


def test_variational_multiplier_against_the_differences_and_the_reference(runner):
    kw = dict(hold=[("energy", None)], overrides={"alpha": 68 * DEG})
    fd = analyse(setup_gait(runner, **kw)).points[0]
    var_setup = setup_gait(runner, multipliers="variational", **kw)
    assert var_setup.multipliers == "variational"
    var = analyse(var_setup).points[0]
    assert fd.ok and var.ok and fd.stable and var.stable
    assert (fd.jacobian_source, var.jacobian_source) == ("richardson", "variational")
    # the same Newton: the same fixed point; the variational Jacobian replaces the half-step
    # differences (3 strides) by one variational stride
    assert var.value("body_y") == fd.value("body_y")
    assert var.strides == fd.strides - 2
    assert math.isnan(var.jacobian_error) and fd.jacobian_error > 0
    want = ref.fixed_points(ref.params(20000.0, 68 * DEG))[0]
    assert abs(var.value("body_y") - want.y) < 1e-8
    assert abs(var.multipliers[0].real - want.multiplier) < 1e-8  # measured 5.5e-10
    assert abs(fd.multipliers[0].real - want.multiplier) < 1e-6  # measured 1.9e-7
    assert abs(var.multipliers[0].real - fd.multipliers[0].real) < 1e-6
    assert var.multipliers[0].imag == 0.0


def _logistic_map(multiplier_jacobian):
    return ReturnMap(logistic_stride, ("x",), [0.5], param_names=("r",), params=[2.5],
                     stride_tol=1e-14, multiplier_jacobian=multiplier_jacobian)


def _logistic_jacobian(X, P):
    Xn, per, st = logistic_stride(X, P)
    Phi = (P[:, 0] * (1.0 - 2.0 * X[:, 0]))[:, None, None]
    return Xn, Phi, per, st


def _failing_jacobian(X, P):
    Xn, Phi, per, st = _logistic_jacobian(X, P)
    return Xn, Phi, per, np.full(X.shape[0], 5)


def test_multiplier_jacobian_is_used_at_the_fixed_point_only():
    calls = []

    def counted(X, P):
        calls.append(X.shape[0])
        return _logistic_jacobian(X, P)

    fp = find_fixed_point(_logistic_map(counted))
    assert fp.ok and fp.jacobian_source == "variational"
    assert calls == [1]  # once, at the converged point
    # Newton stops within xtol = 1e-10 of x* (measured 3.9e-12); J = r (1 - 2 x) is exact, so
    # the multiplier is off by 2 r times that (measured 2e-11)
    assert abs(fp.value("x") - (1.0 - 1.0 / 2.5)) < 1e-10
    assert abs(fp.multipliers[0].real - (2.0 - 2.5)) < 1e-9


def test_a_failing_multiplier_jacobian_falls_back_to_the_differences():
    fp = find_fixed_point(_logistic_map(_failing_jacobian))
    assert fp.ok and fp.jacobian_source == "richardson"
    # the map is quadratic: the extrapolated central difference is exact to rounding
    assert abs(fp.multipliers[0].real + 0.5) < 1e-8


def test_multiplier_jacobian_must_be_callable():
    from gaits import GaitError

    with pytest.raises(GaitError, match="multiplier_jacobian"):
        _logistic_map(42)


def test_refusals_are_clear(runner, capsys):
    with pytest.raises(ModelError, match="choose one of differences, variational"):
        setup_gait(runner, multipliers="exact")
    with pytest.raises(ModelError, match="one section crossing per map step"):
        setup_gait(runner, multipliers="variational", strides=2)
    # the walker's section is its heel-strike guard: refused before any kernel is compiled
    with pytest.raises(ModelError, match="also the guard of transition 'heel-strike'"):
        setup_gait(load_model("compass-walker"), multipliers="variational")
    code = main(["gait", "--model", "slip-runner", "--hold", "energy", "--multipliers",
                 "variational", "--vary", "k=15000:20000:2", "--vary", "alpha=1.18:1.19:2",
                 "--workers", "2", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "runs in this process only" in err
