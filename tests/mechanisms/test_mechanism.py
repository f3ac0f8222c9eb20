"""The mechanism layer: assembly, the choice of states, errors, and the force elements.

References: closed-form four-bar kinematics (tests/mechanisms/reference.py), and for the force
elements the Newton-Euler equation of one pinned bar written out by hand, integrated by
solve_ivp (DOP853, rtol 1e-12).
"""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bondgraph.errors import ModelError
from codegen import compile_model
from mechanisms.mechanism import (
    Body,
    Contact,
    Damper,
    Force,
    InconsistentInitialState,
    InitialState,
    Joint,
    Mechanism,
    Spring,
    Torque,
)

from .reference import fourbar_points, wrap


def fourbar(**kw):
    d = dict(
        ground={"A": (0, 0), "D": (0.30, 0)},
        bodies=[Body("crank", 0.5, "slender", {"A": (0, 0), "B": (0.10, 0)}),
                Body("coupler", 1.0, "slender", {"B": (0, 0), "C": (0.35, 0)}),
                Body("rocker", 0.8, "slender", {"D": (0, 0), "C": (0.25, 0)})],
        joints=[Joint("ground.A", "crank.A"), Joint("crank.B", "coupler.B"),
                Joint("coupler.C", "rocker.C"), Joint("rocker.D", "ground.D")],
        torques=[Torque("2.0 - 0.5*crank_omega", joint="A", name="motor")],
        initial_states=[InitialState(values={"crank_theta": 0.0}, assembly={"C": "elbow-up"})])
    d.update(kw)
    return Mechanism("fb", **d)


@pytest.mark.parametrize("mode, up", [("elbow-up", True), ("elbow-down", False)])
def test_assembly_modes_against_the_closed_form(mode, up):
    m = fourbar()
    for crank in np.linspace(0, 2 * np.pi, 13):
        a = m.assemble({"crank_theta": crank, "crank_omega": 2.0}, assembly={"C": mode})
        assert a.modes["C"] == mode
        B, C = fourbar_points(crank, (0, 0), (0.30, 0), 0.10, 0.35, 0.25, lib=np, up=up)
        th_k = math.atan2(C[1] - B[1], C[0] - B[0])
        th_r = math.atan2(C[1], C[0] - 0.30)
        assert abs(wrap(a.coordinates["coupler_theta"] - th_k)) < 1e-13
        assert abs(wrap(a.coordinates["rocker_theta"] - th_r)) < 1e-13
        # rates from J qdot = 0 against the derivative of the closed form (central differences)
        h = 1e-6
        Bp, Cp = fourbar_points(crank + h, (0, 0), (0.30, 0), 0.10, 0.35, 0.25, lib=np, up=up)
        Bm, Cm = fourbar_points(crank - h, (0, 0), (0.30, 0), 0.10, 0.35, 0.25, lib=np, up=up)
        d_r = wrap(math.atan2(Cp[1], Cp[0] - 0.3) - math.atan2(Cm[1], Cm[0] - 0.3)) / (2 * h)
        assert abs(a.rates["rocker_omega"] - 2.0 * d_r) < 1e-7
        assert a.residual < 1e-15


def test_assemble_with_parameters_and_a_guess():
    m = fourbar()
    a1 = m.assemble({"crank_theta": 1.0}, guess={"coupler_theta": 0.5, "rocker_theta": 1.5})
    a2 = m.assemble({"crank_theta": 1.0}, guess={"coupler_theta": -0.8, "rocker_theta": -1.7})
    assert a1.modes["C"] != a2.modes["C"]  # the guess picks the branch
    heavy = m.assemble({"crank_theta": 1.0}, params={"crank_m": 2.0}, assembly={"C": "elbow-up"})
    assert heavy.coordinates == m.assemble({"crank_theta": 1.0},
                                           assembly={"C": "elbow-up"}).coordinates
    with pytest.raises(ModelError, match="is the rate of 'rocker_theta', which the loops solve"):
        m.assemble({"crank_theta": 1.0, "rocker_omega": 1.0})
    with pytest.raises(ModelError, match="under-determined"):
        m.assemble({})
    with pytest.raises(ModelError, match="no joint of that name"):
        m.assemble({"crank_theta": 1.0}, assembly={"Q": "elbow-up"})


