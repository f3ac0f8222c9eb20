"""The parameter files and the independent reference of the Linkage Leg.

Three kinds of check:

- the project's loader (``leg_models.parameters``) against literal numbers and against the
  reference's own reading of the same JSON files (its own unit handling, its own least-squares
  touchdown solve, its own gains and hip inertia);
- the reference (``tests/reference/leg_mechanics.py``, Kane's method in minimal coordinates)
  against closed forms and finite differences, and its energy bookkeeping;
- that the reference is independent: it imports nothing from bondgraph, codegen, leg_models,
  reduction or bondleg (read with ``ast``, and run in a subprocess with those packages blocked).

Each tolerance is at most about 100x the error measured on the development machine; the measured
figure is in the comment beside it.  The docs/reconstruction.md "sanity range" is only a loose band (the
numbers it quotes come from a throwaway hand-derived check, not from the paper).
"""

from __future__ import annotations

import ast
import copy
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from bondgraph.errors import ModelError
from leg_models.parameters import LegParameters, case_path, load_case, parse_parameters
from tests.reference import leg_mechanics as ref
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
ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "tests" / "reference" / "leg_mechanics.py"
#: The reference's own parts (its parameter-file reader), the one import it makes of tests/.
REFERENCE_PARTS = {"tests.reference.leg_cases": ROOT / "tests" / "reference" / "leg_cases.py"}
PROJECT_PACKAGES = ("bondgraph", "codegen", "leg_models", "reduction", "bondleg")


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
# The reference shares nothing with the project
# ---------------------------------------------------------------------------------------------
def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # a relative import reaches into the tests package
                found.add("." * node.level + (node.module or ""))
            elif node.module in REFERENCE_PARTS:
                found.add(node.module)
            else:
                found.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") in ("__import__",):
            found.add("__import__()")
        elif isinstance(node, ast.Attribute) and node.attr == "import_module":
            found.add("importlib.import_module")
    return found


def test_reference_imports_only_the_standard_library_numpy_sympy_scipy():
    allowed = {"__future__", "functools", "json", "math", "dataclasses", "pathlib", "typing",
               "numpy", "sympy", "scipy"}
    for path in (REFERENCE, *REFERENCE_PARTS.values()):
        found = _imports(path)
        assert found <= allowed | set(REFERENCE_PARTS), f"{path.name} imports {sorted(found - allowed)}"
        assert not found & set(PROJECT_PACKAGES)
    assert set(REFERENCE_PARTS) <= _imports(REFERENCE)  # the check above saw the split
    for init in (ROOT / "tests" / "__init__.py", ROOT / "tests" / "reference" / "__init__.py"):
        assert _imports(init) == set(), init  # importing the package brings in nothing


_BLOCKED_RUN = """
import importlib.abc, sys
BLOCKED = {blocked!r}

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked: {{name}}")
        return None

sys.meta_path.insert(0, Block())
from tests.reference import leg_mechanics as ref
c = ref.read_case(3)
r = ref.simulate("stance", 3, rtol=1e-10, atol=1e-12)
s = ref.simulate("swing", 3, zero=("m2",), hip="replay", t_end=0.05, rtol=1e-10, atol=1e-12)
loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
print(repr((c.stance_th1, r.t_liftoff, float(s.q[-1, 2]), loaded)))
"""


def test_reference_runs_with_the_project_blocked():
    code = _BLOCKED_RUN.format(blocked=set(PROJECT_PACKAGES))
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}, timeout=600)
    assert proc.returncode == 0, proc.stderr
    th1, t_lo, th1_swing, loaded = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert loaded == []
    # the same numbers in this process, where the project is importable: bitwise equal
    assert th1 == ref.read_case(3).stance_th1
    assert t_lo == simulate("stance", 3, rtol=1e-10, atol=1e-12).t_liftoff
    s = simulate("swing", 3, zero=("m2",), hip="replay", t_end=0.05, rtol=1e-10, atol=1e-12)
    assert th1_swing == float(s.q[-1, 2])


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
        # the files store I to 12 digits: measured 1.3e-10 relative from m l^2 / 12
        assert getattr(p, f"I{i}") == pytest.approx(m * ln * ln / 12, rel=1e-9)
    # 38.4 N m/deg -> N m/rad (docs/reconstruction.md rounds this to 2200.2); measured 0 relative
    assert p.k_knee == pytest.approx(38.4 * 180 / math.pi, rel=1e-15)
    assert p.k_knee == pytest.approx(2200.157933302361, rel=1e-15)
    assert (p.k_ground, p.c_ground) == (10000.0, 100.0)
    assert p.stance_th2 == pytest.approx(math.radians(-102), rel=1e-15)
    assert p.stance_body_velocity == (3.0, -3.13) and p.swing_body_velocity == (3.0, 3.13)
    assert p.swing_th1 == pytest.approx(math.radians(-75), rel=1e-15) and p.swing_duration == 0.63
    assert (p.hip_kp, p.hip_kd) == (49.0, 5.6)
    assert p.hip_th_td == pytest.approx(math.radians(-45), rel=1e-15)
    assert p.is_reconstructed("geometry", "a1_m") is True
    assert p.is_reconstructed("geometry", "x3_m") is False
    assert p.is_reconstructed("stance", "knee_spring_N_m_per_deg") is False


