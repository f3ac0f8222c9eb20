"""The project side of the Linkage Leg tests, in one place.

Every call into :mod:`bondleg.leg` and :mod:`bondleg.study` made by the leg and sweep tests goes
through the few functions marked "bondleg" below, so a change of their signatures is adapted
here.  The rest uses the stable APIs (``leg_models.linkage_leg.build/param_values/initial_state``,
``bondgraph.derive``, ``codegen.compile_model``, ``reduction.run_sweep``) and converts between
the reference's minimal coordinates ``q = (x, y, th1, th2)`` and the bond graph's states.

The bond graph's generalised speeds ``(thigh_omega, tibia_omega, robot_vx, robot_vy)`` are
``T qd`` with the constant matrix :data:`T`, so its equations are ``M_bg = T^-T M T^-1`` and
``F_bg = T^-T F`` in the reference's ``M qdd = F``.
"""

from __future__ import annotations

import functools

import numpy as np

from leg_models import linkage_leg as LL
from tests.reference import leg_mechanics as ref

#: (thigh_omega, tibia_omega, robot_vx, robot_vy) = T (dx, dy, dth1, dth2)
T = np.array([[0, 0, 1, 0], [0, 0, 1, 1], [1, 0, 0, 0], [0, 1, 0, 0]], float)
Ti = np.linalg.inv(T)
#: the study's candidate elements S
ELEMENTS = ("m1", "m2", "m3", "m4", "mrobot", "I3", "I4")
#: the study's test quantities: th1 and th2 - th2_rest
TEST_STATES = ("thigh_theta", "q_knee")


# ----------------------------------------------------------------------------- bondleg
def leg_system():
    """bondleg: the derived Linkage Leg (one graph for every phase)."""
    from bondleg import leg

    return leg.leg_system()


def compiled_leg():
    """bondleg: the compiled Linkage Leg with its ``liftoff`` and ``touchdown`` events."""
    from bondleg import leg

    return leg.compiled_leg()


def simulate_phase(case, phase, **kw):
    """bondleg: ``leg.simulate_phase`` (a LegRun: t, x, th1, th2, status, t_end, ...)."""
    from bondleg import leg

    return leg.simulate_phase(case, phase, **kw)


def simulate_step(case, **kw):
    """bondleg: ``leg.simulate_step`` (a StepRun: swing, stance, t_touchdown, t_liftoff)."""
    from bondleg import leg

    return leg.simulate_step(case, **kw)


def replay_table(lp):
    """bondleg: the full leg's recorded swing torque ``(t, tau[:, None])`` the replay plays back."""
    from bondleg import leg

    _, u = leg.phase_inputs(lp, "swing", ("m2",), hip="replay")
    return u


def study_step1(lp, phase, rtol, atol):
    """bondleg: the study's step 1 (``bondleg.study.step1``) of one case and phase."""
    from bondleg.study import StudyConfig, step1
    from bondleg.study.setup import Case

    case = Case(lp.name, lp.name, lp, LL.parameter_set(lp))
    return step1.run(case, phase, StudyConfig(rtol=rtol, atol=atol))


# ----------------------------------------------------------------------------- stable APIs
def params(lp, phase, zero=(), *, hip="closed", overrides=None):
    """Graph parameter values (dict) of a phase with the elements `zero` removed.

    ``hip="closed"``: the swing law with the zeroed leg's own ``J_hip``; ``"replay"``:
    ``kp = kd = 0`` and ``u_scale = J_hip(zeroed) / J_hip(full)``, for the recorded torque.
    """
    j_full = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2)
    j_zero = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, zero)
    pv = LL.param_values(lp, phase, j_hip=j_zero)
    for z in zero:
        for name in LL.ELEMENT_PARAMS[z]:
            pv[name] = 0.0
    if phase == "swing" and hip == "replay":
        pv.update(kp=0.0, kd=0.0, u_scale=j_zero / j_full)
    pv.update(overrides or {})
    return pv


def initial_state(lp, phase, names):
    return LL.initial_state(lp, phase, names)


