"""Step 1 (the element sweep) of the Linkage Leg, case 3, against the independent reference.

The sweep runs through ``reduction.run_sweep`` with the study's set-up (tests/leg_models/
project.py): stance on the full leg's stance window without events; swing with every subset,
the reference too, replaying the full leg's recorded hip torque (``kp = kd = 0``, ``u_scale =
J_hip(subset) / J_hip(full)``, the torque as an input table).  The cost is
``J = sum_k (deg(th1 - th1_0))^2 + (deg(th2 - th2_0))^2`` on the 1 ms grid.

The reference computes the same costs from its own runs (tests/reference/leg_mechanics.py: its
own replay table, integrated knot to knot).  Tolerances are at most about 100x the measured
differences, given in the comments.

Swing subsets without the robot body can swing the knee through th2 = 0 or +-pi, where the
parallelogram folds flat: a singular configuration of the closed four-bar (its loop determinant
a6 a8 sin(th2) vanishes, and past it the loop could close on either assembly branch). The
compiled runs stop there with status -6, "Singular configuration", naming the loop; see
:func:`test_swing_failures_are_the_flat_four_bar`.
"""

import re

import numpy as np
import pytest

from leg_models import linkage_leg as LL
from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

from . import project as P

SINGULAR = {("m1", "m2", "m3", "m4", "mrobot"), ("m1", "m2", "m3", "m4", "mrobot", "I3"),
            ("m1", "m2", "m3", "m4", "mrobot", "I4")}
_PIVOT = ("Singular mass matrix: the pivot of the row of state `robot_vx` (index 2) is below "
          "1e-12 times the largest diagonal entry at t = 0; a parameter that zeroes that row's "
          "inertia (mass, inductance, ...) makes M singular, and so do inertias more than 12 orders "
    "of magnitude apart (an extreme value)")
SINGULAR_MESSAGE = f"dopri5: {_PIVOT}; rosenbrock23: {_PIVOT}"
#: status of a run stopped at a singular configuration of a closed chain
FLAT = -6
FLAT_MESSAGE = re.compile(r"^Singular configuration: the closed loop through foot, tendon lost "
                          r"rank at t = [0-9.e-]+ \(its determinant (crossed|reached) zero\)")

#: the reference's costs (deg^2), DOP853 at rtol 1e-12 (stable to 1e-12 relative at 1e-13)
REF_COSTS = {
    "stance": {("m1",): 37.12661994393378, ("I3",): 0.24720089225651257,
               ("m2", "m4", "I3", "I4"): 19.684957893807663,
               ("m1", "m2", "m3", "m4", "I3", "I4"): 145.35390286411095,
               ("mrobot",): 10147.496578735208},
    "swing": {("m2",): 3177.9867339189927, ("m2", "m3"): 92049.22780775008,
              ("m2", "m4", "I3", "I4"): 2269.064277988008, ("I3", "I4"): 390.38513254157954,
              ("m1", "m2", "m3", "m4", "I3", "I4"): 964858.6489784876},
}

@pytest.fixture(scope="module")
def lp():
    return load_case(3)


@pytest.fixture(scope="module")
def sweeps(lp):
    cache = {}

    def get(phase, rtol, atol):
        key = (phase, rtol, atol)
        if key not in cache:
            cache[key] = P.sweep(lp, phase, rtol=rtol, atol=atol)
        return cache[key]

    return get


@pytest.fixture(scope="module")
def ref_base():
    return {"stance": ref.simulate("stance", 3), "swing": ref.simulate("swing", 3, hip="replay")}