def test_check_initial_state_refuses_an_open_loop():
    m = fourbar()
    x = m.initial_state()
    assert max(abs(v) for v in m.check_initial_state(x).values()) < 1e-15
    x["rocker_theta"] += 0.07  # a gap of 0.017 m, as in the issue
    with pytest.raises(InconsistentInitialState) as info:
        m.check_initial_state(x)
    msg = str(info.value)
    assert "loop `D`" in msg and "bodies ground, crank, coupler, rocker" in msg
    gap = math.hypot(*m.loop_residuals(x).values())
    assert 0.015 < gap < 0.02 and "exceeds the tolerance 1e-09" in msg
    # as an array in the compiled model's order
    cm_names = m.derive().state_names
    arr = np.array([x[n] for n in cm_names])
    with pytest.raises(InconsistentInitialState):
        m.check_initial_state(arr, state_names=cm_names)


def test_the_builder_chooses_the_crank_whatever_the_order():
    m = fourbar(bodies=list(reversed(fourbar().bodies)), torques=[])
    ch = m.coordinate_choice
    assert ch.independent == ("crank_theta",)
    assert any("rocker_theta" in n and "cannot turn a full revolution" in n for n in ch.notes)
    assert ch.grubler == 1 and ch.dof == 1


def test_a_rocker_driver_is_kept_and_reported():
    m = fourbar(drivers=["rocker"])
    with pytest.warns(UserWarning, match="rocker_theta.*cannot turn a full revolution"):
        ch = m.coordinate_choice
    assert ch.independent == ("rocker_theta",)


def test_over_constrained_names_the_loop():
    m = Mechanism(
        "double-parallelogram", ground={"A": (0, 0), "D": (0.3, 0), "E": (0.15, 0)},
        bodies=[Body("c1", 0.1, "slender", {"A": (0, 0), "B": (0.1, 0)}),
                Body("c2", 0.1, "slender", {"D": (0, 0), "C": (0.1, 0)}),
                Body("c3", 0.1, "slender", {"E": (0, 0), "F": (0.1, 0)}),
                Body("cp", 0.3, 0.01, {"B": (0, 0), "C": (0.3, 0), "F": (0.15, 0)}, com=(0.15, 0))],
        joints=[Joint("ground.A", "c1.A"), Joint("ground.D", "c2.D"), Joint("ground.E", "c3.E"),
                Joint("c1.B", "cp.B"), Joint("cp.C", "c2.C"), Joint("c3.F", "cp.F")],
        initial_states=[InitialState(values={"c1_theta": 1.0},
                                     guess={"c2_theta": 1.0, "c3_theta": 1.0, "cp_theta": 0.0})])
    with pytest.raises(ModelError) as info:
        m.coordinate_choice  # noqa: B018
    msg = str(info.value)
    assert "over-constrained" in msg and "joint `F`" in msg and "Grübler count 0" in msg
    assert "`joints[5]`" in msg


def test_a_structure_cannot_move():
    m = Mechanism("triangle", ground={"A": (0, 0), "B": (0.3, 0)},
                  bodies=[Body("b1", 0.1, "slender", {"A": (0, 0), "C": (0.2, 0)}),
                          Body("b2", 0.1, "slender", {"B": (0, 0), "C": (0.2, 0)})],
                  joints=[Joint("ground.A", "b1.A"), Joint("ground.B", "b2.B"),
                          Joint("b1.C", "b2.C")],
                  initial_states=[InitialState(guess={"b1_theta": 0.7, "b2_theta": 2.4})])
    with pytest.raises(ModelError, match="cannot move: Grübler count 0"):
        m.coordinate_choice  # noqa: B018


