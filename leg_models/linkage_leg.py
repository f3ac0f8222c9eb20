"""The Linkage Leg of Ragusila & Emami (2014) as a bond graph (their Fig. 3).

Five planar rigid-body modules (:mod:`mechanisms.rigid_body`) and a toe-ground model:

- ``thigh`` {O0 O1 O4}, ``tibia`` {O1 O2}, ``foot`` {O5 O2 O3} (a straight bar,
  parallel to the thigh), ``tendon`` {O4 O5} (parallel to the tibia): the
  parallelogram four-bar, a closed kinematic chain;
- ``robot``: the robot body, a point mass at the hip O0 whose pitch is held fixed;
- revolute joints at O0 (robot-thigh), O1 (thigh-tibia), O2 (tibia-foot),
  O4 (thigh-tendon) and O5 (tendon-foot);
- the knee spring ``knee_spring`` (a C of stiffness ``k_knee`` on the relative
  angular velocity of tibia and thigh), the hip motor ``hip_motor`` (an Se on the
  thigh's rotation), and the ground model at the toe O3: ``ground_kx``,
  ``ground_ky`` (C, ``k_ground``) and ``ground_cx``, ``ground_cy`` (R, ``c_ground``)
  holding the toe to its touchdown point.

One graph serves every phase; the phase is a choice of parameters (stance:
``k_knee``, ``k_ground``, ``c_ground`` on, ``kp = kd = 0``; swing: springs and
ground off, hip law on), so a compiled kernel runs both.

States (in this order): ``thigh_omega, tibia_omega`` (absolute angular rates;
hip rate ``th1' = thigh_omega``, knee rate ``th2' = tibia_omega - thigh_omega``),
``robot_vx, robot_vy`` (hip velocity), ``q_knee`` (``th2 - th2_rest``),
``q_ground_x, q_ground_y`` (toe displacement from its touchdown point), then the
body angles ``thigh_theta`` (= th1), ``tibia_theta`` (= th1 + th2),
``foot_theta`` (= th1), ``tendon_theta`` (= th1 + th2), and the hip position
``hip_x, hip_y``. Every other inertia is dependent (derivative causality), so
any of ``m1..m4, mrobot, I3, I4`` can be set to 0 at run time.

Hip torque (swing): ``tau = J_hip (kp (th_td - th1) - kd th1') + u_scale u_hip``,
with ``u_hip`` an input (the open-loop replay of a recorded torque) and ``u_scale``
the replay's scale (a parameter, so a batch shares one input table).
"""

from __future__ import annotations

import math

import numpy as np

from bondgraph.errors import ModelError
from bondgraph.model import (
    NONNEGATIVE,
    POSITIVE,
    Bound,
    EventDef,
    ModelSpec,
    ParameterSet,
    Phase,
    PhaseSequence,
    Transition,
)

from .parameters import PARALLELOGRAM_TOLERANCE_M as tol
from .parameters import PARAMS_DIR, load_case
from .scenes import LinkageLegGeometry

__all__ = [
    "build",
    "model_spec",
    "parameter_set",
    "initial_state_values",
    "ELEMENTS",
    "ELEMENT_PARAMS",
    "PHASES",
    "param_values",
    "initial_state",
    "hip_knee",
    "hip_inertia",
    "toe_position",
    "loop_residual",
]

#: the step-1 candidate set S of the paper, in its order
ELEMENTS = ("m1", "m2", "m3", "m4", "mrobot", "I3", "I4")
#: parameters zeroed for each element of S (a mass removes both translational
#: inertias of its body and its weight, both through the one parameter)
ELEMENT_PARAMS = {e: (e,) for e in ELEMENTS}
PHASES = ("stance", "swing")

GEOMETRY = ("a1", "a2", "a3", "a4", "a5", "a6", "a7", "a8", "x3")


