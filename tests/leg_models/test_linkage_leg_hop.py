"""The Linkage Leg hopping (``linkage-leg-hop``): the model, one stride, its section, the search.

Outside references: the first touchdown time from the default apex in closed form (the leg at
rest at its set angles falls with the body: no internal force acts in uniform gravity, so the
toe falls from its height h0 in sqrt(2 h0 / g)); the parallelogram's closure in closed form
(foot parallel to the thigh, tendon to the tibia). The documented search
(examples/linkage_leg_hop_search.py, docs/gaits.md) is reproduced on its cheap parts (the
apexes from the default apex; the thrust hop A from its documented values); the Newton search
itself is slow.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bondleg.gait import setup_gait
from bondleg.runtime import load_model

G = 9.81


@pytest.fixture(scope="module")
def model():
    return load_model("linkage-leg-hop")


def test_model_declares_its_hop(model):
    cm = model.compiled()
    assert {"robot_x", "robot_y", "robot_vx", "robot_vy", "thigh_theta", "tibia_theta",
            "foot_theta", "tendon_theta", "q_knee"} <= set(cm.state_names)
    assert {"apex", "toe_touchdown", "toe_liftoff"} <= set(cm.event_names)
    sec = model.spec.sections["apex"]
    assert sec.phase == "hop" and sec.fixed == {"robot_vy": 0.0}
    assert sec.relation == {"loop_O5_x": "foot_theta", "loop_O5_y": "tendon_theta"}
    # the reconstruction's case-3 values, untouched (leg_models/params/case3.json)
    v = dict(zip(cm.param_names, cm.params(**model.values("hop"))))
    assert v["k_knee"] == pytest.approx(38.4 * 180 / math.pi, rel=1e-12)
    assert (v["k_ground"], v["c_ground"], v["kp"], v["kd"]) == (1e4, 100.0, 49.0, 5.6)
    assert v["th_td"] == pytest.approx(-math.pi / 4) and v["mrobot"] == 10.0
    assert v["tau_stance"] == 0.0 and v["knee_hold"] == 0.0


def test_first_touchdown_in_closed_form(model):
    """Touchdown at sqrt(2 h0 / g) (measured 1e-12 s off) with the body at 3 m/s * t."""
    cm = model.compiled()
    p = cm.params(**model.values("hop"))
    x0 = model.initial_state("hop")
    h0 = cm.outputs(0.0, x0, p)[cm.output_names.index("toe_y")]
    r = model.simulate("hop", strides=1, rtol=1e-11, atol=1e-12)
    assert r.status == 2, r.message
    td = [tr for tr in r.transitions if tr.name == "touchdown"]
    t_td = math.sqrt(2 * h0 / G)
    assert abs(td[0].t - t_td) < 1e-8
    xb = dict(zip(cm.state_names, td[0].x_before))
    assert abs(xb["robot_x"] - 3.0 * t_td) < 1e-8
    assert abs(xb["robot_vy"] + G * t_td) < 1e-8
    # the stance then ends at lift-off, and the stride at the next apex, lower in energy
    assert [tr.name for tr in r.transitions][:2] == ["touchdown", "liftoff"]


def test_apex_section_closes_the_parallelogram(model):
    """The declared section: robot_vy fixed, robot_x cyclic (1), q_knee forgotten (0: it is
    reset at touchdown), and the loop's two closure equations solved together for the foot
    and tendon angles: the closed form foot = thigh, tendon = tibia to 1e-12."""
    s = setup_gait(model, section="apex")
    assert s.declared
    assert s.rmap.reduced_names == ("thigh_omega", "tibia_omega", "robot_vx", "thigh_theta",
                                    "tibia_theta", "robot_y")
    assert dict((lab, v) for v, lab in s.trivial) == {
        "robot_vy: the section apex": 0.0, "robot_x: cyclic": 1.0,
        "q_knee: forgotten by the stride": 0.0}
    assert s.constraints == (("loop_O5_x", "foot_theta"), ("loop_O5_y", "tendon_theta"))
    Z = np.array([[0.0, 0.0, 3.0, -0.9, -2.6, 1.4], [1.0, -2.0, 2.0, -0.6, -2.3, 1.2]])
    X, st, msg = s.rmap.assemble(Z, s.rmap.params)
    assert np.all(st == 0), msg
    i = {n: k for k, n in enumerate(s.rmap.state_names)}
    np.testing.assert_allclose(X[:, i["foot_theta"]], Z[:, 3], atol=1e-12, rtol=0)
    np.testing.assert_allclose(X[:, i["tendon_theta"]], Z[:, 4], atol=1e-12, rtol=0)


def test_the_documented_apexes_reproduce(model):
    """docs/gaits.md: from the default apex the reconstruction loses about 20 J per stride
    (apex energies 192.8, 173.6, 154.7, 143.2 J) and its knee, free in flight, drifts until
    the parallelogram folds flat after the 4th apex (a singular-configuration status)."""
    from examples.linkage_leg_hop_search import iterate

    xs, status, message = iterate(model, {})
    cm = model.compiled()
    p = cm.params(**model.values("hop"))
    E = [cm.outputs(0.0, x, p)[cm.output_names.index("energy")] for x in xs]
    np.testing.assert_allclose(E, [192.82, 173.61, 154.74, 143.21], atol=0.01)
    assert "singular configuration" in message.lower()


@pytest.mark.slow
def test_no_fixed_point_of_the_reconstruction_from_the_documented_guesses(model):
    """The search's Newton part for the reconstruction: none of the 13 guesses converges."""
    import io

    from examples.linkage_leg_hop_search import CASES, search

    found = search(model, *CASES[0], out=io.StringIO())
    assert found == []


def test_the_documented_thrust_hop_reproduces(model):
    """docs/gaits.md: with a stance thrust of -40 N m the search found a periodic hop (apex
    1.2191289 m at 2.2522232 m/s, period 0.610462 s) whose largest multiplier is 2.06:
    unstable. Newton from the documented (8-digit) values finds it again and its multipliers
    within 1e-4 of the documented ones (2.06068, -1.32666, 0.930966, -0.0593408, two ~0)."""
    s = setup_gait(model, section="apex", overrides={"tau_stance": -40.0})
    doc = {"thigh_omega": 1.9666173, "tibia_omega": 1.0413441, "robot_vx": 2.2522232,
           "thigh_theta": -0.99216074, "tibia_theta": -2.7686544, "robot_y": 1.2191289}
    from gaits import find_fixed_point

    fp = find_fixed_point(s.rmap, [doc[k] for k in s.rmap.reduced_names])
    assert fp.ok, fp.message
    for k, v in doc.items():
        assert abs(fp.value(k) - v) < 1e-6, k
    assert abs(fp.period - 0.610462) < 1e-6
    mus = np.sort_complex(fp.multipliers)
    want = np.sort_complex(np.array([2.06068, -1.32666, 0.930966, -0.0593408, 0.0, 0.0]))
    assert np.max(np.abs(mus - want)) < 1e-4
    assert not fp.stable and fp.max_multiplier > 2.0
