"""Step 1 on the Linkage Leg: a zeroed subset in the batched sweep equals the graph rebuilt without
it, and the singular subsets are reported as such.  (Costs and trajectories against the
independent reference: tests/leg_models/test_leg_sweep.py.)"""

import numpy as np
import pytest

from leg_models import linkage_leg as LL
from leg_models.parameters import load_case
from tests.leg_models import project as P

_PIVOT = ("Singular mass matrix: the pivot of the row of state `robot_vx` (index 2) is below "
          "1e-12 times the largest diagonal entry at t = 0; a parameter that zeroes that row's "
          "inertia (mass, inductance, ...) makes M singular, and so do inertias more than 12 orders "
    "of magnitude apart (an extreme value)")


@pytest.fixture(scope="module")
def sweep():
    return P.study_step1(load_case(3), "stance", 1e-11, 1e-12)


def test_sweep_shape_and_singular_status(sweep):
    assert sweep.n_simulations == 130  # 127 subsets and 3 retries
    assert len(sweep.subsets) == 127 and max(sweep.level) == 6
    failed = {sweep.subsets[i] for i in range(127) if sweep.status[i] < 0}
    # no mass left anywhere: M has no translational inertia, with either method
    assert failed == {("m1", "m2", "m3", "m4", "mrobot"), ("m1", "m2", "m3", "m4", "mrobot", "I3"),
                      ("m1", "m2", "m3", "m4", "mrobot", "I4")}
    for z in failed:
        i = sweep.index(z)
        assert sweep.status[i] == -1 and sweep.retried[i]
        assert sweep.messages[i] == f"dopri5: {_PIVOT}; rosenbrock23: {_PIVOT}"
        assert np.isinf(sweep.costs[i]) and i not in sweep.ranking[sweep.level[i]]
    ok = sweep.status >= 0
    assert np.all(np.isfinite(sweep.costs[ok])) and np.all(sweep.status[ok] == 0)


@pytest.mark.slow
@pytest.mark.parametrize("zero", [("m2",), ("m4", "I3")])
def test_zeroed_subset_equals_rebuilt_graph(sweep, zero):
    """About 30 s each with an empty kernel cache (a fresh derive and compile)."""
    lp = load_case(3)
    i = sweep.index(tuple(zero))
    th1_sweep = sweep.trajectories[i, :, 0]
    n = int(np.sum(np.isfinite(th1_sweep)))
    assert n == len(sweep.t) == 157
    cm = P.rebuilt(tuple(zero))
    x0 = LL.initial_state(lp, "stance", cm.state_names)
    r = cm.simulate(x0, sweep.t[:n], cm.params(**P.params(lp, "stance", zero)), events=False,
                    rtol=1e-11, atol=1e-12)
    th1, th2 = LL.hip_knee(r.x, cm.state_names)
    # measured 2.2e-15 rad and 3.8e-15 rad
    assert np.max(np.abs(th1 - th1_sweep[:n])) < 4e-13
    qk = sweep.trajectories[i, :n, 1]  # th2 - th2_rest
    assert np.max(np.abs((th2 - lp.knee_rest) - qk)) < 4e-13
