"""The equivalent double pendulum against the simplified Linkage Leg.

With the foot mass at O2 (x3 = 0.5) and {m2, m4, I3, I4} removed, the leg *is* a
double pendulum on the free robot body (thigh m1, I1; tibia I2 with m3 at its
end), so the two bond graphs must agree to the integration tolerance, and both must
agree with the independent reference (tests/reference/leg_mechanics.py, which shares
no code with either: the two graphs share planar_body, hip_motor, revolute and
point_mass).  Measured at rtol 1e-11: 5.5e-12 rad between the graphs, 5.9e-12 rad
from the reference.
"""

import dataclasses

import numpy as np

import codegen
from bondgraph import derive
from leg_models import linkage_leg as LL
from leg_models.equivalents import dp_params_from_leg, floating_double_pendulum
from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

from . import project as P


def test_level4_leg_with_m3_at_O2_is_the_double_pendulum():
    lp = dataclasses.replace(load_case(3), x3=0.5)
    zero = ("m2", "m4", "I3", "I4")
    run = P.simulate_phase(lp, "swing", zero=zero, hip="closed", rtol=1e-11, atol=1e-12)
    cm = codegen.compile_model(derive(floating_double_pendulum()))
    pv = dp_params_from_leg(lp, 4)
    pv.update(J_hip=LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, zero), kp=lp.hip_kp,
              kd=lp.hip_kd, th_td=lp.hip_th_td)
    th1, th2 = lp.swing_th1, lp.swing_th2
    start = dict(link1_omega=0.0, link2_omega=0.0, robot_vx=3.0, robot_vy=3.13, link1_theta=th1,
                 link2_theta=th1 + th2, hip_x=0.0, hip_y=0.0)
    r = cm.simulate([start[n] for n in cm.state_names], run.t, cm.params(**pv), rtol=1e-11, atol=1e-12)
    assert r.success, r.message
    i = cm.state_index
    d1 = r.x[:, i["link1_theta"]]
    d2 = r.x[:, i["link2_theta"]] - d1
    assert np.max(np.abs(d1 - run.th1)) < 5e-10  # measured 5.5e-12
    assert np.max(np.abs(d2 - run.th2)) < 5e-10  # measured 5.0e-12
    q, _ = ref.simulate("swing", 3, zero=zero, overrides={"x3": 0.5}).at(run.t)
    for a, b in ((d1, q[:, 2]), (d2, q[:, 3]), (run.th1, q[:, 2]), (run.th2, q[:, 3])):
        assert np.max(np.abs(a - b)) < 6e-10  # measured 5.9e-12 (DP), 3.6e-12 (leg)
