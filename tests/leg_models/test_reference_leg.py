"""Checks of the parameter files and of the sympy.physics.mechanics reference of the Linkage Leg.

Tolerances are stated next to each assertion.  The docs/reconstruction.md "sanity range" is only a loose band
(the numbers it quotes come from a throwaway hand-derived check, not from the paper).
"""

from __future__ import annotations

import copy
import json
import math
import warnings

import numpy as np
import pytest

from bondgraph.errors import ModelError
from leg_models.parameters import LegParameters, case_path, load_case, parse_parameters
from tests.reference.leg_mechanics import (
    PARAM_NAMES,
    energy,
    ground_force,
    hip_inertia,
    loop_points,
    mass_matrix_and_forcing,
    param_vector,
    simulate,
    summary,
)

CASES = (1, 2, 3)
MASSES = {1: (0.8, 0.6, 0.3, 0.1), 2: (0.8, 0.4, 0.4, 0.1), 3: (0.5, 0.5, 0.5, 0.1)}
LENGTHS = (0.45, 0.56, 0.70, 0.56)


@pytest.fixture
def rng():
    return np.random.default_rng(20140132)


def _raw(n=3):
    return json.loads(case_path(n).read_text())


def _write(tmp_path, data, name="edited.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


# ---------------------------------------------------------------------------------------------
# Parameter files
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", CASES)
def test_shipped_files_hold_the_reference_numbers(n):
    p = load_case(n)
    assert isinstance(p, LegParameters) and p.name == f"case{n}"
    assert (p.a1, p.a2, p.a3, p.a4, p.a5, p.a6, p.a7, p.a8) == (0.45, 0.20, 0.25, 0.56, 0.50, 0.20, 0.70, 0.56)
    assert p.x3 == 0.35 and p.mrobot == 10.0 and p.g == 9.81
    assert (p.m1, p.m2, p.m3, p.m4) == MASSES[n]
    for i, (m, ln) in enumerate(zip(MASSES[n], LENGTHS, strict=True), start=1):
        assert getattr(p, f"l{i}") == ln
        assert getattr(p, f"I{i}") == pytest.approx(m * ln * ln / 12, rel=1e-9)
    # 38.4 N m/deg -> N m/rad (docs/reconstruction.md rounds this to 2200.2)
    assert p.k_knee == pytest.approx(38.4 * 180 / math.pi, rel=1e-12)
    assert p.k_knee == pytest.approx(2200.2, abs=0.05)
    assert (p.k_ground, p.c_ground) == (10000.0, 100.0)
    assert p.stance_th2 == pytest.approx(math.radians(-102))
    assert p.stance_body_velocity == (3.0, -3.13) and p.swing_body_velocity == (3.0, 3.13)
    assert p.swing_th1 == pytest.approx(math.radians(-75)) and p.swing_duration == 0.63
    assert (p.hip_kp, p.hip_kd) == (49.0, pytest.approx(5.6))
    assert p.hip_th_td == pytest.approx(math.radians(-45))
    assert p.is_reconstructed("geometry", "a1_m") is True
    assert p.is_reconstructed("geometry", "x3_m") is False
    assert p.is_reconstructed("stance", "knee_spring_N_m_per_deg") is False


def test_touchdown_angle_is_solved_from_the_toe_offset():
    p = load_case(3)
    # about -45 deg (docs/reconstruction.md); the least-squares solution is -45.12 deg
    assert math.degrees(p.stance_th1) == pytest.approx(-45.12, abs=0.01)
    toe = p.toe_from_hip(p.stance_th1, p.stance_th2)
    # toe points exactly along the requested offset (0.2, -0.977) ...
    assert math.atan2(toe[1], toe[0]) == pytest.approx(math.atan2(-0.977, 0.2), abs=1e-12)
    # ... but th2 = -102 deg cannot reach it exactly: 0.99745 m against 0.99726 m
    assert p.stance_touchdown_residual == pytest.approx(1.77e-4, abs=1e-6)
    assert np.allclose(np.array(p.stance_body_position) + toe, p.stance_toe_touchdown, atol=1e-15)


def test_hip_inertia_agrees_with_sympy_and_the_mass_matrix():
    for n in CASES:
        p = load_case(n)
        pv = param_vector(p, "swing")
        assert hip_inertia(p.swing_q0, pv) == pytest.approx(p.swing_j_hip, rel=1e-13)
        M_fn, _ = mass_matrix_and_forcing("swing")
        # J_hip is the th1 diagonal entry of M (a th1 change turns the whole leg about O0)
        assert M_fn(p.swing_q0, pv)[2, 2] == pytest.approx(p.swing_j_hip, rel=1e-13)


@pytest.mark.parametrize(
    "edit, fields",
    [
        (lambda d: d["masses"].pop("m2_kg"), ["masses.m2_kg", "missing"]),
        (lambda d: d.pop("swing"), ["`swing`", "missing"]),
        (lambda d: d["masses"].__setitem__("m1_kg", -0.8), ["masses.m1_kg", "negative"]),
        (lambda d: d["inertias"].__setitem__("I3_kg_m2", -1.0), ["inertias.I3_kg_m2", "negative"]),
        (lambda d: d["geometry"].__setitem__("a1_m", "0.45"), ["geometry.a1_m", "expected a number", "str"]),
        (lambda d: d["masses"].__setitem__("m3_kg", True), ["masses.m3_kg", "expected a number"]),
        (lambda d: d["stance"]["initial_state"].__setitem__("body_velocity_m_s", [3.0]),
         ["stance.initial_state.body_velocity_m_s", "two numbers"]),
        (lambda d: d["geometry"].__setitem__("a6_m", 0.21), ["a2_m", "a6_m", "parallelogram"]),
        (lambda d: d["geometry"].__setitem__("a8_m", 0.55), ["a4_m", "a8_m", "parallelogram"]),
        (lambda d: d["geometry"].__setitem__("a3_m", 0.26), ["a3_m", "a1_m", "parallelogram"]),
        (lambda d: d["geometry"].__setitem__("a7_m", 0.71), ["a5_m", "a7_m", "parallelogram"]),
        (lambda d: d["geometry"].__setitem__("x3_m", 0.9), ["geometry.x3_m", "a7"]),
        (lambda d: d["stance"]["initial_state"].__setitem__("toe_from_hip_m", [0.2, -0.9]),
         ["toe_from_hip_m", "cannot reach"]),
        (lambda d: d["swing"]["hip_torque_law"].__setitem__("kp_per_s2", 50.0),
         ["swing.hip_torque_law", "disagree"]),
        (lambda d: d.__setitem__("format_version", 2), ["format_version"]),
    ],
)
def test_invalid_files_name_file_and_field(tmp_path, edit, fields):
    data = _raw()
    edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(ModelError) as info:
        load_case(path)
    msg = str(info.value)
    assert str(path) in msg
    for f in fields:
        assert f in msg, msg


def test_all_problems_are_reported_at_once(tmp_path):
    data = _raw()
    data["masses"]["m1_kg"] = -1.0
    data["masses"].pop("m4_kg")
    data["environment"]["g_m_s2"] = "9.81"
    data["geometry"]["a8_m"] = 0.55  # cross-field checks run beside the field checks
    with pytest.raises(ModelError, match="4 problems") as info:
        load_case(_write(tmp_path, data))
    for f in ("masses.m1_kg", "masses.m4_kg", "environment.g_m_s2", "geometry.a8_m"):
        assert f in str(info.value)


def test_unknown_field_warns_or_errors(tmp_path):
    data = _raw()
    data["masses"]["m5_kg"] = 1.0
    path = _write(tmp_path, data)
    with pytest.warns(UserWarning, match=r"masses\.m5_kg.*unknown field"):
        p = load_case(path)
    assert p.m1 == 0.5
    with pytest.raises(ModelError, match=r"masses\.m5_kg.*unknown field"):
        load_case(path, strict=True)


def test_gains_from_omega_and_zeta_only():
    data = _raw()
    law = data["swing"]["hip_torque_law"]
    del law["kp_per_s2"], law["kd_per_s"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = parse_parameters(data, source="mem.json")
    assert (p.hip_kp, p.hip_kd) == (pytest.approx(49.0), pytest.approx(5.6))
    del law["zeta"]
    with pytest.raises(ModelError, match="mem.json.*\n.*hip_torque_law"):
        parse_parameters(copy.deepcopy(data), source="mem.json")


def test_bad_json_and_unknown_case(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": ')
    with pytest.raises(ModelError, match="broken.json.*not valid JSON"):
        load_case(path)
    with pytest.raises(ModelError, match="case9"):
        load_case(9)


# ---------------------------------------------------------------------------------------------
# The reference equations
# ---------------------------------------------------------------------------------------------
def _random_states(rng, n):
    q = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(0, 2, n),
                         rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)])
    qd = rng.normal(0, 3, (n, 4))
    return q, qd