def test_a_massless_free_link_is_under_constrained():
    m = Mechanism("dp", ground={"O": (0, 0)},
                  bodies=[Body("l1", 1.0, "slender", {"O": (0, 0), "E": (1, 0)}),
                          Body("l2", 0.0, 0.0, {"O": (0, 0), "E": (1, 0)})],
                  joints=[Joint("ground.O", "l1.O"), Joint("l1.E", "l2.O")])
    with pytest.raises(ModelError, match="under-constrained: the coordinate `l2_theta` moves no mass"):
        m.coordinate_choice  # noqa: B018


def test_python_api_errors_name_the_part():
    with pytest.raises(ModelError, match="mechanism 'fb': `joints\\[1\\].b`: no body 'copler' "
                                         "\\(did you mean 'coupler'"):
        fourbar(joints=[Joint("ground.A", "crank.A"), Joint("crank.B", "copler.B")])
    with pytest.raises(ModelError, match="`springs\\[0\\]`: give exactly one of `stiffness` or `law`"):
        fourbar(springs=[Spring(joint="B")])
    with pytest.raises(ModelError, match="already used by a body"):
        fourbar(torques=[Torque("1", body="crank", name="crank")])


# ---------------------------------------------------------------------- force elements
@pytest.mark.slow
def test_springs_dampers_forces_and_inputs_on_a_pinned_bar():
    """A bar pinned at O with every force element, against Newton-Euler about O."""
    L, mass = 1.0, 2.0
    m = Mechanism(
        "bar", inputs=["u"], parameters=dict(k=5.0, c=0.4, ks=10.0, cs=0.3),
        ground={"O": (0, 0), "P": (0.6, 0.9)},
        bodies=[Body("bar", mass, "slender", {"O": (0, 0), "E": (L, 0)})],
        joints=[Joint("ground.O", "bar.O", name="pin")],
        springs=[Spring(name="twist", joint="pin", stiffness="k", rest=0.3),
                 Spring(name="cord", between=("bar.E", "ground.P"), law="ks*q + 20*q**3",
                        rest=0.5)],
        dampers=[Damper(name="hinge", joint="pin", damping="c"),
                 Damper(name="dash", between=("bar.E", "ground.P"), damping="cs")],
        forces=[Force("bar.E", fx="0.5*sin(3*t)", fy="-0.2", name="push")],
        torques=[Torque("u", body="bar", name="drive")],
        initial_states=[InitialState(values={"bar_theta": 0.2, "bar_omega": 1.0})])
    system = m.derive()
    cm = compile_model(system)
    x0 = m.state_vector(m.initial_state(), cm.state_names)
    # the joint spring starts at its deflection angle - rest
    assert x0[cm.state_index["q_twist"]] == pytest.approx(0.2 - 0.3)
    t = np.linspace(0, 4, 401)
    res = cm.simulate(x0, t, u=np.array([0.7]), rtol=1e-12, atol=1e-13)
    assert res.success, res.message
    I_O, g = mass * L**2 / 3, 9.81
    P = np.array([0.6, 0.9])

    def rhs(t, z):
        th, w = z
        E = L * np.array([math.cos(th), math.sin(th)])
        vE = L * w * np.array([-math.sin(th), math.cos(th)])
        d = E - P
        ls = np.linalg.norm(d)
        u = d / ls
        q = ls - 0.5
        f = -(10.0 * q + 20 * q**3) - 0.3 * (u @ vE)  # tension along u (on E)
        F = f * u + np.array([0.5 * math.sin(3 * t), -0.2])
        tau = (-mass * g * L / 2 * math.cos(th) - 5.0 * (th - 0.3) - 0.4 * w + 0.7
               + E[0] * F[1] - E[1] * F[0])
        return [w, tau / I_O]

    ref = solve_ivp(rhs, (0, 4), [0.2, 1.0], t_eval=t, method="DOP853", rtol=1e-12, atol=1e-12)
    err = np.max(np.abs(res.x[:, cm.state_index["bar_theta"]] - ref.y[0]))
    assert err < 3e-10, err  # measured 3.0e-12 rad


