"""The Linkage Leg bond graph against an independent derivation, and its physics.

Reference: tests/reference/leg_mechanics.py, a sympy.physics.mechanics (Kane)
derivation in minimal coordinates q = (x, y, th1, th2) that shares no code with
bondleg. The bond graph's generalised speeds u = (omega_thigh, omega_tibia, vx, vy)
are u = T qdot with a constant T, so its equations are M_bg = T^-T M T^-1 and
F_bg = T^-T F.
"""

import numpy as np
import pytest
import sympy as sp

from bondleg import leg
from leg_models import linkage_leg as LL
from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

T = np.array([[0, 0, 1, 0], [0, 0, 1, 1], [1, 0, 0, 0], [0, 1, 0, 0]], float)
Ti = np.linalg.inv(T)
CASES = (1, 2, 3)


@pytest.fixture(scope="module")
def system():
    return leg.leg_system()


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


@pytest.mark.parametrize("phase", ["stance", "swing"])
@pytest.mark.parametrize("case", CASES)
def test_M_F_equal_reference_at_random_states(system, numeric, case, phase, rng):
    fM, fF = numeric
    lp = load_case(case)
    Mr, Fr = ref.mass_matrix_and_forcing(phase, case)
    pr = ref.param_vector(case, phase)
    d = dict(zip(ref.PARAM_NAMES, pr))
    pv = LL.param_values(lp, phase, j_hip=d["J_hip"])
    pb = [pv[n] for n in system.param_names]
    for k in range(100):
        th1, th2 = rng.uniform(-np.pi, 0.0), rng.uniform(-2.8, -0.3)
        x, y = rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.1)
        qd = rng.normal(0.0, 3.0, size=4)
        q = np.array([x, y, th1, th2])
        toe = np.array([x, y]) + lp.toe_from_hip(th1, th2)
        qx, qy = toe - np.array([d["toe_x"], d["toe_y"]])
        xb = [qd[2], qd[2] + qd[3], qd[0], qd[1], th2 - d["th2_rest"], qx, qy,
              th1, th1 + th2, th1, th1 + th2, x, y]
        M = np.array(fM(xb, [0.0], pb), float)
        F = np.array(fF(xb, [0.0], pb), float).ravel()
        np.testing.assert_allclose(M[:4, :4], Ti.T @ Mr(q, pr) @ Ti, rtol=1e-10, atol=1e-10,
                                   err_msg=f"M, state {k}")
        np.testing.assert_allclose(F[:4], Ti.T @ Fr(q, qd, pr), rtol=1e-10, atol=1e-8,
                                   err_msg=f"F, state {k}")


@pytest.mark.parametrize("phase", ["stance", "swing"])
@pytest.mark.parametrize("case", CASES)
def test_trajectories_equal_reference(case, phase):
    run = leg.simulate_phase(case, phase, rtol=1e-10, atol=1e-12)
    assert run.success, run.message
    r = ref.simulate(phase, case, rtol=1e-10, atol=1e-12, t_eval=run.t)
    th1_ref = r.q[:len(run.t), 2]
    th2_ref = r.q[:len(run.t), 3]
    n = min(len(run.t), len(th1_ref))
    assert n >= len(run.t) - 1
    assert np.max(np.abs(run.th1[:n] - th1_ref[:n])) < 1e-6
    assert np.max(np.abs(run.th2[:n] - th2_ref[:n])) < 1e-6
    if phase == "stance":
        assert abs(run.t_end - r.t_liftoff) < 1e-6


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_loop_closure_residual(phase):
    run = leg.simulate_phase(3, phase)
    assert np.max(LL.loop_residual(run.x, run.state_names, run.params)) < 1e-8
    step = leg.simulate_step(3)
    for part in (step.swing, step.stance):
        assert np.max(LL.loop_residual(part.x, part.state_names, part.params)) < 1e-8