@pytest.mark.parametrize("n", CASES)
def test_loader_equals_the_reference_reading(n):
    """Units, gains, the touchdown solve, the toe anchor and J_hip, each done twice, independently."""
    p, c = load_case(n), ref.read_case(n)
    for name, v in c.values.items():
        assert getattr(p, name) == pytest.approx(v, rel=1e-15, abs=0), name  # measured: 0
    # least squares (reference) against the loader's closed form: measured 1.1e-16 rad
    assert p.stance_th1 == pytest.approx(c.stance_th1, abs=1e-14)
    assert p.stance_touchdown_residual == pytest.approx(c.touchdown_residual, abs=1e-15)  # 7e-17
    q0, qd0 = c.stance_state()
    np.testing.assert_allclose(p.stance_q0, q0, rtol=0, atol=1e-14)  # measured 2.2e-16
    np.testing.assert_array_equal(p.stance_qd0, qd0)
    np.testing.assert_array_equal(p.stance_toe_touchdown, c.toe_anchor)
    assert (p.swing_th1, p.swing_th2, p.swing_duration) == (c.swing_th1, c.swing_th2, c.swing_duration)
    np.testing.assert_array_equal(p.swing_qd0, c.swing_state()[1])
    assert (p.hip_kp, p.hip_kd, p.hip_th_td) == (c.kp, c.kd, c.th_td)
    # the hip inertia from the sympy model against the loader's parallel-axis sum: measured 2.2e-16
    pv = param_vector(c, "swing")
    assert pv[PARAM_NAMES.index("J_hip")] == pytest.approx(p.swing_j_hip, rel=1e-14)


def test_touchdown_angle_is_solved_from_the_toe_offset():
    p = load_case(3)
    # about -45 deg (docs/reconstruction.md); the least-squares solution is -45.12083825 deg
    assert math.degrees(p.stance_th1) == pytest.approx(-45.12083825092074, abs=1e-12)
    toe = p.toe_from_hip(p.stance_th1, p.stance_th2)
    # toe points exactly along the requested offset (0.2, -0.977): measured 0 rad
    assert math.atan2(toe[1], toe[0]) == pytest.approx(math.atan2(-0.977, 0.2), abs=1e-15)
    # ... but th2 = -102 deg cannot reach it exactly: 0.99745 m against 0.99726 m
    assert p.stance_touchdown_residual == pytest.approx(1.7694953871605357e-4, rel=1e-12)
    np.testing.assert_allclose(np.array(p.stance_body_position) + toe, p.stance_toe_touchdown,
                               rtol=0, atol=1e-15)  # measured 0


def test_hip_inertia_agrees_with_sympy_and_the_mass_matrix():
    M_fn, _ = mass_matrix_and_forcing("swing")
    for n in CASES:
        p = load_case(n)
        c = ref.read_case(n)
        pv = param_vector(c, "swing")
        q0, _ = c.swing_state()
        # measured 2.2e-16 relative
        assert hip_inertia(q0, pv) == pytest.approx(p.swing_j_hip, rel=1e-14)
        # J_hip is the th1 diagonal entry of M (a th1 change turns the whole leg about O0)
        assert M_fn(q0, pv)[2, 2] == pytest.approx(p.swing_j_hip, rel=1e-14)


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
         ["toe_from_hip_m", "cannot reach [0.2, -0.9] with"]),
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
    c = ref.read_case(data)  # the reference's own omega_n, zeta -> kp, kd
    # kp = 7^2, kd = 2 0.4 7 in floating point: measured 0 and 8.9e-16
    assert p.hip_kp == pytest.approx(49.0, rel=1e-15) and p.hip_kd == pytest.approx(5.6, rel=1e-14)
    assert (p.hip_kp, p.hip_kd) == (c.kp, c.kd)
    del law["zeta"]
    with pytest.raises(ModelError, match="mem.json.*\n.*hip_torque_law"):
        parse_parameters(copy.deepcopy(data), source="mem.json")


