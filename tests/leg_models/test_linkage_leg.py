"""The Linkage Leg bond graph against an independent derivation, and its physics.

Reference: tests/reference/leg_mechanics.py, a sympy.physics.mechanics (Kane) derivation in
minimal coordinates q = (x, y, th1, th2) that shares no code with the project (it reads the
parameter files itself; see test_reference_leg.py).  The bond graph's generalised speeds
u = (omega_thigh, omega_tibia, vx, vy) are u = T qdot with a constant T, so its equations are
M_bg = T^-T M T^-1 and F_bg = T^-T F (tests/leg_models/project.py converts the states).

Zeroed elements are set to 0 in both models' parameter vectors; no code is shared in doing so.
Each tolerance is at most about 100x the error measured on the development machine (2 cores,
numba 0.6x, scipy DOP853); the measured figure is in the comment beside it.
"""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import cumulative_simpson

from codegen import CodegenError
from leg_models import linkage_leg as LL
from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

from . import project as P

CASES = (1, 2, 3)
#: subsets per phase checked against the reference (the first ones are the study's answers)
ZEROED = {
    "stance": [("m1",), ("I3",), ("m4", "I3"), ("m2", "m4", "I3", "I4"), ("mrobot",),
               ("m3", "mrobot", "I4"), ("m1", "m2", "m3", "m4", "I3", "I4")],
    "swing": [("m2",), ("m3",), ("m2", "m3"), ("m1", "m3"), ("I3", "I4"),
              ("m2", "m4", "I3", "I4"), ("m1", "m2", "m3", "m4", "I3")],
}
#: every subset with no mass left: M has no translational inertia (both phases)
SINGULAR = [("m1", "m2", "m3", "m4", "mrobot"), ("m1", "m2", "m3", "m4", "mrobot", "I3"),
            ("m1", "m2", "m3", "m4", "mrobot", "I4")]
SINGULAR_MESSAGE = (
    "Singular mass matrix: the pivot of the row of state `robot_vx` (index 2) is below 1e-12 "
    "times the largest diagonal entry at t = 0; a parameter that zeroes that row's inertia "
    "(mass, inductance, ...) makes M singular, and so do inertias more than 12 orders "
    "of magnitude apart (an extreme value)")


@pytest.fixture(scope="module")
def system():
    return P.leg_system()


@pytest.fixture(scope="module")
def model():
    return P.compiled_leg()


@pytest.fixture(scope="module")
def numeric(system):
    fM = sp.lambdify([system.states, system.inputs, system.params], system.M, "numpy", cse=True)
    fF = sp.lambdify([system.states, system.inputs, system.params], system.F, "numpy", cse=True)
    return fM, fF


def test_states_and_dependent_inertias(system):
    assert system.state_names[:4] == ("thigh_omega", "tibia_omega", "robot_vx", "robot_vy")
    dep = set(system.dependent)
    assert {"foot.J", "tendon.J"} <= dep
    for body in ("thigh", "tibia", "foot", "tendon"):
        assert {f"{body}.mx", f"{body}.my"} <= dep
    assert "thigh.J" not in dep and "tibia.J" not in dep and "robot.mx" not in dep
    assert len(system.loops) >= 1  # the closed four-bar is an algebraic loop


def _random_state(rng):
    th1, th2 = rng.uniform(-np.pi, 0.0), rng.uniform(-2.8, -0.3)
    x, y = rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.1)
    return np.array([x, y, th1, th2]), rng.normal(0.0, 3.0, size=4)


def _compare_equations(system, numeric, model, rng, case, phase, zero=(), hip="closed", n=100):
    """M and F (lambdified symbolic) and the compiled rhs against the reference at n states.

    Returns the largest errors relative to the largest entry (M, F, kernel qdd)."""
    fM, fF = numeric
    pr = ref.param_vector(case, phase, zero=zero, hip=hip)
    Mr, Fr = ref.mass_matrix_and_forcing(phase)
    pb = P.graph_params(model, pr, phase)
    worst = np.zeros(3)
    for _ in range(n):
        q, qd = _random_state(rng)
        u = rng.normal(0.0, 5.0) if phase == "swing" else 0.0  # stance has no hip torque
        xb = P.to_state(q, qd, pr, system.state_names)
        M = np.array(fM(xb, [u], pb), float)[:4, :4]
        F = np.array(fF(xb, [u], pb), float).ravel()[:4]
        M_ref = P.Ti.T @ Mr(q, pr) @ P.Ti
        F_ref = P.Ti.T @ Fr(q, qd, pr, u)
        xdot = model.rhs(0.0, xb, p=pb, u=[u])
        want = P.T @ np.linalg.solve(Mr(q, pr), Fr(q, qd, pr, u))
        worst = np.maximum(worst, [np.abs(M - M_ref).max() / np.abs(M_ref).max(),
                                   np.abs(F - F_ref).max() / np.abs(F_ref).max(),
                                   np.abs(xdot[:4] - want).max() / np.abs(want).max()])
    return worst


