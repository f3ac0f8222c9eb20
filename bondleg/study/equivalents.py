"""The simple mechanisms that remain, compared with the simplified leg.

Swing: a double pendulum hanging from the free robot body, lumped from the elements
the level keeps (:func:`leg_models.equivalents.dp_params_from_kept`) and driven by
the replayed hip torque; compared in hip and knee angle (max difference in percent of
the leg's range) and at touchdown.

Stance: a SLIP (point mass at the body, massless spring to the toe anchor, rest
length the hip-to-toe distance at touchdown) with three stiffnesses: the knee
spring through the leg geometry in series with the ground spring (derived), the
knee spring alone, and a fit; compared in body position (max difference in m).
"""

from __future__ import annotations

import functools
import math

import numpy as np

import codegen
from leg_models import linkage_leg as LL

__all__ = ["double_pendulum_vs_leg", "slip_vs_leg"]


@functools.lru_cache(maxsize=1)
def _dp_model():
    from bondgraph import derive
    from leg_models.equivalents import floating_double_pendulum

    return codegen.compile_model(derive(floating_double_pendulum()))


@functools.lru_cache(maxsize=1)
def _slip_model():
    from bondgraph import derive
    from leg_models.slip import build_slip, liftoff_event

    return codegen.compile_model(derive(build_slip()), events=[codegen.EventSpec(**liftoff_event())])


def _pct(a, b):
    """Max difference of `a` from `b` in percent of the range of `b`."""
    rng = float(np.max(b) - np.min(b))
    return float(100 * np.max(np.abs(a - b)) / rng) if rng > 0 else float("inf")


def double_pendulum_vs_leg(case, level: int, removed, cfg) -> dict:
    """The equivalent double pendulum against the leg with `removed` zeroed (swing, torque replayed).

    The pendulum is lumped from the elements the leg keeps
    (:func:`leg_models.equivalents.dp_params_from_kept`).
    """
    from bondleg import leg
    from leg_models.equivalents import dp_hip_inertia, dp_params_from_kept

    lp = case.lp
    legrun = leg.simulate_phase(case.pset, "swing", zero=tuple(removed), dt=cfg.dt, rtol=cfg.rtol,
                                atol=cfg.atol)
    cm = _dp_model()
    kept = [e for e in LL.ELEMENTS if e not in removed]
    pv = dp_params_from_kept(lp, kept)
    j_dp = dp_hip_inertia(pv, lp.swing_th1, lp.swing_th2)
    t_tab, tau = leg.full_swing_torque(case.pset, 1e-10, 1e-12)
    pv.update(kp=0.0, kd=0.0, u_scale=j_dp / lp.swing_j_hip)
    th1, th2 = lp.swing_th1, lp.swing_th2
    (vx, vy) = lp.swing_body_velocity
    start = dict(link1_omega=lp.swing_dth1, link2_omega=lp.swing_dth1 + lp.swing_dth2, robot_vx=vx,
                 robot_vy=vy, link1_theta=th1, link2_theta=th1 + th2, hip_x=0.0, hip_y=0.0)
    r = cm.simulate([start[n] for n in cm.state_names], legrun.t, cm.params(**pv), u=(t_tab, tau[:, None]),
                    rtol=cfg.rtol, atol=cfg.atol)
    d1 = r.x[:, cm.state_index["link1_theta"]]
    d2 = r.x[:, cm.state_index["link2_theta"]] - d1
    n = min(len(d1), len(legrun.th1))
    return {
        "level": level, "removed": list(removed), "kept": kept, "params": pv,
        "structure": ("both links massive" if pv["m1"] > 0 and pv["m2"] > 0 else
                      "massless first link" if pv["m2"] > 0 else "massless second link"),
        "left_out": ["m4"] if "m4" in kept else [],
        "hip_max_diff_pct": _pct(d1[:n], legrun.th1[:n]), "knee_max_diff_pct": _pct(d2[:n], legrun.th2[:n]),
        "hip_max_diff_deg": float(np.degrees(np.max(np.abs(d1[:n] - legrun.th1[:n])))),
        "knee_max_diff_deg": float(np.degrees(np.max(np.abs(d2[:n] - legrun.th2[:n])))),
        "touchdown_leg_deg": [float(np.degrees(legrun.th1[n - 1])), float(np.degrees(legrun.th2[n - 1]))],
        "touchdown_dp_deg": [float(np.degrees(d1[n - 1])), float(np.degrees(d2[n - 1]))],
        "t": legrun.t[:n].tolist(), "leg_th1_deg": np.degrees(legrun.th1[:n]).tolist(),
        "leg_th2_deg": np.degrees(legrun.th2[:n]).tolist(), "dp_th1_deg": np.degrees(d1[:n]).tolist(),
        "dp_th2_deg": np.degrees(d2[:n]).tolist(), "status": int(r.status),
    }