@pytest.mark.slow
def test_contact_holds_a_translating_body_to_its_anchor():
    """A translating block on a contact (spring + damper to an anchor), with a cubic spring law."""
    m = Mechanism(
        "block", parameters=dict(k=100.0, c=3.0),
        bodies=[Body("block", 2.0, rotates=False, points={"P": (0, 0)})],
        contacts=[Contact("block.P", law="k*q + 500*q**3", damping="c", anchor=(0.0, 0.0),
                          name="pad")],
        initial_states=[InitialState(values={"block_x": 0.05, "block_y": 0.1,
                                             "block_vx": 0.0, "block_vy": -1.0})])
    cm = compile_model(m.derive())
    x0 = m.state_vector(m.initial_state(), cm.state_names)
    assert x0[cm.state_index["q_pad_y"]] == pytest.approx(0.1)
    t = np.linspace(0, 2, 201)
    res = cm.simulate(x0, t, rtol=1e-12, atol=1e-13)

    def rhs(t, z):
        x, y, vx, vy = z
        return [vx, vy, (-(100 * x + 500 * x**3) - 3 * vx) / 2,
                (-(100 * y + 500 * y**3) - 3 * vy) / 2 - 9.81]

    ref = solve_ivp(rhs, (0, 2), [0.05, 0.1, 0.0, -1.0], t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    ix = cm.state_index
    err = max(np.max(np.abs(res.x[:, ix["block_y"]] - ref.y[1])),
              np.max(np.abs(res.x[:, ix["q_pad_x"]] - ref.y[0])))
    assert err < 3e-10, err  # measured 3.9e-12 m


def test_no_warning_for_a_good_choice():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fourbar().coordinate_choice  # noqa: B018


def test_a_joint_torque_with_the_ground_on_side_b_acts_on_a_with_the_opposite_sign():
    import sympy as sp

    base = fourbar()
    flipped = fourbar(
        joints=[Joint("crank.A", "ground.A")] + list(base.joints[1:]),
        torques=[Torque("-(2.0 - 0.5*crank_omega)", joint="A", name="motor")])
    s0, s1 = base.derive(), flipped.derive()
    assert s0.state_names == s1.state_names
    syms = list(s0.states) + list(s0.params)
    f0 = sp.lambdify(syms, [s0.M, s0.F], "numpy")
    f1 = sp.lambdify(list(s1.states) + list(s1.params), [s1.M, s1.F], "numpy")
    p = [s0.param_defaults[q.name] for q in s0.params]
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.uniform(-3, 3, s0.n_states)
        (M0, F0), (M1, F1) = f0(*x, *p), f1(*x, *p)
        assert np.allclose(np.array(M0, float), np.array(M1, float), rtol=1e-13, atol=0)
        assert np.allclose(np.array(F0, float), np.array(F1, float), rtol=1e-13, atol=1e-13)


def test_outputs_and_events_are_text_in_the_systems_own_names(examples):
    """What a model description adds to any derived system: parsed back safely, same values."""
    import sympy as sp

    from bondgraph.expressions import parse_expression

    m = examples("linkage-leg-file")
    s = m.derive()
    names = {x.name: x for x in (*s.states, *s.rates, *s.params, *s.inputs)}
    names["t"] = s.t
    texts = m.outputs()
    assert list(texts)[:2] == ["loop_O5_x", "loop_O5_y"] and "toe_x" in texts
    for k, text in texts.items():
        assert sp.simplify(parse_expression(text, names) - s.outputs[k]) == 0
    ev = m.events()["touchdown"]
    assert ev["terminal"] is True and ev["direction"] == -1
    assert parse_expression(ev["expr"], names) == s.outputs["toe_y"]
    assert m.units()["loop_O5_x"] == "m" and m.units()["thigh_omega"] == "rad/s"


def test_velocity_outputs_are_time_derivatives_of_positions():
    """`<point>_vx` in an output: the chain rule in the rates, equal to J_point qdot."""
    m = fourbar(outputs={"vc": "coupler_C_vx", "w": "rocker_omega"})
    s = m.derive()
    a = m.assemble({"crank_theta": 0.7, "crank_omega": 1.5}, assembly={"C": "elbow-up"})
    sub = {x: a.states.get(x.name, 0.0) for x in s.states}
    rates = {"crank_theta": 1.5, "coupler_theta": a.rates["coupler_omega"],
             "rocker_theta": a.rates["rocker_omega"]}
    sub.update({r: rates.get(r.name[:-4], 0.0) for r in s.rates})
    sub.update({p: s.param_defaults[p.name] for p in s.params})
    vc = float(s.outputs["vc"].xreplace(sub))
    nk = m.numeric()
    q = np.array([a.coordinates[c.name] for c in m.coordinates])
    qd = np.array([a.rates[c.rate] for c in m.coordinates])
    _, Jc = nk.chain("coupler", "C").eval(q, True)
    assert abs(vc - (Jc @ qd)[0]) < 1e-14
    assert abs(float(s.outputs["w"].xreplace(sub)) - a.rates["rocker_omega"]) < 1e-14


def test_complete_state_and_state_problems_for_a_model_description():
    m = fourbar()
    x = dict(m.initial_state())
    assert m.state_problems(x, {"g": 9.81}) == []
    x["crank_theta"] = 1.0  # the user moves the crank: the loop opens
    probs = m.state_problems(x)
    assert len(probs) >= 1 and "loop `D`" in probs[0]
    done = m.complete_state(x, {}, given={"crank_theta"})
    assert done["crank_theta"] == 1.0 and m.state_problems(done) == []
    ref = m.assemble({"crank_theta": 1.0}, assembly={"C": "elbow-up"})  # same branch as before
    assert abs(done["rocker_theta"] - ref.coordinates["rocker_theta"]) < 1e-13


def test_joint_types_each_class_does_its_own_part():
    """One class per joint type (mechanisms.joints): the Grübler count 3 n - sum of the
    constraints (Kutzbach's formula for planar linkages: 2 per revolute or prismatic joint,
    1 per prismatic joint between bodies that do not turn), the rows of the loop each closes,
    and the one-line errors for an unknown type or a prismatic joint slid on the ground."""
    from mechanisms.joints import JOINT_TYPES, Prismatic, Revolute

    assert isinstance(Joint("a.A", "b.B").kind, Revolute)
    assert isinstance(Joint("a.A", "b.B", type="prismatic").kind, Prismatic)
    assert set(JOINT_TYPES) == {"revolute", "prismatic"}
    m = fourbar()
    assert m.grubler() == 3 * 3 - 2 * 4 == 1
    assert m.loops[0].rows == ("loop_D_x", "loop_D_y")
    # a slider-crank: 3 bodies, 3 revolute joints and one prismatic: 9 - 8 = 1
    sc = Mechanism(
        "slider", ground={"O": (0, 0), "G": (0, 0)},
        bodies=[Body("crank", 1.0, "slender", {"O": (0, 0), "A": (0.1, 0)}),
                Body("rod", 1.0, "slender", {"A": (0, 0), "B": (0.3, 0)}),
                Body("piston", 1.0, 0.01, {"B": (0, 0)})],
        joints=[Joint("ground.O", "crank.O"), Joint("crank.A", "rod.A"),
                Joint("rod.B", "piston.B"), Joint("piston.B", "ground.G", type="prismatic",
                                                   name="guide")],
        initial_states=[InitialState(values={"crank_theta": 0.3})])
    assert sc.grubler() == 3 * 3 - 2 * 4 == 1
    assert sc.loops[0].rows == ("loop_guide_n", "loop_guide_angle")
    with pytest.raises(ModelError, match=r"`joints\[3\].type`: unknown joint type 'ball'; use "
                                         r"\"revolute\" or \"prismatic\""):
        fourbar(joints=[*fourbar().joints[:3], Joint("rocker.D", "ground.D", type="ball")])
    with pytest.raises(ModelError, match=r"`joints\[0\].a`: the sliding point `a` of a prismatic"):
        fourbar(joints=[Joint("ground.A", "crank.A", type="prismatic"), *fourbar().joints[1:]])