@pytest.mark.parametrize("phase", ["stance", "swing"])
@pytest.mark.parametrize("case", CASES)
def test_M_F_equal_reference_at_random_states(system, numeric, model, case, phase, rng):
    eM, eF, eK = _compare_equations(system, numeric, model, rng, case, phase)
    # measured (all cases, both phases): M 3.8e-17, F 8.5e-16, compiled qdd 6.5e-15
    assert eM < 1e-14 and eF < 1e-13 and eK < 1e-12, (eM, eF, eK)


@pytest.mark.parametrize("phase, zero", [(ph, z) for ph in ("stance", "swing") for z in ZEROED[ph]]
                         + [("stance", ("mrobot", "I3")), ("swing", ("mrobot", "I3"))])
def test_zeroed_M_F_and_kernel_equal_reference(system, numeric, model, phase, zero, rng):
    """Zeroed subsets, the heart of the study, in both models: M, F and the compiled qdd."""
    hips = ("closed", "replay") if phase == "swing" else ("closed",)
    for hip in hips:
        eM, eF, eK = _compare_equations(system, numeric, model, rng, 3, phase, zero, hip, n=40)
        # measured: M 2.4e-16, F 1.3e-15, compiled qdd 3.1e-14 (mrobot, I3: the worst conditioned)
        assert eM < 1e-14 and eF < 1e-13 and eK < 3e-12, (zero, hip, eM, eF, eK)


@pytest.mark.parametrize("phase", ["stance", "swing"])
@pytest.mark.parametrize("zero", SINGULAR)
def test_singular_subsets_status_and_message(model, phase, zero):
    """No mass left: the reference's M is singular, the kernel names `robot_vx`, the run says so."""
    lp = load_case(3)
    pr = ref.param_vector(3, phase, zero=zero)
    c = ref.read_case(3)
    q0, qd0 = c.stance_state() if phase == "stance" else c.swing_state()
    singular, why = ref.is_singular(ref.mass_matrix_and_forcing(phase)[0](q0, pr))
    assert singular and "smallest eigenvalue" in why
    x0 = P.initial_state(lp, phase, model.state_names)
    with pytest.raises(CodegenError) as info:
        model.rhs(0.0, x0, p=P.graph_params(model, pr, phase))
    assert "Singular mass matrix: the pivot of the row of state `robot_vx` (index 2)" in str(info.value)
    run = P.simulate_phase(3, phase, zero=zero)
    assert run.status == -1 and not run.success
    assert run.message == SINGULAR_MESSAGE
    assert len(run.t) == 1 and run.t_end == 0.0
    r = ref.simulate(phase, 3, zero=zero)
    assert r.status == "singular" and len(r.t) == 0


def _compare_runs(run, r, phase):
    """Largest differences of a project run from a reference run on the project's grid."""
    q, qd = r.at(run.t)
    qb, qdb = P.from_state(run.x, run.state_names)
    err = {"th": np.abs(qb[:, 2:] - q[:, 2:]).max(), "hip": np.abs(qb[:, :2] - q[:, :2]).max(),
           "vel": np.abs(qdb - qd).max()}
    if phase == "stance":
        err["t_lo"] = abs(run.t_end - r.t_liftoff)
    return err


@pytest.mark.parametrize("phase", ["stance", "swing"])
@pytest.mark.parametrize("case", CASES)
def test_trajectories_equal_reference(case, phase):
    """The project at its default rtol 1e-10 against DOP853 at rtol 1e-12 (which agrees with
    itself at rtol 1e-13 to 1.5e-12 rad)."""
    run = P.simulate_phase(case, phase, rtol=1e-10, atol=1e-12)
    assert run.success, run.message
    r = ref.simulate(phase, case, rtol=1e-12, atol=1e-13)
    # the grid t = k ms up to the end (stance: up to the reference's lift-off)
    n = 631 if phase == "swing" else int(np.floor(r.t_liftoff / 1e-3)) + 1
    assert len(run.t) == n
    e = _compare_runs(run, r, phase)
    # measured: angles 2.6e-11 rad (swing), 3.8e-12 (stance); hip 1.3e-12 m; rates 6.8e-10 rad/s;
    # lift-off 4.1e-14 s
    assert e["th"] < 3e-9 and e["hip"] < 2e-10 and e["vel"] < 7e-8, e
    if phase == "stance":
        assert run.status == 1 and e["t_lo"] < 5e-12, e


