"""The MuJoCo leg of ``benchmarks/bench_mujoco.py`` is the Linkage Leg: the model-equivalence check.

The benchmark's speed ratios mean something only if its generated MJCF is the same mechanism as
bondleg's swing. Checked here against bondleg's swing at rtol 1e-12 (itself within 1.3e-12 rad of
the independent reference, tests/reference/leg_mechanics.py): at a 1 ms step the MuJoCo angles
agree to 1e-6 rad and converge (the stiffened ``connect`` has a time constant of 10 steps, so its
error floor shrinks with the step), the parallelogram stays closed, and the hip actuator's affine
bias is the hip law. MuJoCo
is the optional ``bench`` extra: without it those tests skip; the input checks and the skip
message of the benchmark are tested without it.
"""

import math
import sys

import numpy as np
import pytest

from benchmarks import bench_mujoco as BM
from bondgraph.errors import ModelError


@pytest.fixture(scope="module")
def prob():
    return BM.swing_problem(3)


@pytest.fixture(scope="module")
def tight(prob):
    """bondleg's swing at rtol 1e-12 on the 1 ms grid: (th1, th2)."""
    pytest.importorskip("mujoco")  # before the run: without MuJoCo its users skip at once
    from bondleg import leg

    r = leg.compiled_leg().simulate(prob.x0, prob.grid, prob.p, events=False, rtol=1e-12,
                                    atol=1e-14)
    assert r.status == 0, r.message
    return BM._angles(r.x, prob.state_names)


def _mujoco_angles(prob, n_steps, rigid_loop=True):
    leg = BM.MuJoCoLeg(prob, n_steps, rigid_loop)
    out = leg.rollout(leg.state(prob.x0))
    th1, th2 = leg.angles(out)
    return th1[0], th2[0], leg.loop_gap(out)


def _error_on_grid(prob, tight, n_steps, rigid_loop=True):
    """Max hip/knee error against bondleg at the 1 ms grid points MuJoCo's steps land on."""
    th1, th2, gap = _mujoco_angles(prob, n_steps, rigid_loop)
    every = n_steps // (len(prob.grid) - 1)
    b1, b2 = tight
    e = max(np.abs(th1[every - 1::every] - b1[1:]).max(), np.abs(th2[every - 1::every] - b2[1:]).max())
    return float(e), gap


def test_mjcf_leg_is_bondlegs_swing(prob, tight):
    pytest.importorskip("mujoco")
    n = len(prob.grid) - 1  # 630 steps of 1 ms
    e1, gap = _error_on_grid(prob, tight, n)
    # measured (solref 10 dt): 2.35e-7 rad at dt = 1 ms, loop (ankle + knee, o4 - knee)
    # 1.42e-6 rad
    assert e1 < 1e-6
    assert gap < 5e-6
    # halving the step divides the error by 3.27 (2.35e-7 -> 7.18e-8): the loop's time
    # constant halves with it
    e2, _ = _error_on_grid(prob, tight, 2 * n)
    assert 2.8 < e1 / e2 < 4.0
    assert e2 < 3e-7


def test_mjcf_leg_connect_is_tuned(prob):
    """The connect's time constant is 10 steps (the benchmark's solref scan: 37 steps at
    1e-5 rad against 43 at MuJoCo's floor of 2), solimp 0.9999."""
    pytest.importorskip("mujoco")
    leg = BM.MuJoCoLeg(prob, 630)
    assert leg.model.eq_solref[0][0] == pytest.approx(10 * leg.dt, rel=1e-12)
    assert leg.model.eq_solref[0][1] == 1.0
    assert leg.model.eq_solimp[0][0] == pytest.approx(0.9999)
    with pytest.raises(ModelError, match="`solref_steps`"):
        BM.leg_mjcf(prob.values, 1e-3, solref_steps=1)


def test_mujoco_default_connect_leaves_an_error_floor(prob, tight):
    """Why the benchmark stiffens the loop: MuJoCo's default equality is compliant."""
    pytest.importorskip("mujoco")
    n = len(prob.grid) - 1
    e_soft, _ = _error_on_grid(prob, tight, n, rigid_loop=False)
    e_half, _ = _error_on_grid(prob, tight, 2 * n, rigid_loop=False)
    # measured: 5.90e-4 rad at 1 ms and 5.89e-4 rad at 0.5 ms (a floor, not a step error)
    assert 2e-4 < e_soft < 2e-3
    assert abs(e_half - e_soft) < 0.05 * e_soft


def test_hip_actuator_is_the_hip_law(prob):
    mujoco = pytest.importorskip("mujoco")
    leg = BM.MuJoCoLeg(prob, 630)
    x = prob.x0.copy()
    names = prob.state_names
    x[names.index("thigh_omega")] = 1.3
    x[names.index("tibia_omega")] = 1.3 - 0.4
    leg.state(x)  # sets qpos, qvel and runs mj_forward
    v = prob.values
    th1 = x[names.index("thigh_theta")]
    tau = v["J_hip"] * (v["kp"] * (v["th_td"] - th1) - v["kd"] * 1.3)
    assert leg.data.actuator_force[0] == pytest.approx(tau, rel=1e-12, abs=1e-12)
    # the torque acts on the hip joint only
    f = leg.data.qfrc_actuator
    assert f[leg.dofadr["hip"]] == pytest.approx(tau, rel=1e-12, abs=1e-12)
    assert np.all(np.delete(f, leg.dofadr["hip"]) == 0.0)
    assert leg.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


@pytest.mark.parametrize("change, words", [
    ({"m2": math.nan}, "`m2`"),
    ({"I3": 0.0}, "`I3`"),
    ({"kd": "fast"}, "`kd`"),
    ({"a8": 0.6}, "parallelogram"),
])
def test_mjcf_rejects_bad_values(prob, change, words):
    v = dict(prob.values, **change)
    with pytest.raises(ModelError, match=words):
        BM.leg_mjcf(v, 1e-3)


def test_mjcf_rejects_missing_values_and_bad_step(prob):
    v = dict(prob.values)
    del v["J_hip"]
    with pytest.raises(ModelError, match="`J_hip`"):
        BM.leg_mjcf(v, 1e-3)
    with pytest.raises(ModelError, match="`dt`"):
        BM.leg_mjcf(prob.values, -1e-3)


def test_benchmark_skips_with_a_message_without_mujoco(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    out = tmp_path / "r.json"
    assert BM.main(["--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "skipped" in said and "MuJoCo is not installed" in said and ".[bench]" in said
    assert not out.exists()