@pytest.mark.parametrize("phase", ["stance", "swing"])
def test_mass_matrix_symmetric_positive_definite(rng, phase):
    M_fn, _ = mass_matrix_and_forcing(phase)
    for n in CASES:
        pv = param_vector(n, phase)
        for q in _random_states(rng, 20)[0]:
            M = M_fn(q, pv)
            # symmetric to rounding, positive definite with margin
            np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14, err_msg=f"case {n} q={q}")
            assert np.linalg.eigvalsh(M)[0] > 1e-4, f"case {n} q={q}"


def test_mass_matrix_matches_jacobians_of_parameters_geometry(rng):
    """M = mrobot J0'J0 + sum m_k Jk'Jk + I_k w_k w_k', with the Jacobians of
    LegParameters.centres_from_hip taken by central differences (an independent route)."""
    M_fn, _ = mass_matrix_and_forcing("stance")
    w = [np.array([0, 0, 1.0, 0]), np.array([0, 0, 1.0, 1.0]),
         np.array([0, 0, 1.0, 0]), np.array([0, 0, 1.0, 1.0])]
    for n in CASES:
        p = load_case(n)
        pv = param_vector(p, "stance")
        m = [p.m1, p.m2, p.m3, p.m4]
        inertia = [p.I1, p.I2, p.I3, p.I4]
        for q in _random_states(rng, 5)[0]:
            h = 1e-6
            J = np.zeros((4, 2, 4))
            J[:, 0, 0] = J[:, 1, 1] = 1.0
            for j in (2, 3):
                dq = np.zeros(2)
                dq[j - 2] = h
                plus = p.centres_from_hip(q[2] + dq[0], q[3] + dq[1])
                minus = p.centres_from_hip(q[2] - dq[0], q[3] - dq[1])
                J[:, :, j] = (plus - minus) / (2 * h)
            M = np.diag([p.mrobot, p.mrobot, 0, 0]).astype(float)
            for k in range(4):
                M += m[k] * J[k].T @ J[k] + inertia[k] * np.outer(w[k], w[k])
            # central differences: error ~ h^2 = 1e-12 relative, plus rounding ~ 1e-10
            np.testing.assert_allclose(M_fn(q, pv), M, rtol=1e-8, atol=1e-9, err_msg=f"case {n}")