def build(name: str = "linkage-leg", *, without: tuple = ()):
    """The Linkage Leg bond graph (defaults: case 3, stance parameters).

    Parameters
    ----------
    without : tuple of str
        Elements of S to leave out of the graph altogether (``"m2"``: the tibia
        without translational inertias and weight; ``"I3"``: the foot without
        rotational inertia). For checking that zeroing them at run time is the same.
    """
    from bondgraph import BondGraph, C, R

    from .rigid_body import hip_motor, joint_torque, planar_body, point_mass, revolute

    bad = [w for w in without if w not in ELEMENTS or w == "mrobot"]
    if bad:
        raise ModelError(f"`without`: {bad} cannot be left out; choose from m1, m2, m3, m4, I3, I4")
    wo = set(without)
    g = BondGraph(name, doc="Linkage Leg (Ragusila & Emami 2014, Fig. 3)")
    defaults = dict(
        a1=0.45, a2=0.20, a3=0.25, a4=0.56, a5=0.50, a6=0.20, a7=0.70, a8=0.56, x3=0.35,
        m1=0.5, m2=0.5, m3=0.5, m4=0.1, mrobot=10.0,
        I1=0.5 * 0.45**2 / 12, I2=0.5 * 0.56**2 / 12, I3=0.5 * 0.70**2 / 12, I4=0.1 * 0.56**2 / 12,
        g=9.81, k_knee=38.4 * 180 / math.pi, k_ground=1.0e4, c_ground=100.0,
        J_hip=0.0, kp=0.0, kd=0.0, th_td=-math.pi / 4, u_scale=1.0,
    )
    units = dict(k_knee="N m/rad", k_ground="N/m", c_ground="N s/m", J_hip="kg m^2", kp="1/s^2",
                 kd="1/s", th_td="rad", g="m/s^2")
    # a2 (O1O4) and a7 (O3O5) follow from the parallelogram: a2 = a1 - a3, a7 = a5 + a6
    defaults.update(a2="a1 - a3", a7="a5 + a6")
    for k, v in defaults.items():
        unit = units.get(k, "m" if k in GEOMETRY else ("kg" if k.startswith("m") else "kg m^2"))
        g.param(k, v, unit=unit)
    g.input("u_hip", doc="open-loop hip torque (N m), added to the closed-loop law")

    thigh = planar_body({"O0": ("-a/2", 0), "O1": ("a/2", 0), "O4": ("a3 - a/2", 0)},
                        geometry={"a": 0.45, "a3": 0.25}, rotation="state", translation="dependent",
                        mass="m1" not in wo, name="thigh")
    tibia = planar_body({"O1": ("-a/2", 0), "O2": ("a/2", 0)}, geometry={"a": 0.56},
                        rotation="state", translation="dependent", mass="m2" not in wo, name="tibia")
    # foot frame x from O5 towards O3; its centre is x3 from O3
    foot = planar_body({"O3": ("x3", 0), "O2": ("x3 - a5", 0), "O5": ("x3 - a5 - a6", 0)},
                       geometry={"x3": 0.35, "a5": 0.5, "a6": 0.2}, rotation="dependent",
                       translation="dependent", mass="m3" not in wo, inertia="I3" not in wo,
                       name="foot")
    tendon = planar_body({"O4": ("-a/2", 0), "O5": ("a/2", 0)}, geometry={"a": 0.56},
                         rotation="dependent", translation="dependent", mass="m4" not in wo,
                         inertia="I4" not in wo, name="tendon")
    robot = point_mass(translation="state", name="robot")
    g.add_submodel(thigh, "thigh", params=dict(m="m1", J="I1", g="g", a="a1", a3="a3"))
    g.add_submodel(tibia, "tibia", params=dict(m="m2", J="I2", g="g", a="a4"))
    g.add_submodel(foot, "foot", params=dict(m="m3", J="I3", g="g", x3="x3", a5="a5", a6="a6"))
    g.add_submodel(tendon, "tendon", params=dict(m="m4", J="I4", g="g", a="a8"))
    g.add_submodel(robot, "robot", params=dict(m="mrobot", g="g"))
    # joints
    g.bond("robot.x", "thigh.O0_x")
    g.bond("robot.y", "thigh.O0_y")
    revolute(g, "thigh.O1", "tibia.O1")
    revolute(g, "tibia.O2", "foot.O2")
    revolute(g, "thigh.O4", "tendon.O4")
    revolute(g, "tendon.O5", "foot.O5")
    # knee spring on th2 = tibia angle - thigh angle
    joint_torque(g, "thigh.omega", "tibia.omega", "knee",
                 [C("knee_spring", stiffness="k_knee", state="q_knee")])
    # hip motor on the thigh (the robot body's pitch is held fixed)
    hip_motor(g, "thigh")
    # ground model at the toe O3
    for ax in "xy":
        g.add(C(f"ground_k{ax}", stiffness="k_ground", state=f"q_ground_{ax}"),
              R(f"ground_c{ax}", "c_ground"))
        g.bond(f"foot.O3_{ax}", f"ground_k{ax}")
        g.bond(f"foot.O3_{ax}", f"ground_c{ax}")
    g.displacement("hip_x", of="robot.vx", doc="hip O0 position x")
    g.displacement("hip_y", of="robot.vy", doc="hip O0 position y")
    return g