@functools.lru_cache(maxsize=None)
def rebuilt(zero: tuple):
    """The leg compiled from ``LL.build(without=zero)`` (no events)."""
    import codegen
    from bondgraph import derive

    return codegen.compile_model(derive(LL.build(without=zero)))


def grid(t_end, dt=1e-3):
    """``t = k dt`` up to `t_end`, and `t_end` itself (the project's output grid)."""
    n = int(np.floor(t_end / dt + 1e-9))
    te = dt * np.arange(n + 1)
    return np.append(te, t_end) if te[-1] < t_end - 1e-12 else te


def sweep(lp, phase, *, rtol, atol, levels=range(0, 7), dt=1e-3):
    """Step 1 through ``reduction.run_sweep`` with the study's set-up.

    Stance: every subset on the full leg's stance window (up to its lift-off), no events.
    Swing: every subset, the reference too, replays the full leg's recorded torque with
    ``kp = kd = 0`` and ``u_scale = J_hip(subset) / J_hip(full)``.
    """
    from reduction import run_sweep

    cm = compiled_leg()
    x0 = initial_state(lp, phase, cm.state_names)
    adjust, u = None, None
    if phase == "stance":
        t_lo = simulate_phase(lp, "stance", dt=dt).t_end
        te = grid(t_lo, dt)
        base = params(lp, "stance")
    else:
        te = grid(lp.swing_duration, dt)
        base = params(lp, "swing", hip="replay")
        u = replay_table(lp)
        col = cm.param_index["u_scale"]
        j_full = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2)

        def adjust(subset, p):
            p[col] = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, subset) / j_full

    return run_sweep(cm, base, x0, te, {e: (e,) for e in ELEMENTS}, test_states=TEST_STATES,
                     unit="deg", levels=levels, events=False, u=u, rtol=rtol, atol=atol,
                     adjust=adjust)


# ----------------------------------------------------------------------------- coordinates
def to_state(q, qd, p_ref, names) -> np.ndarray:
    """Bond-graph state (in `names` order) from reference coordinates and parameters."""
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    d = dict(zip(ref.PARAM_NAMES, p_ref, strict=True))
    toe = ref.toe_position(q, p_ref)
    x, y, th1, th2 = q.T
    dx, dy, d1, d2 = qd.T
    v = dict(thigh_omega=d1, tibia_omega=d1 + d2, robot_vx=dx, robot_vy=dy,
             q_knee=th2 - d["th2_rest"], q_ground_x=toe[:, 0] - d["toe_x"],
             q_ground_y=toe[:, 1] - d["toe_y"], thigh_theta=th1, tibia_theta=th1 + th2,
             foot_theta=th1, tendon_theta=th1 + th2, hip_x=x, hip_y=y)
    out = np.stack([v[n] for n in names], axis=-1)
    return out[0] if out.shape[0] == 1 else out


def from_state(x, names) -> tuple[np.ndarray, np.ndarray]:
    """Reference ``(q, qd)`` from bond-graph states (shape (..., n_states))."""
    i = {n: k for k, n in enumerate(names)}
    x = np.asarray(x)
    th1 = x[..., i["thigh_theta"]]
    th2 = x[..., i["tibia_theta"]] - th1
    q = np.stack([x[..., i["hip_x"]], x[..., i["hip_y"]], th1, th2], axis=-1)
    w1 = x[..., i["thigh_omega"]]
    qd = np.stack([x[..., i["robot_vx"]], x[..., i["robot_vy"]], w1,
                   x[..., i["tibia_omega"]] - w1], axis=-1)
    return q, qd


def ref_params(case, phase, zero=(), *, hip="closed"):
    """The reference's parameter vector matching :func:`params` (same ``J_hip`` rule)."""
    return ref.param_vector(case, phase, zero=zero, hip=hip)


def graph_params(cm, p_ref, phase):
    """The compiled leg's parameter vector with the reference's values (names shared)."""
    d = dict(zip(ref.PARAM_NAMES, p_ref, strict=True))
    vals = {n: d[n] for n in cm.param_names if n in d}
    if phase == "stance":
        vals.update(J_hip=0.0, kp=0.0, kd=0.0)
    else:
        vals.update(k_knee=0.0, k_ground=0.0, c_ground=0.0)
    return cm.params(**vals)