def _ref_run(phase, zero, t_end):
    if phase == "stance":
        return ref.simulate("stance", 3, zero=zero, liftoff=False, t_end=t_end)
    return ref.simulate("swing", 3, zero=zero, hip="replay")


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_singular_subsets_are_exactly_those_without_mass(sweeps, lp, phase):
    """For all 127 subsets: the reference's M at the initial state is singular exactly where the
    sweep reports a singular mass matrix; those runs are retried, excluded, never ranked."""
    sw = sweeps(phase, 1e-8, 1e-10)
    assert len(sw.subsets) == 127 and max(sw.level) == 6 and sw.n_simulations == 130
    c = ref.read_case(3)
    q0 = c.stance_state()[0] if phase == "stance" else c.swing_state()[0]
    M_fn, _ = ref.mass_matrix_and_forcing(phase)
    excluded = {i for i, _ in sw.excluded}
    for i, z in enumerate(sw.subsets):
        singular, _ = ref.is_singular(M_fn(q0, ref.param_vector(3, phase, zero=z)))
        assert singular == (z in SINGULAR), z
        if z in SINGULAR:
            assert sw.status[i] == -1 and sw.messages[i] == SINGULAR_MESSAGE
            assert sw.retried[i] and sw.methods[i] == "rosenbrock23" and np.isinf(sw.costs[i])
            assert i in excluded and i not in sw.ranking[sw.level[i]]
            assert sw.t_end[i] == 0.0
        elif sw.status[i] == FLAT:  # swing without the robot body: the flat four-bar
            assert phase == "swing" and "mrobot" in z and not sw.retried[i], z
            assert i in excluded and np.isinf(sw.costs[i])
        else:
            assert sw.status[i] == 0 and not sw.retried[i] and np.isfinite(sw.costs[i]), z
    assert not np.any(np.isnan(sw.costs))
    assert all(sw.best[lev] is not None for lev in sw.levels)


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_grid_and_reference_subset(sweeps, lp, ref_base, phase):
    sw = sweeps(phase, 1e-8, 1e-10)
    if phase == "stance":
        # the full leg's stance window: t = k ms, then its lift-off (measured 4.1e-14 s off)
        assert len(sw.t) == 157 and sw.t[-2] == pytest.approx(0.155, abs=1e-15)
        assert sw.t[-1] == pytest.approx(ref_base["stance"].t_liftoff, abs=5e-12)
    else:
        assert len(sw.t) == 631 and sw.t[-1] == pytest.approx(0.63, abs=1e-15)
    assert sw.subsets[0] == () and sw.costs[0] == 0.0 and sw.status[0] == 0
    # the reference subset (nothing removed) against the reference: measured 3.6e-10 rad
    # (stance) and 5.6e-7 rad (swing replay at rtol 1e-8)
    q, _ = ref_base[phase].at(sw.t)
    err = np.abs(sw.trajectories[0] - np.c_[q[:, 2], q[:, 3] - lp.knee_rest]).max()
    assert err < (3.6e-8 if phase == "stance" else 5.6e-5), err


@pytest.mark.parametrize("rtol, atol, tol", [(1e-8, 1e-10, 1e-6), (1e-10, 1e-12, 6e-9)])
def test_stance_costs_equal_reference(sweeps, ref_base, rtol, atol, tol):
    """Pinned costs: each J from the reference's own runs (J measured to agree to 8.6e-9
    relative at rtol 1e-8, 5.6e-11 at rtol 1e-10)."""
    sw = sweeps("stance", rtol, atol)
    for zero, J in REF_COSTS["stance"].items():
        r = _ref_run("stance", zero, sw.t[-1])
        assert ref.sweep_cost(r, ref_base["stance"], sw.t) == pytest.approx(J, rel=1e-10)
        assert sw.costs[sw.index(zero)] == pytest.approx(J, rel=tol), zero


@pytest.mark.parametrize("rtol, atol, tol", [(1e-8, 1e-10, 4e-3), (1e-10, 1e-12, 3e-4)])
def test_swing_costs_equal_reference(sweeps, ref_base, rtol, atol, tol):
    """Pinned costs of the hip-torque replay (J measured to agree to 4.2e-5 relative at rtol
    1e-8, 3.3e-6 at rtol 1e-10: the input table's knots limit the compiled integrator)."""
    sw = sweeps("swing", rtol, atol)
    for zero, J in REF_COSTS["swing"].items():
        if rtol == 1e-8:  # the reference's cost once (the pinned value), not per tolerance
            r = _ref_run("swing", zero, None)
            assert ref.sweep_cost(r, ref_base["swing"], sw.t) == pytest.approx(J, rel=1e-10)
        assert sw.costs[sw.index(zero)] == pytest.approx(J, rel=tol), zero


