"""The slider-crank example and an oscillating-cylinder mechanism (a prismatic joint on a body).

References (tests/mechanisms/reference.py): closed-form kinematics and a Lagrangian in the crank
angle, solve_ivp DOP853 at rtol 1e-12. bondleg: compile_model(...).simulate at rtol 1e-12.
"""

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp

from codegen import compile_model
from mechanisms.mechanism import Body, InitialState, Joint, Mechanism, Torque

from . import denominators
from .reference import PHI, PHID, OneDofLagrangian, slider_crank_bodies, wrap


def _simulate(mech, t, p=None):
    cm = compile_model(mech.derive())
    x0 = mech.state_vector(mech.initial_state(params=p), cm.state_names)
    res = cm.simulate(x0, t, p=cm.params(**(p or {})), rtol=1e-12, atol=1e-13, outputs=True)
    assert res.success, res.message
    return cm, res


@pytest.fixture(scope="module")
def slider(examples):
    return examples("slider-crank")


@pytest.mark.slow
def test_slider_crank_matches_the_lagrangian(slider):
    p = dict(c_slide=0.5)  # viscous friction of the guide on: the point damper is exercised
    pv = slider.param_values(p)
    t = np.linspace(0, 5, 501)
    cm, res = _simulate(slider, t, p)
    bodies, k = slider_crank_bodies(pv["r"], pv["L"], pv["e"], 0.3, 0.6, 0.4)
    xb_phi = sp.diff(k["piston_x"], PHI)
    Q = pv["tau0"] - pv["c_motor"] * PHID - pv["c_slide"] * xb_phi**2 * PHID
    ref = OneDofLagrangian(bodies, pv["g"], Q)
    z = ref.solve([0.5, 0.0], t)
    ix = cm.state_index
    err_crank = np.max(np.abs(res.x[:, ix["crank_theta"]] - z[:, 0]))
    rod = sp.lambdify(PHI, k["rod"], "numpy")
    err_rod = np.max(np.abs(wrap(res.x[:, ix["rod_theta"]] - rod(z[:, 0]))))
    xb = sp.lambdify(PHI, k["piston_x"], "numpy")
    err_x = np.max(np.abs(res.y[:, cm.output_names.index("piston_position")] - xb(z[:, 0])))
    assert (res.x[-1, ix["crank_theta"]] - 0.5) / (2 * math.pi) > 3
    # measured: crank 1.1e-12 rad, rod 3.1e-13 rad, piston 6.7e-14 m over 5.75 revolutions
    assert err_crank < 1e-10 and err_rod < 3e-11 and err_x < 5e-12, (err_crank, err_rod, err_x)
    # the guide's residual stays at round-off (the piston's y is held by the graph)
    assert np.max(np.abs(res.y[:, cm.output_names.index("loop_guide_n")])) < 1e-12


@pytest.mark.slow
def test_a_rotating_piston_held_by_the_prismatic_joint_moves_the_same(slider):
    bodies = [dataclasses.replace(b, rotates=True, inertia=0.02) if b.name == "piston" else b
              for b in slider.bodies]
    rot = slider.replace(name="slider-crank-rotating", bodies=bodies)
    assert [lp.rows for lp in rot.loops] == [("loop_guide_n", "loop_guide_angle")]
    assert rot.coordinate_choice.dependent == ("rod_theta", "piston_theta")
    t = np.linspace(0, 2, 201)
    cm0, r0 = _simulate(slider, t)
    cm1, r1 = _simulate(rot, t)
    d = np.max(np.abs(r0.x[:, cm0.state_index["crank_theta"]] - r1.x[:, cm1.state_index["crank_theta"]]))
    assert d < 5e-11  # measured 7.4e-13: the locked rotation carries no energy
    assert np.max(np.abs(r1.x[:, cm1.state_index["piston_theta"]])) < 1e-12


def test_slider_crank_denominators(slider):
    rep = denominators.check(slider, slider.derive(), n=720, revolutions=2)
    assert not rep.bad, rep.bad


def oscillating_cylinder():
    """Crank AB (A pinned), cylinder pinned at D, a block pinned to B sliding in the cylinder."""
    return Mechanism(
        "oscillating-cylinder", parameters=dict(r=0.1, d=0.3),
        ground={"A": (0, 0), "D": ("d", 0)},
        bodies=[Body("crank", 0.4, "slender", {"A": (0, 0), "B": ("r", 0)}),
                Body("cylinder", 1.2, 0.02, {"D": (0, 0), "Q": (0.1, 0)}, com=(0.15, 0)),
                Body("block", 0.3, 0.001, {"B": (0, 0)})],
        joints=[Joint("ground.A", "crank.A"), Joint("ground.D", "cylinder.D"),
                Joint("crank.B", "block.B"),
                Joint("block.B", "cylinder.Q", type="prismatic", name="slide", axis=(1, 0),
                      angle="pi")],
        torques=[Torque("3.0 - 0.3*crank_omega", body="crank")],
        initial_states=[InitialState(values={"crank_theta": 0.3},
                                     guess={"cylinder_theta": 3.0, "block_theta": 6.1})])


@pytest.mark.slow
def test_prismatic_joint_on_a_body_matches_the_lagrangian():
    mech = oscillating_cylinder()
    assert mech.coordinate_choice.independent == ("crank_theta",)
    r, d = 0.1, 0.3
    Bx, By = r * sp.cos(PHI), r * sp.sin(PHI)
    psi = sp.atan2(By, Bx - d)  # the cylinder points from D towards B
    bodies = [(0.4, 0.4 * r**2 / 12, Bx / 2, By / 2, PHI),
              (1.2, 0.02, d + 0.15 * sp.cos(psi), 0.15 * sp.sin(psi), psi),
              (0.3, 0.001, Bx, By, psi + sp.pi)]
    ref = OneDofLagrangian(bodies, 9.81, 3.0 - 0.3 * PHID)
    t = np.linspace(0, 4, 401)
    cm, res = _simulate(mech, t)
    z = ref.solve([0.3, 0.0], t)
    ix = cm.state_index
    err = np.max(np.abs(res.x[:, ix["crank_theta"]] - z[:, 0]))
    f = sp.lambdify(PHI, psi, "numpy")
    err_c = np.max(np.abs(wrap(res.x[:, ix["cylinder_theta"]] - f(z[:, 0]))))
    assert (res.x[-1, ix["crank_theta"]] - 0.3) / (2 * math.pi) > 1.5
    # measured: crank 1.5e-12 rad, cylinder 6.9e-13 rad over 5.9 revolutions
    assert err < 1e-10 and err_c < 5e-11, (err, err_c)
    rep = denominators.check(mech, mech.derive(), n=720)
    assert not rep.bad, rep.bad