def param_values(lp, phase: str, *, j_hip: float | None = None) -> dict:
    """Graph parameter values for a :class:`~leg_models.parameters.LegParameters` and phase.

    Parameters
    ----------
    lp : LegParameters
    phase : {"stance", "swing"}
    j_hip : float, optional
        Hip inertia used by the swing torque law (default: the full leg's at the
        swing initial configuration, ``lp.swing_j_hip``).
    """
    if phase not in PHASES:
        raise ModelError(f"phase {phase!r}: must be one of {PHASES}")
    v = {k: getattr(lp, k) for k in GEOMETRY}
    v.update(lp.masses)
    v.update(lp.inertias)
    v["g"] = lp.g
    v["th_td"] = lp.hip_th_td
    v["u_scale"] = 1.0
    if phase == "stance":
        v.update(k_knee=lp.k_knee, k_ground=lp.k_ground, c_ground=lp.c_ground, J_hip=0.0, kp=0.0, kd=0.0)
    else:
        v.update(k_knee=0.0, k_ground=0.0, c_ground=0.0,
                 J_hip=lp.swing_j_hip if j_hip is None else j_hip, kp=lp.hip_kp, kd=lp.hip_kd)
    return v


def initial_state(lp, phase: str, state_names) -> np.ndarray:
    """The initial state vector (in `state_names` order) of a phase.

    Stance: the touchdown state (toe at its anchor, knee spring at rest); swing:
    the swing initial state with the hip at the height that puts the toe on the
    ground (``y = 0``), as just after lift-off.
    """
    values = initial_state_values(lp, phase)
    missing = [n for n in state_names if n not in values]
    if missing:
        raise ModelError(f"initial_state: unknown states {missing} (is this the Linkage Leg model?)")
    return np.array([values[n] for n in state_names], dtype=float)


def initial_state_values(lp, phase: str) -> dict:
    """The initial state of a phase as ``{state name: value}`` (see :func:`initial_state`)."""
    if phase == "stance":
        (x, y, th1, th2), (vx, vy, d1, d2) = lp.stance_q0, lp.stance_qd0
        toe = np.array([x, y]) + lp.toe_from_hip(th1, th2)
        qk, qx, qy = 0.0, 0.0, 0.0
        x, y = x - toe[0], y - toe[1]  # world frame with the toe anchor at the origin
    else:
        (x, y, th1, th2), (vx, vy, d1, d2) = lp.swing_q0, lp.swing_qd0
        toe = lp.toe_from_hip(th1, th2)
        x, y = 0.0, -toe[1]
        qk, qx, qy = th2 - lp.knee_rest, 0.0, 0.0
    return dict(
        thigh_omega=d1, tibia_omega=d1 + d2, robot_vx=vx, robot_vy=vy, q_knee=qk,
        q_ground_x=qx, q_ground_y=qy, thigh_theta=th1, tibia_theta=th1 + th2, foot_theta=th1,
        tendon_theta=th1 + th2, hip_x=x, hip_y=y,
    )


def hip_inertia(lp, th1: float, th2: float, zero=()) -> float:
    """The leg's moment of inertia about the hip O0 at ``(th1, th2)`` with the elements `zero` removed."""
    zero = set(zero)
    c = lp.centres_from_hip(th1, th2)
    J = 0.0
    for k, (m, I) in enumerate((("m1", "I1"), ("m2", "I2"), ("m3", "I3"), ("m4", "I4"))):
        mk = 0.0 if m in zero else getattr(lp, m)
        Ik = 0.0 if I in zero else getattr(lp, I)
        J += Ik + mk * float(c[k] @ c[k])
    return J