def test_swing_best_subsets_and_u_scale(sweeps, lp):
    """The best subsets of the swing sweep (the study's Table 4 rows of case 3), and the replay
    scale each subset ran with: J_hip(subset) / J_hip(full) from the reference's J_hip."""
    sw = sweeps("swing", 1e-8, 1e-10)
    best = {lev: sw.best_subset(lev) for lev in sw.levels}
    # step 1 keeps {m2, m3} (and the body) at level 4 and {m3} at level 5 (README)
    assert best == {0: (), 1: ("I4",), 2: ("m4", "I3"), 3: ("m4", "I3", "I4"),
                    4: ("m1", "m4", "I3", "I4"), 5: ("m1", "m2", "m4", "I3", "I4"),
                    6: ("m1", "m2", "m3", "m4", "I3", "I4")}
    stance = sweeps("stance", 1e-8, 1e-10)
    assert stance.best_subset(6) == ("m1", "m2", "m3", "m4", "I3", "I4")
    assert stance.best_subset(4) == ("m3", "m4", "I3", "I4")
    for zero in [("m2",), ("m2", "m4", "I3", "I4"), ("mrobot", "I3")]:
        pr = ref.param_vector(3, "swing", zero=zero, hip="replay")
        pv = P.params(lp, "swing", zero, hip="replay")
        assert pv["u_scale"] == pytest.approx(pr[ref.PARAM_NAMES.index("u_scale")], rel=1e-15)


def test_study_step1_is_this_sweep(sweeps, lp):
    """The study's step 1 runs exactly the sweep tested here (bitwise equal costs)."""
    for phase in ("stance", "swing"):
        mine = sweeps(phase, 1e-8, 1e-10)
        study = P.study_step1(lp, phase, 1e-8, 1e-10)
        assert study.subsets == mine.subsets
        np.testing.assert_array_equal(study.costs, mine.costs)
        np.testing.assert_array_equal(study.status, mine.status)
        np.testing.assert_array_equal(study.t, mine.t)


def _flat_failures(sw):
    return {z: int(sw.status[i]) for i, z in enumerate(sw.subsets)
            if sw.status[i] < 0 and z not in SINGULAR}


@pytest.mark.parametrize("rtol, atol", [(1e-8, 1e-10), (1e-11, 1e-12)])
def test_swing_failures_are_the_flat_four_bar(sweeps, lp, rtol, atol):
    """Every swing run that fails (besides the 3 singular subsets) is a leg without the robot
    body whose free knee reaches th2 = 0 or +-pi: the flat four-bar. The run stops there with
    status -6 naming the loop, at either tolerance (the kernels' guard stops it before the step
    size collapses on the vanishing determinant, the event if a step would cross it); the
    state just before the stop is flat. Measured: the same 45 subsets at rtol 1e-8 and 1e-11
    (before, 25 collapsed at 1e-11 and the others stepped over at 1e-8)."""
    sw = sweeps("swing", rtol, atol)
    failed = _flat_failures(sw)
    assert len(failed) == 45 and all("mrobot" in z for z in failed), failed
    assert set(failed.values()) == {FLAT}
    cm = P.compiled_leg()
    x0 = P.initial_state(lp, "swing", cm.state_names)
    u = P.replay_table(lp)
    worst = 0.0
    for z in failed:
        i = sw.index(z)
        assert FLAT_MESSAGE.match(sw.messages[i]), sw.messages[i]
        assert not sw.retried[i]  # a property of the model: no retry with another method
        # the same subset sampled every microsecond around the stop: where it stops, the knee
        # is straight or folded
        p = cm.params(**P.params(lp, "swing", z, hip="replay"))
        te = np.concatenate([[0.0], np.linspace(sw.t_end[i] - 2e-3, sw.t_end[i] + 2e-3, 4001)])
        r = cm.simulate(x0, te, p, u=u, events=False, rtol=rtol, atol=atol, method="dopri5")
        assert r.status == FLAT, (z, r.message)
        _, th2 = LL.hip_knee(r.x, cm.state_names)
        worst = max(worst, abs(np.sin(th2[-1])))
    # the run stops at the start of the step whose stages reach the flat four-bar (a step is
    # at most the 1 ms between the table's knots; the knee spins at up to ~40 rad/s there):
    # measured |sin th2| <= 0.035 at the last sample
    assert worst < 0.1


