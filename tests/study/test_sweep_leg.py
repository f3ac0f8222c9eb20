"""Step 1 on the Linkage Leg: a zeroed subset in the batched sweep equals the graph rebuilt without it."""

import numpy as np
import pytest

import codegen
from bondgraph import derive
from bondleg import leg
from bondleg.study import StudyConfig, step1
from bondleg.study.setup import resolve_cases
from leg_models import linkage_leg as LL
from leg_models.parameters import load_case


@pytest.fixture(scope="module")
def sweep():
    cfg = StudyConfig(cases=("3",), rtol=1e-11, atol=1e-12)
    (case,) = resolve_cases(cfg)
    return step1.run(case, "stance", cfg)


def test_sweep_shape_and_singular_status(sweep):
    assert sweep.n_simulations >= 127
    assert len(sweep.subsets) == 127 and max(sweep.level) == 6
    assert np.all(np.isfinite(sweep.costs[sweep.status >= 0]))


@pytest.mark.parametrize("zero", [("m2",), ("m4", "I3")])
def test_zeroed_subset_equals_rebuilt_graph(sweep, zero):
    lp = load_case(3)
    i = sweep.index(tuple(zero))
    th1_sweep = sweep.trajectories[i, :, 0]
    n = int(np.sum(np.isfinite(th1_sweep)))
    system = derive(LL.build(without=zero))
    cm = codegen.compile_model(system)
    pv, _ = leg.phase_inputs(lp, "stance", zero)
    x0 = LL.initial_state(lp, "stance", cm.state_names)
    r = cm.simulate(x0, sweep.t[:n], cm.params(**pv), rtol=1e-11, atol=1e-12)
    th1, th2 = LL.hip_knee(r.x, cm.state_names)
    assert np.max(np.abs(th1 - th1_sweep[:n])) < 1e-9
    qk = sweep.trajectories[i, :n, 1]  # th2 - th2_rest
    assert np.max(np.abs((th2 - lp.knee_rest) - qk)) < 1e-9