@pytest.mark.parametrize("phase, zero", [(ph, z) for ph in ("stance", "swing") for z in ZEROED[ph]])
def test_zeroed_trajectories_equal_reference(phase, zero):
    """Zeroed subsets through ``simulate_phase`` (closed-loop hip law in swing)."""
    run = P.simulate_phase(3, phase, zero=zero, hip="closed", rtol=1e-10, atol=1e-12)
    assert run.success, run.message
    e = _compare_runs(run, ref.simulate(phase, 3, zero=zero), phase)
    # measured: angles 3.1e-11 rad, hip 1.2e-12 m, rates 7.2e-10 rad/s, lift-off 7.1e-13 s
    assert e["th"] < 3e-9 and e["hip"] < 2e-10 and e["vel"] < 7e-8, (zero, e)
    if phase == "stance":
        assert e["t_lo"] < 7e-11, (zero, e)


@pytest.mark.parametrize("zero", [("m2",), ("m1", "m3"), ("I3", "I4"), ("m2", "m4", "I3", "I4"),
                                  ("m1", "m2", "m3", "m4", "I3")])
def test_swing_replay_equals_reference(zero):
    """The hip-torque replay (kp = kd = 0, u_scale = J ratio, the recorded torque as input table)
    against the reference's own replay of its own recorded torque, integrated knot to knot."""
    run = P.simulate_phase(3, "swing", zero=zero, hip="replay", rtol=1e-12, atol=1e-13)
    assert run.success, run.message
    assert run.params["kp"] == run.params["kd"] == 0.0
    pr = ref.param_vector(3, "swing", zero=zero, hip="replay")
    assert run.params["u_scale"] == pytest.approx(pr[ref.PARAM_NAMES.index("u_scale")], rel=1e-15)
    e = _compare_runs(run, ref.simulate("swing", 3, zero=zero, hip="replay"), "swing")
    # measured at rtol 1e-12: angles 1.8e-8 rad, hip 6e-10 m, rates 1e-7 rad/s (the table's
    # knots limit the compiled integrator; the reference steps knot to knot, 1e-13 rad)
    assert e["th"] < 2e-6 and e["hip"] < 6e-8 and e["vel"] < 1e-5, (zero, e)


def test_swing_replay_as_accurate_as_closed_loop():
    """The replayed torque is a piecewise-linear table: steps end at its knots (kinks in u),
    so the replay is as accurate as the closed-loop law (it was 2.6e-7 rad off when steps
    crossed the knots)."""
    run = P.simulate_phase(3, "swing", zero=("m2",), hip="replay", rtol=1e-10, atol=1e-12)
    e = _compare_runs(run, ref.simulate("swing", 3, zero=("m2",), hip="replay"), "swing")
    assert e["th"] < 3e-9, e


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_loop_closure_and_parallelogram(phase):
    """The integrated body angles keep the four-bar closed and on its parallelogram branch
    (foot parallel to the thigh, tendon to the tibia)."""
    def check(run):
        i = {n: k for k, n in enumerate(run.state_names)}
        # measured: 4.0e-16 m; 4.4e-16 rad and 4.4e-16 rad
        assert np.max(LL.loop_residual(run.x, run.state_names, run.params)) < 4e-14
        x = run.x
        assert np.max(np.abs(x[:, i["foot_theta"]] - x[:, i["thigh_theta"]])) < 4e-14
        assert np.max(np.abs(x[:, i["tendon_theta"]] - x[:, i["tibia_theta"]])) < 4e-14

    check(P.simulate_phase(3, phase))
    if phase == "swing":
        step = P.simulate_step(3)
        check(step.swing)
        check(step.stance)


def test_stance_energy_conserved_without_damper():
    """The reference's energy function at the project's states (measured 6.2e-13 of max KE)."""
    run = P.simulate_phase(3, "stance", overrides={"c_ground": 0.0}, dt=1e-3, rtol=1e-12,
                           atol=1e-13, t_end=0.12)
    pr = ref.param_vector(3, "stance", overrides={"c_ground": 0.0})
    E = ref.energy(*P.from_state(run.x, run.state_names), pr, "stance")
    assert np.max(np.abs(E["total"] - E["total"][0])) / np.max(E["kinetic"]) < 6e-11


