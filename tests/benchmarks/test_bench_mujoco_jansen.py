"""The MuJoCo Jansen linkage of ``benchmarks/mujoco_jansen.py`` is the linkage of jansen.toml.

The benchmark's Jansen ratios mean something only if the generated MJCF is the same mechanism.
Checked here: the MJCF has 7 hinges and 3 ``connect`` equalities (solref 1 dt, refsafe off), the
file's masses and inertias, is assembled at ``qpos = 0`` and keeps its loops shut with the rates
solved from MuJoCo's own Jacobian; the motor actuator is the file's motor law; at a fine step the
crank angle agrees with the independent Lagrangian (tests/mechanisms/reference.py, DOP853 at rtol
1e-12) and converges; and (slow, it compiles the kernel) with bondleg's run at rtol 1e-12. MuJoCo
is the optional ``bench`` extra: those tests skip without it; the MJCF's input checks need it not.
"""

import math

import numpy as np
import pytest

from benchmarks import mujoco_jansen as MJ
from bondgraph.errors import ModelError


@pytest.fixture(scope="module")
def case():
    pytest.importorskip("mujoco")
    return MJ.JansenCase()


@pytest.fixture(scope="module")
def fine(case):
    """MuJoCo at dt = 0.25 ms over the 2 s run, and the reference crank angle at its steps."""
    sim = case.mujoco(8000)
    out = sim.rollout(sim.state(case.x0))
    ref = case.ref_angles(case.x0, sim.times())[:, 0]
    return sim, out, ref


def test_jansen_mjcf_is_the_files_linkage(case):
    mujoco = pytest.importorskip("mujoco")
    sim = case.mujoco(2000)
    m = sim.model
    assert m.njnt == 7 and m.nv == 7
    assert all(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(m.njnt))
    assert m.neq == 3 and all(m.eq_type[k] == mujoco.mjtEq.mjEQ_CONNECT for k in range(3))
    np.testing.assert_allclose(m.eq_solref[:, 0], sim.dt, rtol=1e-12)
    assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    v = case.values
    for b in MJ.BODIES:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
        assert m.body_mass[i] == pytest.approx(v[f"{b}_m"], rel=1e-12)
        assert m.body_inertia[i][2] == pytest.approx(v[f"{b}_J"], rel=1e-12)
    # the plates' masses: rho times the perimeter (the file's choice)
    assert v["upper_m"] == pytest.approx(v["rho"] * (0.415 + 0.401 + 0.558), rel=1e-12)
    # assembled at qpos = 0: the closures' two anchors coincide (measured 1.0e-16 m)
    s0 = sim.state(case.x0)
    assert sim.loop_gap(s0[None, None, :]) < 1e-12


def test_jansen_rates_keep_the_loops_shut_and_the_motor_is_the_law(case):
    pytest.importorskip("mujoco")
    sim = case.mujoco(2000)
    st = case.mechanism.assemble({"crank_theta": math.pi, "crank_omega": 6.0}, initial="default")
    x = case.mechanism.state_vector(st.states, case.state_names)  # a corner of the batch
    sim.state(x)
    # the joint rates solved from MuJoCo's Jacobian: the closures do not open
    assert np.abs(sim.loop_jacobian() @ sim.data.qvel).max() < 1e-12
    w = x[case.state_names.index("crank_omega")]
    assert sim.data.qvel[sim.dofadr["Z"]] == w
    tau = case.values["tau0"] - case.values["c_motor"] * w
    assert sim.data.actuator_force[0] == pytest.approx(tau, rel=1e-12)
    f = sim.data.qfrc_actuator
    assert f[sim.dofadr["Z"]] == pytest.approx(tau, rel=1e-12)
    assert np.all(np.delete(f, sim.dofadr["Z"]) == 0.0)
    # MuJoCo's crank angle is the bondleg state's
    assert sim.compared(sim.states(x[None])[:, None, :])[0, 0, 0] == pytest.approx(
        x[case.state_names.index("crank_theta")], abs=1e-15)


def test_jansen_fine_step_matches_the_lagrangian(case, fine):
    pytest.importorskip("mujoco")
    sim, out, ref = fine
    crank = sim.compared(out)[0, :, 0]
    err = float(np.abs(crank - ref).max())
    # measured: 8.0e-7 rad at dt = 0.25 ms (the crank turns 19.0 rad in the 2 s), loops within
    # 5.4e-8 m; at dt = 1 ms 1.35e-5 rad (the stiff connects' floor shrinks with the step)
    assert err < 3e-6, err
    assert sim.loop_gap(out) < 5e-7
    assert crank[-1] > 10.0  # it runs: the motor spins the crank up from rest
    coarse = case.mujoco(2000)
    c2 = coarse.compared(coarse.rollout(coarse.state(case.x0)))[0, :, 0]
    e2 = float(np.abs(c2 - case.ref_angles(case.x0, coarse.times())[:, 0]).max())
    assert 5.0 < e2 / err < 40.0, (e2, err)


@pytest.mark.slow
def test_jansen_mujoco_matches_bondleg(case):
    """MuJoCo at dt = 62.5 us against bondleg's compiled file at rtol 1e-12 (the kernel
    compiles in about a minute in a fresh cache)."""
    pytest.importorskip("mujoco")
    r = case.cm.simulate(case.x0, case.grid, case.p, events=False, rtol=1e-12, atol=1e-14)
    assert r.status == 0, r.message
    b = case.bondleg_angles(r.x)[:, 0]
    e_ref = float(np.abs(b - case.ref_angles(case.x0, case.grid)[:, 0]).max())
    assert e_ref < 1e-9, e_ref  # bondleg and the Lagrangian (measured 4.0e-11 rad)
    sim = case.mujoco(32000)
    c = sim.compared(sim.rollout(sim.state(case.x0)))[0, :, 0]
    err = float(np.abs(c[15::16] - b[1:]).max())
    assert err < 1e-7, err  # measured 4.9e-8 rad (the stiff connects' floor at this step)


def _inputs():
    from leg_models.examples import load_example

    mech = load_example("jansen")
    init = mech.initial_state()
    return dict(mech.param_values()), {f"{b}_theta": init[f"{b}_theta"] for b in MJ.BODIES}


@pytest.mark.parametrize("change, words", [
    ({"bar_k_m": math.nan}, "`bar_k_m`"),
    ({"upper_J": 0.0}, "`upper_J`"),
    ({"tau0": "strong"}, "`tau0`"),
])
def test_jansen_mjcf_rejects_bad_values(change, words):
    values, angles = _inputs()
    with pytest.raises(ModelError, match=words):
        MJ.jansen_mjcf(dict(values, **change), angles, 1e-3)


def test_jansen_mjcf_rejects_missing_values_angles_and_bad_steps():
    values, angles = _inputs()
    v = dict(values)
    del v["lk"]
    with pytest.raises(ModelError, match="`lk`"):
        MJ.jansen_mjcf(v, angles, 1e-3)
    a = dict(angles)
    del a["lower_theta"]
    with pytest.raises(ModelError, match="`lower_theta`"):
        MJ.jansen_mjcf(values, a, 1e-3)
    with pytest.raises(ModelError, match="`dt`"):
        MJ.jansen_mjcf(values, angles, 0.0)
    with pytest.raises(ModelError, match="`solref_steps`"):
        MJ.jansen_mjcf(values, angles, 1e-3, solref_steps=-1)
    text = MJ.jansen_mjcf(values, angles, 1e-3)
    assert text.count("<connect ") == 3 and text.count('type="hinge"') == 7
    assert 'refsafe="disable"' in text