def hip_knee(x: np.ndarray, state_names) -> tuple:
    """Hip and knee angles ``th1 = thigh_theta``, ``th2 = tibia_theta - thigh_theta`` (rad)."""
    idx = {n: i for i, n in enumerate(state_names)}
    x = np.asarray(x)
    th1 = x[..., idx["thigh_theta"]]
    return th1, x[..., idx["tibia_theta"]] - th1


def toe_position(x: np.ndarray, state_names, p: dict) -> np.ndarray:
    """World position of the toe O3 from the hip position and the thigh/tibia angles, shape (..., 2)."""
    idx = {n: i for i, n in enumerate(state_names)}
    x = np.asarray(x)
    th1 = x[..., idx["thigh_theta"]]
    th12 = x[..., idx["tibia_theta"]]
    r = p["a1"] + p["a5"]
    return np.stack([
        x[..., idx["hip_x"]] + r * np.cos(th1) + p["a4"] * np.cos(th12),
        x[..., idx["hip_y"]] + r * np.sin(th1) + p["a4"] * np.sin(th12),
    ], axis=-1)


def loop_residual(x: np.ndarray, state_names, p: dict) -> np.ndarray:
    """Distance between O5 reached through thigh-tendon and through tibia-foot (m).

    Uses the four integrated body angles, so it measures how well the
    integration keeps the closed chain closed.
    """
    idx = {n: i for i, n in enumerate(state_names)}
    x = np.asarray(x)

    def u(a):
        return np.stack([np.cos(a), np.sin(a)], axis=-1)

    th_thigh = x[..., idx["thigh_theta"]]
    th_tibia = x[..., idx["tibia_theta"]]
    th_foot = x[..., idx["foot_theta"]]
    th_tendon = x[..., idx["tendon_theta"]]
    via_tendon = p["a3"] * u(th_thigh) + p["a8"] * u(th_tendon)
    via_foot = p["a1"] * u(th_thigh) + p["a4"] * u(th_tibia) - p["a6"] * u(th_foot)
    return np.linalg.norm(via_tendon - via_foot, axis=-1)


# ----------------------------------------------------------------------------------------------
# The model description every command shares (bondgraph.model.ModelSpec)
# ----------------------------------------------------------------------------------------------
LIFTOFF = "-(e_ground_ky + e_ground_cy)"
TOUCHDOWN = "hip_y + (a1 + a5)*sin(thigh_theta) + a4*sin(tibia_theta)"
#: the loop gap of the parallelogram (m): O5 reached through the tendon minus through the foot
LOOP_GAP = ("sqrt((a3*cos(thigh_theta) + a8*cos(tendon_theta) - a1*cos(thigh_theta)"
            " - a4*cos(tibia_theta) + a6*cos(foot_theta))**2"
            " + (a3*sin(thigh_theta) + a8*sin(tendon_theta) - a1*sin(thigh_theta)"
            " - a4*sin(tibia_theta) + a6*sin(foot_theta))**2)")
#: the largest loop gap an initial state may have (m)
LOOP_TOLERANCE = 1e-9


def parameter_set(lp):
    """The :class:`~bondgraph.model.ParameterSet` of a :class:`LegParameters` (one case file)."""
    stance, swing = param_values(lp, "stance"), param_values(lp, "swing")
    common = {k: v for k, v in stance.items() if swing.get(k) == v}
    return ParameterSet(
        name=lp.name, values=common,
        phase_values={"stance": {k: v for k, v in stance.items() if k not in common},
                      "swing": {k: v for k, v in swing.items() if k not in common}},
        initial_states={"stance": initial_state_values(lp, "stance"),
                        "swing": initial_state_values(lp, "swing")},
        durations={"stance": lp.stance_t_max, "swing": lp.swing_duration},
        source=lp.path, doc=f"Linkage Leg parameter set {lp.name}", data=lp)