def slip_vs_leg(case, removed, cfg) -> dict:
    """The SLIP (derived and fitted stiffness) against the leg at level 6 in stance."""
    from scipy.optimize import minimize_scalar

    from bondleg import leg
    from leg_models.slip import leg_stiffness

    lp = case.lp
    legrun = leg.simulate_phase(case.pset, "stance", zero=tuple(removed), dt=cfg.dt,
                                rtol=cfg.rtol, atol=cfg.atol)
    cm = _slip_model()
    x_leg0 = LL.initial_state(lp, "stance", leg.compiled_leg().state_names)
    idx = leg.compiled_leg().state_index
    hx, hy = x_leg0[idx["hip_x"]], x_leg0[idx["hip_y"]]
    L0 = math.hypot(hx, hy)
    k_derived = float(leg_stiffness(lp.k_knee, lp.stance_th2, lp.a1 + lp.a5, lp.a4))
    vx, vy = lp.stance_body_velocity
    start = {"body_vx": vx, "body_vy": vy, "q_spring": 0.0, "x": hx, "y": hy}
    x0 = [start[n] for n in cm.state_names]
    te = legrun.t

    def run(k):
        p = cm.params(m=lp.mrobot, k=k, L0=L0, g=lp.g, xt=0.0, yt=0.0)
        r = cm.simulate(x0, te, p, events={"liftoff": {"terminal": True, "direction": 1}},
                        rtol=cfg.rtol, atol=cfg.atol)
        ix, iy = cm.state_index["x"], cm.state_index["y"]
        xy = r.x[:, [ix, iy]]
        n = len(xy)
        if n < len(te) and r.status == 1 and len(r.x_events.get("liftoff", ())):
            # after its lift-off the SLIP flies: continue it ballistically over the leg's window
            xe = r.x_events["liftoff"][0]
            t_lo = float(r.t_events["liftoff"][0])
            dt_ = te[n:] - t_lo
            fx = xe[ix] + xe[cm.state_index["body_vx"]] * dt_
            fy = xe[iy] + xe[cm.state_index["body_vy"]] * dt_ - 0.5 * lp.g * dt_ ** 2
            xy = np.vstack([xy, np.column_stack([fx, fy])])
        xy = xy - np.array([hx, hy])
        n = min(len(xy), len(legrun.hip))
        err = np.linalg.norm(xy[:n] - legrun.hip[:n], axis=1)
        return r, xy, n, err

    k_knee_only = k_derived
    k_series = 1.0 / (1.0 / k_knee_only + 1.0 / lp.k_ground)
    out = {"removed": list(removed), "L0": L0, "mass": lp.mrobot, "leg_liftoff_s": legrun.t_end,
           "body_start_m": [float(hx), float(hy)],  # hip at touchdown; the toe anchor is (0, 0)
           "k_knee_only": k_knee_only,
           "stiffness_rule": "derived: the knee spring through the leg geometry (k_knee/(dL/dth2)^2 at "
                             "touchdown) in series with the ground spring k_ground; knee_only: without "
                             "the ground spring; fitted: minimises the max body-position difference"}
    ks = np.geomspace(1000.0, 50000.0, 25)
    errs = [float(np.max(run(k)[3])) for k in ks]
    j = int(np.argmin(errs))
    lo, hi = ks[max(j - 1, 0)], ks[min(j + 1, len(ks) - 1)]
    fit = minimize_scalar(lambda kk: float(np.max(run(kk)[3])), bounds=(lo, hi), method="bounded",
                          options={"xatol": 0.5})
    for label, k in (("derived", k_series), ("knee_only", k_knee_only), ("fitted", float(fit.x))):
        r, xy, n, err = run(k)
        t_lo = float(r.t_events["liftoff"][0]) if len(r.t_events.get("liftoff", ())) else None
        out[label] = {"k": k, "max_diff_m": float(np.max(err)), "slip_liftoff_s": t_lo,
                      "t": te[:n].tolist(), "slip_x": xy[:n, 0].tolist(), "slip_y": xy[:n, 1].tolist()}
    out["leg_x"] = legrun.hip[:, 0].tolist()
    out["leg_y"] = legrun.hip[:, 1].tolist()
    return out


def valid_dp(part) -> bool:
    return isinstance(part, dict) and "hip_max_diff_pct" in part and "kept" in part


def valid_slip(part) -> bool:
    return isinstance(part, dict) and all(k in part for k in ("derived", "fitted", "knee_only"))