def test_edited_file_is_read_the_same_way(tmp_path):
    """An edited copy (other knee, other toe offset, other gains) through both readers."""
    data = _raw()
    data["stance"]["initial_state"]["th2_deg"] = -95.0
    data["stance"]["initial_state"]["toe_from_hip_m"] = [0.3, -1.0164]  # 0.13 mm short
    data["stance"]["knee_spring_N_m_per_deg"] = 20.0
    data["swing"]["hip_torque_law"].update(kp_per_s2=36.0, kd_per_s=4.8, omega_n_rad_s=6.0)
    path = _write(tmp_path, data)
    p, c = load_case(path), ref.read_case(path)
    assert p.k_knee == pytest.approx(c["k_knee"], rel=1e-15) and p.k_knee == pytest.approx(20 * 180 / math.pi)
    assert p.stance_th1 == pytest.approx(c.stance_th1, abs=1e-14)  # measured 0
    assert p.stance_touchdown_residual == pytest.approx(c.touchdown_residual, abs=1e-15)
    np.testing.assert_allclose(p.stance_q0, c.stance_state()[0], rtol=0, atol=1e-14)
    assert (p.hip_kp, p.hip_kd) == (c.kp, c.kd) == (36.0, 4.8)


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
            # symmetric: measured exactly (0)
            np.testing.assert_array_equal(M, M.T, err_msg=f"case {n} q={q}")
            # smallest eigenvalue seen: 0.0151 kg m^2
            assert np.linalg.eigvalsh(M)[0] > 1e-2, f"case {n} q={q}"


def _centres(v, th1, th2):
    """Centres of mass relative to O0, written out again from the module docstring."""
    u1 = np.array([math.cos(th1), math.sin(th1)])
    u12 = np.array([math.cos(th1 + th2), math.sin(th1 + th2)])
    return np.array([0.5 * v["a1"] * u1, v["a1"] * u1 + 0.5 * v["a4"] * u12,
                     (v["a1"] + v["a5"] - v["x3"]) * u1 + v["a4"] * u12,
                     v["a3"] * u1 + 0.5 * v["a8"] * u12])


def test_mass_matrix_matches_jacobians_of_the_geometry(rng):
    """M = mrobot J0'J0 + sum m_k Jk'Jk + I_k w_k w_k', with the Jacobians of the centres of
    mass taken by central differences (an independent route)."""
    M_fn, _ = mass_matrix_and_forcing("stance")
    w = [np.array([0, 0, 1.0, 0]), np.array([0, 0, 1.0, 1.0]),
         np.array([0, 0, 1.0, 0]), np.array([0, 0, 1.0, 1.0])]
    for n in CASES:
        c = ref.read_case(n)
        v = c.values
        pv = param_vector(c, "stance")
        m = [v["m1"], v["m2"], v["m3"], v["m4"]]
        inertia = [v["I1"], v["I2"], v["I3"], v["I4"]]
        for q in _random_states(rng, 5)[0]:
            h = 1e-6
            J = np.zeros((4, 2, 4))
            J[:, 0, 0] = J[:, 1, 1] = 1.0
            for j in (2, 3):
                dq = np.zeros(2)
                dq[j - 2] = h
                plus = _centres(v, q[2] + dq[0], q[3] + dq[1])
                minus = _centres(v, q[2] - dq[0], q[3] - dq[1])
                J[:, :, j] = (plus - minus) / (2 * h)
            M = np.diag([v["mrobot"], v["mrobot"], 0, 0]).astype(float)
            for k in range(4):
                M += m[k] * J[k].T @ J[k] + inertia[k] * np.outer(w[k], w[k])
            # central differences, h = 1e-6: measured 2.2e-11 of the largest entry
            np.testing.assert_allclose(M_fn(q, pv), M, rtol=0, atol=2e-9 * np.abs(M).max(),
                                       err_msg=f"case {n}")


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
        F = F_fn(q, np.zeros(4), pv)
        # central differences of energies up to 1e4 J: measured 2.0e-10 of the largest entry
        np.testing.assert_allclose(F, -grad, rtol=0, atol=2e-8 * np.abs(F).max())


def test_loop_closes_at_random_states(rng):
    pv = param_vector(3, "stance")
    q, _ = _random_states(rng, 50)
    via_tendon, via_foot = loop_points(q, pv)
    # a parallelogram closes identically: rounding only (measured 2.2e-16 m)
    np.testing.assert_allclose(via_tendon, via_foot, rtol=0, atol=1e-14)
    a, b = loop_points(q[0], pv)
    assert a.shape == (2,) and np.allclose(a, b, atol=1e-14)


def test_touchdown_forces():
    c = ref.read_case(3)
    pv = param_vector(c, "stance")
    q0, qd0 = c.stance_state()
    # toe at its touchdown point, moving with the body: only the damper acts (measured 1.1e-12 N)
    F = ground_force(q0, qd0, pv)
    np.testing.assert_allclose(F, [-100 * 3.0, 100 * 3.13], rtol=1e-13)