def _energy(run, lp):
    """Kinetic (from every I element's flow) + gravity + knee spring + ground spring."""
    sysm = leg.leg_system()
    names = run.output_names
    p = run.params
    KE = np.zeros(len(run.t))
    for b in sysm.bonds:
        el = b["head"]
        if el.endswith((".J", ".mx", ".my")):
            body, kind = el.rsplit(".", 1)
            par = {"thigh": ("m1", "I1"), "tibia": ("m2", "I2"), "foot": ("m3", "I3"),
                   "tendon": ("m4", "I4"), "robot": ("mrobot", None)}[body]
            m = p[par[1]] if kind == "J" else p[par[0]]
            f = run.y[:, names.index(f"f_{b['name'].replace('.', '_')}")]
            KE += 0.5 * m * f * f
    idx = {n: i for i, n in enumerate(run.state_names)}
    th1 = run.x[:, idx["thigh_theta"]]
    th12 = run.x[:, idx["tibia_theta"]]
    hy = run.x[:, idx["hip_y"]]
    PE = p["mrobot"] * p["g"] * hy
    for k, m in enumerate(("m1", "m2", "m3", "m4")):
        cy = np.array([lp.centres_from_hip(a, b - a)[k][1] for a, b in zip(th1, th12)])
        PE += p[m] * p["g"] * (hy + cy)
    SE = 0.5 * p["k_knee"] * run.x[:, idx["q_knee"]] ** 2 + 0.5 * p["k_ground"] * (
        run.x[:, idx["q_ground_x"]] ** 2 + run.x[:, idx["q_ground_y"]] ** 2)
    return KE, PE, SE


def test_stance_energy_conserved_without_damper():
    lp = load_case(3)
    run = leg.simulate_phase(3, "stance", overrides={"c_ground": 0.0}, outputs=True, dt=1e-3,
                             rtol=1e-12, atol=1e-13, t_end=0.12)
    KE, PE, SE = _energy(run, lp)
    E = KE + PE + SE
    assert np.max(np.abs(E - E[0])) / np.max(KE) < 1e-8


def test_stance_dissipation_balances_stored_energy():
    lp = load_case(3)
    run = leg.simulate_phase(3, "stance", outputs=True, dt=2e-4, rtol=1e-12, atol=1e-13)
    KE, PE, SE = _energy(run, lp)
    E = KE + PE + SE
    Pd = run.output("P_ground_cx") + run.output("P_ground_cy")
    from scipy.integrate import cumulative_simpson

    dissipated = cumulative_simpson(Pd, x=run.t, initial=0.0)
    change = E - E[0]
    assert abs(change[-1] + dissipated[-1]) / abs(dissipated[-1]) < 1e-6


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_zeroing_each_element_gives_finite_trajectories(phase):
    combos = [(e,) for e in LL.ELEMENTS] + [("m1", "m2", "m3", "m4", "I3", "I4")]
    for zero in combos:
        run = leg.simulate_phase(3, phase, zero=zero, rtol=1e-8, atol=1e-10)
        assert run.success, (zero, run.message)
        assert np.all(np.isfinite(run.x)), zero
        assert len(run.t) > 10, zero


@pytest.mark.parametrize("zero,phase", [(("m2",), "swing"), (("I3",), "stance")])
def test_zeroing_equals_rebuilding_without(zero, phase):
    import codegen
    from bondgraph import derive

    lp = load_case(3)
    zeroed = leg.simulate_phase(3, phase, zero=zero, hip="closed", rtol=1e-11, atol=1e-12)
    system = derive(LL.build(without=zero))
    cm = codegen.compile_model(system, events=[codegen.EventSpec("liftoff", leg.LIFTOFF, True, -1)])
    pv, u = leg.phase_inputs(lp, phase, zero, hip="closed")
    p = cm.params(**pv)
    x0 = LL.initial_state(lp, phase, cm.state_names)
    events = {"liftoff": {"terminal": True, "direction": -1}} if phase == "stance" else False
    r = cm.simulate(x0, zeroed.t, p, events=events, rtol=1e-11, atol=1e-12)
    th1, th2 = LL.hip_knee(r.x, cm.state_names)
    n = min(len(th1), len(zeroed.th1))
    assert n >= len(zeroed.t) - 1
    assert np.max(np.abs(th1[:n] - zeroed.th1[:n])) < 1e-9
    assert np.max(np.abs(th2[:n] - zeroed.th2[:n])) < 1e-9


def test_sanity_range_case3_stance():
    run = leg.simulate_phase(3, "stance")
    deg = np.degrees
    assert 0.14 < run.t_end < 0.18  # docs/reconstruction.md: about 0.156 s
    assert abs(deg(run.th1[0]) + 45) < 1.0 and abs(deg(run.th1[-1]) + 72) < 1.5
    assert abs(deg(run.th2[0]) + 102) < 1e-9 and abs(deg(run.th2.min()) + 113) < 1.0


def test_full_step_is_about_point_eight_seconds():
    step = leg.simulate_step(3)
    assert step.success
    assert 0.6 < step.t_touchdown < 0.7
    assert 0.74 < step.t_liftoff < 0.86  # the paper's representative step is about 0.8 s
    assert np.all(np.diff(step.t) > 0)