def _relations(v: dict) -> list:
    """The parallelogram: tibia = tendon (a4 = a8), O1O4 = O2O5 (a1 - a3 = a6), 0 <= x3 <= a7."""
    out = []
    if abs(v["a4"] - v["a8"]) > tol:
        out.append(f"`a8` (tendon O4O5) = {v['a8']:g} must equal `a4` (tibia O1O2) = {v['a4']:g} "
                   "for the four-bar to be a parallelogram")
    if abs(v["a1"] - v["a3"] - v["a6"]) > tol:
        out.append(f"`a1` - `a3` (O1O4) = {v['a1'] - v['a3']:g} must equal `a6` (O2O5) = "
                   f"{v['a6']:g} for the four-bar to be a parallelogram")
    if v["a3"] >= v["a1"]:
        out.append(f"`a3` (O0O4) = {v['a3']:g} must be shorter than the thigh `a1` = {v['a1']:g}")
    if v["x3"] > v["a5"] + v["a6"]:
        out.append(f"`x3` = {v['x3']:g}: the foot's centre lies on O3O5, so x3 <= a5 + a6 = "
                   f"{v['a5'] + v['a6']:g}")
    return out


def _state_check(x: dict, v: dict) -> list:
    gap = float(loop_residual(np.array([x[n] for n in x]), list(x), v))
    if gap > LOOP_TOLERANCE:
        return [f"the four-bar loop (O5 through the tendon vs through the foot) is open by "
                f"{gap:.3g} m (limit {LOOP_TOLERANCE:g} m); thigh_theta must equal foot_theta and "
                "tibia_theta must equal tendon_theta"]
    return []


def _assemble(x: dict, v: dict, given: set) -> dict:
    """Close the parallelogram from the thigh and tibia angles (foot = thigh, tendon = tibia)."""
    x = dict(x)
    for dep, ind in (("foot_theta", "thigh_theta"), ("tendon_theta", "tibia_theta")):
        if dep not in given:
            x[dep] = x[ind]
    return x


def _swing_prepare(ctx):
    """Swing hip torque of a simplified leg: replay the full leg's (default) or close the loop.

    ``hip = "replay"``: the full model's closed-loop torque history, recorded once per
    parameter set, drives the simplified leg open loop, scaled by the ratio of hip inertias
    ``J_hip,simplified / J_hip,full`` (``u_scale``). ``hip = "closed"``: the law runs with the
    simplified leg's own ``J_hip``. The full leg (nothing zeroed) always runs the closed law.
    """
    lp = ctx["parameter_set"].data
    values, zero = dict(ctx["values"]), ctx["zero"]
    if lp is None or not zero:
        return values, None
    j_full = lp.swing_j_hip
    j_simple = hip_inertia(lp, lp.swing_th1, lp.swing_th2, zero)
    if ctx["options"]["hip"] == "closed":
        if "J_hip" not in ctx["overrides"]:
            values["J_hip"] = j_simple
        return values, None
    t_tab, tau = swing_torque_history(ctx["model"], ctx["parameter_set"], ctx["rtol"], ctx["atol"])
    values.update(kp=0.0, kd=0.0, u_scale=j_simple / j_full)
    return values, (t_tab, tau[:, None])


_TORQUE_CACHE: dict = {}


def swing_torque_history(model, pset, rtol: float = 1e-10, atol: float = 1e-12):
    """The full leg's closed-loop swing hip torque on its 1 ms grid: ``(t, tau)`` (cached)."""
    lp = pset.data
    key = (id(model), id(pset), rtol, atol)
    hit = _TORQUE_CACHE.get(key)
    if hit is None or hit[0] is not pset:
        run = model.simulate("swing", params=pset, dt=1e-3, rtol=rtol, atol=atol, outputs=False)
        idx = {n: i for i, n in enumerate(run.state_names)}
        th1, w1 = run.x[:, idx["thigh_theta"]], run.x[:, idx["thigh_omega"]]
        tau = lp.swing_j_hip * (lp.hip_kp * (lp.hip_th_td - th1) - lp.hip_kd * w1)
        if len(_TORQUE_CACHE) > 16:
            _TORQUE_CACHE.clear()
        _TORQUE_CACHE[key] = hit = (pset, run.t.copy(), tau)
    return hit[1], hit[2]