def test_stance_energy_conserved_without_damper():
    res = simulate("stance", 3, rtol=1e-11, atol=1e-12, overrides={"c_ground": 0.0})
    assert res.status == "ok" and res.t_liftoff is not None
    E = energy(res.q, res.qd, res.p)
    drift = np.max(np.abs(E["total"] - E["total"][0])) / abs(E["total"][0])
    # conservative system, DOP853 at rtol 1e-11: measured 6.4e-15 relative
    assert drift < 1e-12, f"relative energy drift {drift:.3g} ({res})"
    # the springs did store energy on the way (54.8 J and 39.9 J at their peaks)
    assert E["knee_spring"].max() > 50.0 and E["ground_spring"].max() > 35.0


def test_swing_energy_conserved_without_hip_torque():
    res = simulate("swing", 3, rtol=1e-11, atol=1e-12, j_hip=0.0)
    E = energy(res.q, res.qd, res.p, phase="swing")
    drift = np.max(np.abs(E["total"] - E["total"][0])) / abs(E["kinetic"][0])
    assert drift < 1e-13, f"relative energy drift {drift:.3g} ({res})"  # measured 1.3e-15


def test_swing_energy_balances_hip_work():
    """E(t) - E(0) = the work of the hip torque, int tau dth1 (the body's pitch is fixed)."""
    from scipy.integrate import cumulative_simpson

    res = simulate("swing", 3, t_eval=np.linspace(0.0, 0.63, 3151))
    E = energy(res.q, res.qd, res.p, phase="swing")["total"]
    W = cumulative_simpson(ref.hip_torque(res.q, res.qd, res.p) * res.qd[:, 2], x=res.t, initial=0.0)
    assert np.max(np.abs(E - E[0] - W)) / np.max(np.abs(W)) < 4e-9  # measured 3.8e-11 (Simpson)


def test_stance_damper_dissipates():
    res = simulate("stance", 3)
    E = energy(res.q, res.qd, res.p)["total"]
    # with c = 100 N s/m the total only decreases (by 8.4 mJ or more per step; 20.6 J in all)
    assert np.all(np.diff(E) < 0)
    assert E[0] - E[-1] == pytest.approx(20.57426679811917, rel=1e-9)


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
    assert s["knee_start"] == pytest.approx(-102.0, abs=1e-12)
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
    # the hip starts with the toe on the ground and rises and falls with the body (3.13 m/s up)
    assert s["y_start"] == pytest.approx(0.9469, abs=1e-4)
    assert 0.0 < s["y_end"] - s["y_start"] < 0.05 and 0.45 < s["y_max"] - s["y_start"] < 0.52


def test_zeroing_masses():
    base = simulate("stance", 3)
    light = simulate("stance", 3, zero=("m1", "m2", "m3", "m4", "I3", "I4"))
    assert light.status == "ok"
    # stance level 6 keeps the body, knee spring and ground: it lifts off 0.149 s against 0.156 s
    assert light.t_liftoff == pytest.approx(base.t_liftoff, rel=0.05)
    dead = simulate("swing", 3, zero=("m1", "m2", "m3", "m4", "mrobot"))
    assert dead.status == "singular" and "singular" in dead.message and len(dead.t) == 0
    pv = param_vector(3, "swing", zero=("m1", "I3"))
    assert pv[PARAM_NAMES.index("m1")] == 0 and pv[PARAM_NAMES.index("I3")] == 0
    # J_hip follows the zeroed leg (closed-loop variant)
    assert pv[PARAM_NAMES.index("J_hip")] < param_vector(3, "swing")[PARAM_NAMES.index("J_hip")]
    # the replay variant: no feedback, the recorded torque scaled by the ratio of hip inertias
    pr = param_vector(3, "swing", zero=("m1", "I3"), hip="replay")
    d = dict(zip(PARAM_NAMES, pr, strict=True))
    assert d["kp"] == d["kd"] == 0.0
    assert d["u_scale"] == pytest.approx(pv[PARAM_NAMES.index("J_hip")]
                                         / param_vector(3, "swing")[PARAM_NAMES.index("J_hip")],
                                         rel=1e-15)
    with pytest.raises(ValueError, match="`zero`.*'m9'"):
        param_vector(3, "swing", zero=("m9",))


def test_replay_of_the_full_legs_torque_is_the_closed_loop():
    """The full leg replaying its own recorded torque (kp = kd = 0, u_scale = 1) follows the
    closed-loop swing to the accuracy of the linear interpolation between the 1 ms samples."""
    closed = simulate("swing", 3)
    replay = simulate("swing", 3, hip="replay")
    t = np.linspace(0, 0.63, 631)
    qc, _ = closed.at(t)
    qr, _ = replay.at(t)
    # the error of linear interpolation between 1 ms samples: measured 1.47e-5 rad
    assert np.max(np.abs(qc[:, 2:] - qr[:, 2:])) < 1.5e-3
    assert np.max(np.abs(qc[:, 2:] - qr[:, 2:])) > 1e-7  # and it is a different run