def test_stance_dissipation_balances_stored_energy():
    run = P.simulate_phase(3, "stance", outputs=True, dt=2e-4, rtol=1e-12, atol=1e-13)
    pr = ref.param_vector(3, "stance")
    E = ref.energy(*P.from_state(run.x, run.state_names), pr, "stance")["total"]
    dissipated = cumulative_simpson(run.output("P_ground_cx") + run.output("P_ground_cy"),
                                    x=run.t, initial=0.0)
    change = E - E[0]
    # measured 2.7e-11 relative at lift-off
    assert abs(change[-1] + dissipated[-1]) / abs(dissipated[-1]) < 3e-9


@pytest.mark.parametrize("zero, hip", [((), "closed"), (("m2", "I3"), "closed"),
                                       (("m2", "I3"), "replay")])
def test_swing_energy_balances_hip_motor_work(zero, hip):
    """Swing: E(t) - E(0) = int P_hip_motor dt, the energy from the reference's function at the
    project's states, the work from the project's own power output of the hip motor bond."""
    run = P.simulate_phase(3, "swing", zero=zero, hip=hip, outputs=True, dt=2.5e-4, rtol=1e-12,
                           atol=1e-13)
    pr = ref.param_vector(3, "swing", zero=zero, hip=hip)
    E = ref.energy(*P.from_state(run.x, run.state_names), pr, "swing")["total"]
    W = cumulative_simpson(run.output("P_hip_motor"), x=run.t, initial=0.0)
    assert np.max(np.abs(W)) > 0.6  # the hip motor does work (0.91 J, 0.62 J, 0.68 J at most)
    # measured: closed loop 2.3e-11 and 2.9e-11; replay 1.4e-8 (the table's knots)
    tol = 3e-9 if hip == "closed" else 1.5e-6
    assert np.max(np.abs(E - E[0] - W)) / np.max(np.abs(W)) < tol


@pytest.mark.slow
@pytest.mark.parametrize("zero, phase", [(("m2",), "swing"), (("I3",), "stance"),
                                         (("m2", "m4", "I3", "I4"), "swing")])
def test_zeroing_equals_rebuilding_without(zero, phase):
    """Zeroing a parameter at run time equals building the graph without the element
    (a fresh derive and compile: about 30 s each with an empty kernel cache)."""
    lp = load_case(3)
    zeroed = P.simulate_phase(3, phase, zero=zero, hip="closed", rtol=1e-11, atol=1e-12)
    cm = P.rebuilt(tuple(zero))
    x0 = LL.initial_state(lp, phase, cm.state_names)
    r = cm.simulate(x0, zeroed.t, cm.params(**P.params(lp, phase, zero)), events=False,
                    rtol=1e-11, atol=1e-12)
    th1, th2 = LL.hip_knee(r.x, cm.state_names)
    assert len(th1) == len(zeroed.t)
    # measured: 4.0e-15 rad (swing), 5.8e-14 rad (stance)
    tol = 4e-13 if phase == "swing" else 6e-12
    assert np.max(np.abs(th1 - zeroed.th1)) < tol and np.max(np.abs(th2 - zeroed.th2)) < tol


def test_sanity_range_case3_stance():
    run = P.simulate_phase(3, "stance")
    deg = np.degrees
    assert 0.14 < run.t_end < 0.18  # docs/reconstruction.md: about 0.156 s
    assert abs(deg(run.th1[0]) + 45) < 1.0 and abs(deg(run.th1[-1]) + 72) < 1.5
    assert abs(deg(run.th2[0]) + 102) < 1e-12 and abs(deg(run.th2.min()) + 113) < 1.0


# ---------------------------------------------------------------------------------------------
# The full step (Fig. 4)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ref_step():
    return ref.simulate_step(3)


def test_full_step_is_about_point_eight_seconds():
    step = P.simulate_step(3)
    assert step.success
    assert 0.6 < step.t_touchdown < 0.7
    assert 0.74 < step.t_liftoff < 0.86  # the paper's representative step is about 0.8 s
    assert np.all(np.diff(step.t) > 0)


