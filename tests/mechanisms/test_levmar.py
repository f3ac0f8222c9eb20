"""mechanisms.levmar (MINPACK's Levenberg-Marquardt without scipy) against scipy's
``least_squares(method="lm")``, which runs MINPACK's lmder, and a textbook case.

The assembly of a closed chain takes the branch its start leads to, so the two must
not only both converge but find the same solution from the same far start. Measured
on 200 random systems of sines and cosines (the form of loop equations) from starts
in [-3, 3]: where scipy found a root, the two agreed to 2e-15; where it found a
minimum with a residual left (no root, or more rows than unknowns), to 5e-8, where
the cost is flat (it agrees to 1e-13). The tolerances: 1e-12 and 1e-6.
"""

import numpy as np
import pytest
from scipy.optimize import least_squares

from mechanisms.levmar import levenberg_marquardt


def _system(rng, k, square):
    A = rng.normal(size=(k + 1, k))
    B = rng.normal(size=(k + 1, k))
    c = 0.3 * rng.normal(size=k + 1)
    rows = slice(0, k) if square else slice(0, k + 1)

    def fun(x):
        return (A @ np.sin(x) + B @ np.cos(x) + c)[rows]

    def jac(x):
        return (A * np.cos(x) - B * np.sin(x))[rows]

    return fun, jac


@pytest.mark.parametrize("square", [True, False])
def test_same_solution_as_scipy_minpack(square):
    rng = np.random.default_rng(11 if square else 12)
    worst = {"root": 0.0, "minimum": 0.0}
    for _ in range(100):
        k = int(rng.integers(1, 7))
        fun, jac = _system(rng, k, square)
        x0 = rng.uniform(-3.0, 3.0, size=k)
        ref = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15, max_nfev=200 * (k + 1))
        got = levenberg_marquardt(fun, jac, x0, max_nfev=200 * (k + 1))
        kind = "root" if np.sum(fun(ref.x) ** 2) < 1e-24 else "minimum"
        worst[kind] = max(worst[kind], float(np.max(np.abs(got - ref.x))))
        assert abs(np.sum(fun(got) ** 2) - np.sum(fun(ref.x) ** 2)) <= 1e-13
    print(worst)
    assert worst["root"] <= 1e-12
    assert worst["minimum"] <= 1e-6


def test_rosenbrock():
    # r = (10 (x2 - x1^2), 1 - x1): the minimum (1, 1), from the classical start
    def fun(x):
        return np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])

    def jac(x):
        return np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])

    x = levenberg_marquardt(fun, jac, [-1.2, 1.0], max_nfev=600)
    assert np.max(np.abs(x - 1.0)) <= 1e-12


def test_too_few_residuals():
    with pytest.raises(ValueError, match="at least as many residuals"):
        levenberg_marquardt(lambda x: x[:1], lambda x: np.eye(2)[:1], [1.0, 2.0], max_nfev=10)
