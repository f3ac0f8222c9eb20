"""Step 1: the element sweep of one phase and case (127 subsets of S, batched, never recompiled).

For every subset c of S = {m1, m2, m3, m4, mrobot, I3, I4} (levels 0-6), the
parameters of its elements are set to 0 in the compiled leg's parameter
vector, the phase is simulated from the same initial state, and scored::

    J(c) = sum_k (th1_c(t_k) - th1_0(t_k))^2 + (th2_c(t_k) - th2_0(t_k))^2   in deg^2

on the common grid ``t_k = k dt``. Stance: every subset on the full leg's stance
window (the ground model holding the toe), so no subset is scored on a shorter
grid because it lifted off earlier. Swing: every subset, the reference too,
replays the full leg's recorded hip torque, scaled by its own hip inertia.
"""

from __future__ import annotations

import numpy as np

from leg_models import linkage_leg as LL

from .setup import TEST_STATES, finite

__all__ = ["phase_setup", "run", "summary"]


def phase_setup(case, phase: str, dt: float):
    """Base parameters, input table, initial state, grid, events and the subset hook of a sweep."""
    from bondleg import leg
    from bondleg.runtime import grid

    cm = leg.compiled_leg()
    lp = case.lp
    pv, _ = leg.phase_inputs(case.pset, phase)
    x0 = LL.initial_state(lp, phase, cm.state_names)
    if phase == "stance":
        t_lo = leg.simulate_phase(case.pset, "stance", dt=dt).t_end
        te = grid(0.0, t_lo, dt)
        te = te[te <= t_lo + 1e-12]
        return cm, pv, None, x0, te, False, None
    te = grid(0.0, lp.swing_duration, dt)
    t_tab, tau = leg.full_swing_torque(case.pset, 1e-10, 1e-12)
    pv.update(kp=0.0, kd=0.0)  # every subset, the reference too, replays the torque
    j_full = lp.swing_j_hip
    col = cm.param_index["u_scale"]

    def adjust(subset, p):
        # open-loop replay scaled by the simplified leg's hip inertia
        p[col] = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, subset) / j_full

    return cm, pv, (t_tab, tau[:, None]), x0, te, False, adjust


def run(case, phase: str, cfg, progress=None):
    """The sweep (a :class:`reduction.SweepResult`)."""
    from reduction import run_sweep

    cm, pv, u, x0, te, events, adjust = phase_setup(case, phase, cfg.dt)
    return run_sweep(cm, pv, x0, te, LL.ELEMENT_PARAMS, test_states=TEST_STATES, unit="deg",
                     levels=range(0, len(LL.ELEMENTS)), events=events, u=u, rtol=cfg.rtol,
                     atol=cfg.atol, adjust=adjust, progress=progress)


def summary(res, case, phase: str) -> dict:
    """The JSON part of a sweep: Table 4 rows, every subset, the best trajectories."""
    rows = []
    for r in res.to_rows():
        rows.append({
            "phase": phase, "case": case.label, "level": int(r["level"]),
            "removed": None if r["removed"] is None else list(r["removed"]),
            "kept": None if r["kept"] is None else list(r["kept"]),
            "cost": finite(r["cost"]) if r["cost"] is not None else None,
            "dt_end": finite(r.get("dt_end")) if r.get("dt_end") is not None else None,
            "status": int(r["status"]) if r.get("status") is not None else None,
            "method": r.get("method"),
        })
    every = []
    for i, sub in enumerate(res.subsets):
        every.append({"removed": list(sub), "level": int(res.level[i]),
                      "cost": finite(float(res.costs[i])), "status": int(res.status[i]),
                      "message": res.messages[i], "method": res.methods[i],
                      "dt_end": finite(float(res.dt_end[i]))})
    best_traj = {}
    for lev in res.levels:
        i = res.best.get(lev)
        if i is None:
            continue
        k = int(np.sum(np.isfinite(res.trajectories[i, :, 0])))
        tr = res.trajectories[i, :k]
        best_traj[str(lev)] = {
            "removed": list(res.subsets[i]),
            "t": res.t[:k].tolist(),
            "th1_deg": np.degrees(tr[:, 0]).tolist(),
            "th2_deg": np.degrees(tr[:, 1] + case.lp.knee_rest).tolist(),
        }
    grid_text = res.grid() if callable(res.grid) else res.grid
    return {"rows": rows, "all": every, "grid": str(grid_text),
            "cost_unit": res.cost_unit, "cost_rule": res.cost_rule,
            "wall_time": float(res.wall_time), "n_simulations": int(res.n_simulations),
            "trajectories": best_traj, "excluded": [list(e) for e in res.excluded]}


def valid(part) -> bool:
    """Whether a stored step-1 part has the shape :func:`summary` writes."""
    return (isinstance(part, dict) and isinstance(part["rows"], list) and part["rows"]
            and isinstance(part["all"], list) and "0" in part["trajectories"]
            and isinstance(part["n_simulations"], int))


def removed_at(part: dict, level: int):
    """The best subset removed at `level` (None if every subset of the level failed)."""
    for r in part["rows"]:
        if r["level"] == level:
            return r["removed"]
    return None