@pytest.mark.parametrize("case", CASES)
def test_full_step_equals_reference(case):
    """Swing from lift-off to touchdown, then stance anchored at the touchdown toe with the knee
    spring at rest at the touchdown knee angle, to lift-off; the reference (DOP853, rtol 1e-12,
    which agrees with itself at rtol 1e-13 to 2.4e-14 s) does the same on its own."""
    r = ref.simulate_step(case)
    step = P.simulate_step(case)  # rtol 1e-10
    assert step.success and step.swing.status == 1 and step.stance.status == 1
    # measured (cases 1-3): touchdown 4.2e-12 s, lift-off 4.5e-12 s
    assert abs(step.t_touchdown - r.t_touchdown) < 4e-10
    assert abs(step.t_liftoff - r.t_liftoff) < 4e-10
    # pinned: the reference's touchdown (its rtol 1e-13 run agrees to 2.2e-14 s)
    assert r.t_touchdown == pytest.approx(
        {1: 0.6382743873341503, 2: 0.6392255823329142, 3: 0.6382726314203201}[case], abs=2e-12)
    assert r.t_liftoff == pytest.approx(
        {1: 0.7959654781840065, 2: 0.7964200389513353, 3: 0.7942199103500326}[case], abs=2e-12)
    # swing: measured angles 2.6e-11 rad, hip 1.3e-12 m, rates 2.8e-10 rad/s
    qs, qds = P.from_state(step.swing.x, step.swing.state_names)
    q, qd = r.swing.at(step.swing.t)
    assert np.abs(qs[:, 2:] - q[:, 2:]).max() < 3e-9 and np.abs(qs[:, :2] - q[:, :2]).max() < 2e-10
    assert np.abs(qds - qd).max() < 3e-8
    # stance after touchdown: angles 3.8e-11 rad, hip 2.4e-11 m, rates 5.7e-9 rad/s, and the
    # knee and ground deflections from the touchdown knee angle and toe: 2.7e-11 rad, 1.3e-11 m
    st = step.stance
    assert st.t[0] > r.t_touchdown and st.t[-1] <= r.t_liftoff
    qs, qds = P.from_state(st.x, st.state_names)
    q, qd = r.stance.at(st.t)
    assert np.abs(qs[:, 2:] - q[:, 2:]).max() < 4e-9 and np.abs(qs[:, :2] - q[:, :2]).max() < 2.4e-9
    assert np.abs(qds - qd).max() < 6e-7
    i = {n: k for k, n in enumerate(st.state_names)}
    assert np.abs(st.x[:, i["q_knee"]] - (q[:, 3] - r.q_touchdown[3])).max() < 3e-9
    toe = ref.toe_position(q, r.stance.p) - r.toe_anchor
    assert np.abs(st.x[:, [i["q_ground_x"], i["q_ground_y"]]] - toe).max() < 1.3e-9


def test_touchdown_state_equals_reference(model, ref_step):
    """The touchdown event of the compiled leg (stable API: swing from its initial state with the
    `touchdown` event) against the reference's: time and full state."""
    lp = load_case(3)
    x0 = P.initial_state(lp, "swing", model.state_names)
    res = model.simulate(x0, P.grid(1.5), model.params(**P.params(lp, "swing")),
                         events={"touchdown": {"terminal": True, "direction": -1}},
                         rtol=1e-12, atol=1e-13)
    assert res.status == 1 and len(res.t_events["touchdown"]) == 1
    # measured (cases 1-3): 7.4e-15 s; state 6.5e-14 (angles, m), 1.4e-12 (rates)
    assert abs(res.t_events["touchdown"][0] - ref_step.t_touchdown) < 7e-13
    q, qd = P.from_state(res.x_events["touchdown"][0], model.state_names)
    np.testing.assert_allclose(q, ref_step.q_touchdown, rtol=0, atol=6e-12)
    np.testing.assert_allclose(qd, ref_step.qd_touchdown, rtol=0, atol=1.4e-10)
    # the toe is on the ground there (measured 2.2e-16 m)
    assert abs(ref.toe_position(q, ref_step.swing.p)[1]) < 2e-14


def test_repeated_simulate_phase_sees_an_edited_case_file(tmp_path):
    """simulate_phase reuses a repeated call's checked inputs, but never past a change of the
    case's file: after editing m2 it gives the run of the edited file (equal, bit for bit, to
    the file loaded afresh), and a repeated call before the edit reproduces the first."""
    import json
    import os

    from bondleg import leg
    from leg_models.parameters import case_path

    path = tmp_path / "mine.json"
    data = json.loads(case_path(3).read_text())
    path.write_text(json.dumps(data))
    a = leg.simulate_phase(str(path), "swing", rtol=1e-8, atol=1e-10)
    a2 = leg.simulate_phase(str(path), "swing", rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(a.x, a2.x)
    data["masses"]["m2_kg"] = 0.9
    path.write_text(json.dumps(data))
    st = path.stat()  # a new mtime even on a coarse-clock file system
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    b = leg.simulate_phase(str(path), "swing", rtol=1e-8, atol=1e-10)
    # the edited file read afresh, as parameters (not through the path's cache)
    ref = leg.simulate_phase(load_case(path), "swing", rtol=1e-8, atol=1e-10)
    assert b.params["m2"] == 0.9
    np.testing.assert_array_equal(b.x, ref.x)
    assert np.abs(b.th2 - a.th2).max() > 1e-3  # a heavier tibia swings differently