def model_spec():
    """The Linkage Leg as a :class:`~bondgraph.model.ModelSpec`: phases stance, swing, step."""
    sets = {}
    for path in sorted(PARAMS_DIR.glob("case*.json")):
        ps = parameter_set(load_case(path))
        sets[path.stem] = ps
    bounds = {k: POSITIVE for k in ("a1", "a3", "a4", "a5", "a6", "a8")}
    bounds["x3"] = Bound(0.0, why="the foot's centre lies on O3O5")
    for k in ("m1", "m2", "m3", "m4", "mrobot", "I1", "I2", "I3", "I4", "g", "k_knee", "k_ground",
              "c_ground", "J_hip", "kp", "kd"):
        bounds[k] = NONNEGATIVE
    phases = {
        "stance": Phase("stance", doc="toe held by the ground model, knee spring on; ends at "
                        "lift-off", events={"liftoff": {"terminal": True, "direction": -1}},
                        t_end=1.0, dt=1e-3, x0="stance"),
        "swing": Phase("swing", doc="knee free, no ground force, hip law on; body in flight",
                       events={}, t_end=0.63, dt=1e-3, x0="swing", options={"hip": ("replay", "closed")},
                       prepare=_swing_prepare),
        "step": PhaseSequence("step", ("swing", "stance"), (Transition(
            "touchdown", {"q_knee": 0.0, "q_ground_x": 0.0, "q_ground_y": 0.0},
            doc="the ground model anchors at the toe; the knee spring rests at the touchdown angle"),),
            doc="swing until the toe touches down, then stance until lift-off (the paper's Fig. 4)",
            t_max=2.5),
    }
    return ModelSpec(
        name="linkage-leg",
        description="the Linkage Leg: five rigid bodies, closed four-bar, knee spring, toe-ground model",
        build=build, parameter_sets=sets, default_parameter_set="case3",
        parameter_set_pattern="case{}",
        load_parameter_set=lambda path: parameter_set(load_case(path)),
        phases=phases, default_phase="stance",
        events={"liftoff": EventDef(LIFTOFF, True, -1, "vertical ground force back to 0"),
                "touchdown": EventDef(TOUCHDOWN, True, -1, "toe height falls through 0")},
        outputs={"th1": "thigh_theta", "th2": "tibia_theta - thigh_theta",
                 "toe_x": "hip_x + (a1 + a5)*cos(thigh_theta) + a4*cos(tibia_theta)",
                 "toe_y": TOUCHDOWN, "loop_gap": LOOP_GAP},
        removable=dict(ELEMENT_PARAMS), bounds=bounds, relations=_relations,
        state_check=_state_check, assemble=_assemble, plot=("th1", "th2", "hip_x", "hip_y"),
        units={"th1": "rad", "th2": "rad", "toe_x": "m", "toe_y": "m", "loop_gap": "m",
               "hip_x": "m", "hip_y": "m"},
        tolerances=(1e-10, 1e-12),
        energy={"potentials": GRAVITY}, geometry=_geometry,
    )


#: the bodies' weights as gravity potentials m g y of their centres (foot: x3 from O3)
GRAVITY = {
    "robot.gravity": ("gravity", "mrobot*g*hip_y", ("robot.gravity",)),
    "thigh.gravity": ("gravity", "m1*g*(hip_y + a1/2*sin(thigh_theta))", ("thigh.gravity",)),
    "tibia.gravity": ("gravity", "m2*g*(hip_y + a1*sin(thigh_theta) + a4/2*sin(tibia_theta))",
                      ("tibia.gravity",)),
    "foot.gravity": ("gravity", "m3*g*(hip_y + a1*sin(thigh_theta) + a4*sin(tibia_theta) "
                     "+ (a5 - x3)*sin(foot_theta))", ("foot.gravity",)),
    "tendon.gravity": ("gravity", "m4*g*(hip_y + a3*sin(thigh_theta) + a8/2*sin(tendon_theta))",
                       ("tendon.gravity",)),
}


def _geometry(values):
    return LinkageLegGeometry(values)