def test_static_forcing_is_minus_potential_gradient(rng):
    """At rest (qd = 0), F = -dV/dq with V = gravity + knee spring + ground spring."""
    _, F_fn = mass_matrix_and_forcing("stance")
    pv = param_vector(3, "stance")
    for q in _random_states(rng, 5)[0]:
        grad = np.zeros(4)
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = 1e-6
            vp = energy(q + dq, np.zeros(4), pv)
            vm = energy(q - dq, np.zeros(4), pv)
            pot = [vp[k] - vm[k] for k in ("gravity", "knee_spring", "ground_spring")]
            grad[j] = float(np.sum(pot)) / 2e-6
        # forces up to ~1e4 N, difference error ~ 1e-6 N relative to that
        np.testing.assert_allclose(F_fn(q, np.zeros(4), pv), -grad, rtol=1e-6, atol=1e-4)


def test_loop_closes_at_random_states(rng):
    pv = param_vector(3, "stance")
    q, _ = _random_states(rng, 50)
    via_tendon, via_foot = loop_points(q, pv)
    # a parallelogram closes identically: rounding only
    np.testing.assert_allclose(via_tendon, via_foot, rtol=0, atol=1e-14)
    # O5 is a6 behind the ankle along u(th1) and a8 beyond O4 along u(th1+th2)
    a, b = loop_points(q[0], pv)
    assert a.shape == (2,) and np.allclose(a, b, atol=1e-14)


def test_touchdown_forces():
    p = load_case(3)
    pv = param_vector(p, "stance")
    # toe at its touchdown point, moving with the body: only the damper acts
    F = ground_force(p.stance_q0, p.stance_qd0, pv)
    np.testing.assert_allclose(F, [-100 * 3.0, 100 * 3.13], rtol=1e-12)