def test_flat_four_bar_crossings_in_the_reference():
    """The reference (minimal coordinates, the parallelogram built in: no loop, no singularity)
    integrates the failing subsets and shows their knees crossing sin(th2) = 0 within 1 us of
    where the compiled runs stop (three subsets; all 25 in the slow test below)."""
    sw_t_end = {("mrobot", "I3"): 0.377790379, ("m1", "mrobot"): 0.160416034,
                ("m2", "m4", "mrobot", "I3", "I4"): 0.429620039}  # from the rtol 1e-11 sweep
    for z, t_stop in sw_t_end.items():
        r = ref.simulate("swing", 3, zero=z, hip="replay")
        assert r.status == "ok", r.message
        t = np.linspace(t_stop - 1e-4, t_stop + 1e-4, 2001)
        s = np.sin(r.at(t)[0][:, 3])
        crossing = t[np.nonzero(np.sign(s[1:]) != np.sign(s[:-1]))[0]]
        assert len(crossing) == 1 and abs(crossing[0] - t_stop) < 1e-5, (z, crossing)  # 1e-6 s


def test_the_flat_four_bar_stops_the_run_instead_of_switching_branch(lp):
    """Passing the flat four-bar (th2 = -pi at t = 0.123 s) once let DOPRI5 step onto the
    anti-parallelogram branch at rtol 1e-11 and report success, th2 ending 6.46 rad from the
    reference. Now the run stops at the crossing, having kept the parallelogram up to there."""
    z = ("m1", "m2", "m4", "mrobot", "I4")
    cm = P.compiled_leg()
    x0 = P.initial_state(lp, "swing", cm.state_names)
    r = cm.simulate(x0, P.grid(lp.swing_duration), cm.params(**P.params(lp, "swing", z, hip="replay")),
                    u=P.replay_table(lp), events=False, rtol=1e-11, atol=1e-12)
    assert r.status == FLAT and FLAT_MESSAGE.match(r.message), r.message
    assert 0.12 < r.t_reached < 0.125  # the reference crosses th2 = -pi at 0.123 s
    i = cm.state_index
    assert np.max(np.abs(r.x[:, i["foot_theta"]] - r.x[:, i["thigh_theta"]])) < 1e-6


@pytest.mark.slow
def test_every_swing_subset_equals_reference(sweeps, lp):
    """All 124 non-singular swing subsets at the study's rtol 1e-8 against the reference's
    replay (about 1 s each in the reference): with the robot body the knee never reaches the
    flat four-bar; without it, it may, and those runs stop there (status -6)."""
    sw = sweeps("swing", 1e-8, 1e-10)
    worst = {True: 0.0, False: 0.0}
    for i, z in enumerate(sw.subsets):
        if z in SINGULAR or sw.status[i] == FLAT:
            continue
        r = ref.simulate("swing", 3, zero=z, hip="replay")
        assert r.status == "ok", r.message
        q, _ = r.at(sw.t)
        e = np.abs(sw.trajectories[i] - np.c_[q[:, 2], q[:, 3] - lp.knee_rest]).max()
        worst["mrobot" in z] = max(worst["mrobot" in z], e)
    # measured: 5.0e-6 rad with the robot body, 3.9e-5 rad without (after a crossing)
    assert worst[False] < 5e-4 and worst[True] < 4e-3, worst


@pytest.mark.slow
def test_every_tight_failure_is_at_a_reference_crossing(sweeps):
    """Each failed run stops within one step (at most the 1 ms between the replay table's
    knots) of a sin(th2) = 0 crossing of the reference trajectory."""
    sw = sweeps("swing", 1e-11, 1e-12)
    for z in _flat_failures(sw):
        i = sw.index(z)
        r = ref.simulate("swing", 3, zero=z, hip="replay")
        assert r.status == "ok", r.message
        t = np.linspace(sw.t_end[i] - 3e-3, sw.t_end[i] + 3e-3, 6001)  # 1 us apart
        s = np.sin(r.at(t)[0][:, 3])
        crossings = t[np.nonzero(np.sign(s[1:]) != np.sign(s[:-1]))[0]]
        assert len(crossings) and np.min(np.abs(crossings - sw.t_end[i])) < 1.1e-3, z
