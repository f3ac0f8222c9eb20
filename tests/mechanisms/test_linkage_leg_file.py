"""The Linkage Leg as a model file (leg_models/examples/linkage_leg.toml) is leg_models.linkage_leg.

Same states (the file's floating base `robot_x, robot_y` is the built-in's hip `hip_x, hip_y`),
and the same M and F at random states and parameters, to 1e-12 relative.
"""

import numpy as np
import pytest
import sympy as sp

from bondgraph import derive
from leg_models import linkage_leg
from leg_models.parameters import load_case

RENAME = {"robot_x": "hip_x", "robot_y": "hip_y"}


@pytest.fixture(scope="module")
def both(examples):
    mech = examples("linkage-leg-file")
    return mech, mech.derive(), derive(linkage_leg.build())


def _numeric(system):
    syms = list(system.states) + list(system.params) + list(system.inputs) + [system.t]
    return sp.lambdify(syms, [system.M, system.F], "numpy", cse=True)


def test_same_states_and_parameters(both):
    mech, s_file, s_leg = both
    assert [RENAME.get(n, n) for n in s_file.state_names] == list(s_leg.state_names)
    assert set(s_file.param_names) == set(s_leg.param_names)
    for k, v in s_leg.param_defaults.items():
        assert s_file.param_defaults[k] == pytest.approx(v, rel=1e-15, abs=0)


def test_same_M_and_F_at_random_states(both):
    _, s_file, s_leg = both
    f_file, f_leg = _numeric(s_file), _numeric(s_leg)
    rng = np.random.default_rng(8)
    worst = 0.0
    for _ in range(100):
        x = rng.uniform(-3, 3, s_leg.n_states)
        p = {n: v * rng.uniform(0.5, 1.5) for n, v in s_leg.param_defaults.items()}
        u, t = rng.uniform(-1, 1), rng.uniform(0, 1)
        M0, F0 = (np.array(a, dtype=float) for a in f_leg(*x, *[p[n] for n in s_leg.param_names], u, t))
        M1, F1 = (np.array(a, dtype=float) for a in f_file(*x, *[p[n] for n in s_file.param_names], u, t))
        worst = max(worst, np.max(np.abs(M1 - M0)) / np.max(np.abs(M0)),
                    np.max(np.abs(F1 - F0)) / np.max(np.abs(F0)))
    assert worst < 1e-12, worst  # measured: 0 (the same expressions)


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_initial_states_and_parameter_sets_are_case_3(both, phase):
    mech, s_file, s_leg = both
    lp = load_case(3)
    x_leg = linkage_leg.initial_state(lp, phase, s_leg.state_names)
    x_file = mech.state_vector(mech.initial_state(phase), s_file.state_names)
    assert np.max(np.abs(x_file - x_leg)) < 1e-12
    pv = mech.param_values(mech.parameter_sets[phase])
    for k, v in linkage_leg.param_values(lp, phase).items():
        assert pv[k] == pytest.approx(v, rel=1e-12), k
    # the built-in leg's own initial state closes the parallelogram
    res = mech.check_initial_state(dict(zip([n for n in s_file.state_names], x_leg)))
    assert max(abs(v) for v in res.values()) < 1e-12


def test_denominators_of_the_leg(both):
    from . import denominators

    mech, s_file, _ = both
    rep = denominators.check(mech, s_file, n=720)
    assert [d.replace(" ", "") for d in rep.denominators] != []
    # the only zeros are the parallelogram folding flat (th2 = 0 or pi): J_D singular there
    assert rep.zeros and not rep.bad, rep.bad


@pytest.mark.slow
def test_swing_ends_at_the_touchdown_event(both):
    from codegen import compile_model

    mech, s_file, _ = both
    cm = compile_model(s_file, events=mech.events())
    x0 = mech.state_vector(mech.initial_state("swing"), cm.state_names)
    res = cm.simulate(x0, np.linspace(0.0, 2.0, 201), p=cm.params(**mech.parameter_sets["swing"]),
                      rtol=1e-10, atol=1e-12)
    assert res.status == 1 and len(res.t_events["touchdown"]) == 1
    xe = dict(zip(cm.state_names, res.x_events["touchdown"][0]))
    kin = mech.kinematics
    q = np.array([xe[c.name] for c in kin.coordinates])
    toe = mech.numeric(mech.parameter_sets["swing"]).point("foot", "O3", q)
    assert abs(toe[1]) < 1e-9 and 0.1 < res.t_events["touchdown"][0] < 2.0