def test_stance_energy_conserved_without_damper():
    res = simulate("stance", 3, rtol=1e-11, atol=1e-12, overrides={"c_ground": 0.0})
    assert res.status == "ok" and res.t_liftoff is not None
    E = energy(res.q, res.qd, res.p)
    drift = np.max(np.abs(E["total"] - E["total"][0])) / abs(E["total"][0])
    # conservative system, DOP853 at rtol 1e-11: drift well below 1e-8 relative (seen: ~5e-14)
    assert drift < 1e-8, f"relative energy drift {drift:.3g} ({res})"
    # the springs did store energy on the way
    assert E["knee_spring"].max() > 10.0 and E["ground_spring"].max() > 1.0


def test_swing_energy_conserved_without_hip_torque():
    res = simulate("swing", 3, rtol=1e-11, atol=1e-12, j_hip=0.0)
    E = energy(res.q, res.qd, res.p, phase="swing")
    drift = np.max(np.abs(E["total"] - E["total"][0])) / abs(E["kinetic"][0])
    assert drift < 1e-8, f"relative energy drift {drift:.3g} ({res})"


def test_stance_damper_dissipates():
    res = simulate("stance", 3)
    E = energy(res.q, res.qd, res.p)["total"]
    # with c = 100 N s/m the total can only decrease (allow integration noise 1e-9 J)
    assert np.all(np.diff(E) < 1e-9)
    assert E[-1] < E[0]


@pytest.mark.parametrize("n", CASES)
def test_stance_within_reference_sanity_range(n):
    """docs/reconstruction.md (case 3): stance ~0.156 s, x -0.20 -> 0.26 m, y 0.977 -> ~0.814 -> ~0.95 m,
    hip -45 -> -72 deg, knee -102 -> -113 deg (extreme).  Loose bands only."""
    s = summary(simulate("stance", n))
    assert 0.12 < s["duration"] < 0.20
    assert s["x_start"] == pytest.approx(-0.20, abs=1e-3)
    assert 0.20 < s["x_end"] < 0.32
    assert s["y_start"] == pytest.approx(0.977, abs=1e-3)
    assert 0.78 < s["y_min"] < 0.85 and 0.90 < s["y_end"] < 0.99
    assert s["hip_start"] == pytest.approx(-45.1, abs=0.1)
    assert -78 < s["hip_end"] < -66
    assert s["knee_start"] == pytest.approx(-102.0, abs=1e-9)
    assert -118 < s["knee_min"] < -108
    if n == 3:  # closer to the numbers quoted for case 3
        assert s["duration"] == pytest.approx(0.156, abs=0.005)
        assert s["x_end"] == pytest.approx(0.26, abs=0.01)
        assert s["y_min"] == pytest.approx(0.814, abs=0.005)
        assert s["hip_end"] == pytest.approx(-72, abs=1.0)
        assert s["knee_min"] == pytest.approx(-113, abs=1.0)


@pytest.mark.parametrize("n", CASES)
def test_swing_reaches_touchdown_angle(n):
    s = summary(simulate("swing", n))
    assert s["duration"] == pytest.approx(0.63)
    # PD law, omega_n = 7 rad/s, zeta = 0.4: within a few degrees of -45 after 0.63 s
    assert s["hip_end"] == pytest.approx(-45, abs=3)
    assert -44 < s["hip_max"] < -38  # overshoot
    assert -122 < s["knee_min"] < -110  # the free knee folds, then comes back
    # body in projectile motion over its time of flight (2 * 3.13 / 9.81 = 0.638 s)
    assert abs(s["y_end"]) < 0.05


def test_zeroing_masses():
    base = simulate("stance", 3)
    light = simulate("stance", 3, zero=("m1", "m2", "m3", "m4", "I3", "I4"))
    assert light.status == "ok"
    # stance level 6 keeps the body, knee spring and ground: the body still lands and lifts off
    assert light.t_liftoff == pytest.approx(base.t_liftoff, rel=0.15)
    dead = simulate("swing", 3, zero=("m1", "m2", "m3", "m4", "mrobot"))
    assert dead.status == "singular" and "singular" in dead.message and len(dead.t) == 0
    pv = param_vector(3, "swing", zero=("m1", "I3"))
    assert pv[PARAM_NAMES.index("m1")] == 0 and pv[PARAM_NAMES.index("I3")] == 0
    # J_hip follows the zeroed leg (closed-loop variant)
    assert pv[PARAM_NAMES.index("J_hip")] < param_vector(3, "swing")[PARAM_NAMES.index("J_hip")]
    with pytest.raises(ValueError, match="`zero`.*'m9'"):
        param_vector(3, "swing", zero=("m9",))
