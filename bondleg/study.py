"""The paper's study end to end: step 1, step 2, reduced graphs, equivalent mechanisms, claims.

``run_study(StudyConfig(...))`` writes into ``out``:

- ``table4.csv``, ``table4.md``: the best subset per level, 3 cases x 2 phases (Table 4);
- ``ranking_<phase>_case<N>.csv``: the step-2 ranking (importance, stage) at the analysed levels;
- ``equivalents.md``: the double pendulum (swing) and the SLIP (stance) against the leg;
- ``claims.md``: the ten claims of REFERENCE.md section 7, holds / does not hold, with the
  number behind each and its sensitivity to the reconstructed parameters;
- ``study.json``: a machine-readable summary (schema in :data:`STUDY_SCHEMA`);
- figures ``fig4_step.png`` ... ``fig11_slip.png``, analogues of the paper's Figs. 4-11.

Every finished part is stored under ``out/.parts/`` (atomically, keyed by the
configuration), so an interrupted study resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bondgraph.errors import BondGraphError, ModelError
from leg_models import linkage_leg as LL
from leg_models.parameters import load_case

from . import leg

__all__ = ["StudyConfig", "run_study", "STUDY_SCHEMA", "validate_summary", "ANALYSED_LEVELS"]

STUDY_VERSION = 3
#: the levels step 2 analyses per phase (the paper's: swing 4 and 5, stance 6)
ANALYSED_LEVELS = {"swing": (4, 5), "stance": (6,)}
TEST_STATES = ("thigh_theta", "q_knee")  # th1 and th2 - th2_rest: same differences as (th1, th2)


@dataclass(frozen=True)
class StudyConfig:
    """What to study and how.

    Attributes
    ----------
    cases : tuple of int
    phases : tuple of str
    out : str
        Output directory.
    r : float
        Step-2 stage cut-off.
    stages : int
        Stages kept by the reduced graphs.
    dt : float
        The common time grid of step 1 (cost J on ``t = k dt``).
    rtol, atol : float
        Integrator tolerances of the sweep.
    signed : bool
        Step 2 on signed energies instead of absolute.
    analyse : {"all", "elements"}
        Step 2 on every bond, or only on the bonds of one-port elements (inertias,
        springs, dampers, sources).
    reduced : bool
        Build, compile and simulate the reduced graphs (case 3; a few seconds each).
    sensitivity : bool
        Re-check the step-1 and equivalence claims with perturbed reconstructed parameters.
    """

    cases: tuple = (1, 2, 3)
    phases: tuple = ("swing", "stance")
    out: str = "results"
    r: float = 1.5
    stages: int = 3
    dt: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-10
    signed: bool = False
    reduced: bool = True
    sensitivity: bool = True
    analyse: str = "all"

    def key(self) -> str:
        d = dataclasses.asdict(self)
        d.pop("out")
        d["version"] = STUDY_VERSION
        d["leg"] = leg.leg_system().content_hash()
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------ files
def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


class _Parts:
    """Finished parts of a study, stored atomically under ``out/.parts`` and reused on resume."""

    def __init__(self, out: Path, key: str):
        self.dir = out / ".parts"
        self.key = key
        self.reused: list[str] = []

    def get(self, name: str, fn):
        path = self.dir / f"{name}.json"
        if path.exists():
            try:
                data = json.loads(path.read_text())
                if data.get("key") == self.key:
                    self.reused.append(name)
                    return data["value"]
            except (json.JSONDecodeError, OSError):
                pass  # unreadable: compute again
        value = fn()
        _atomic_write(path, json.dumps({"key": self.key, "value": value}, default=_json_default))
        return json.loads(json.dumps(value, default=_json_default))


class _Progress:
    """A one-line progress bar on stderr (silent when not a terminal unless forced)."""

    def __init__(self, enabled: bool | None = None, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()

    def __call__(self, label: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        width = 24
        k = int(width * done / max(total, 1))
        el = time.perf_counter() - self.t0
        self.stream.write(f"\r[{'#' * k}{'.' * (width - k)}] {done:>4}/{total:<4} {label:<40} {el:6.1f} s")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()

    def note(self, text: str) -> None:
        if self.enabled:
            self.stream.write(f"{text}\n")
            self.stream.flush()


# ------------------------------------------------------------------------------ step 1
def _phase_setup(lp, phase: str, dt: float):
    """Base parameters, input table, initial state, grid and events of a phase's sweep."""
    cm = leg.compiled_leg()
    pv, _ = leg.phase_inputs(lp, phase)
    x0 = LL.initial_state(lp, phase, cm.state_names)
    if phase == "stance":
        # every subset on the same window: the full leg's stance, ground model holding the toe
        # (a subset that would lift off earlier is not cut short and scored on a shorter grid)
        t_lo = leg.simulate_phase(lp, "stance", dt=dt).t_end
        te = leg._grid(0.0, t_lo, dt)
        te = te[te <= t_lo + 1e-12]
        events = False
        u, adjust = None, None
    else:
        te = leg._grid(0.0, lp.swing_duration, dt)
        events = False
        t_tab, tau = leg.full_swing_torque(lp, 1e-10, 1e-12)
        u = (t_tab, tau[:, None])
        pv.update(kp=0.0, kd=0.0)  # every subset, the reference too, replays the torque
        j_full = lp.swing_j_hip
        col = cm.param_index["u_scale"]

        def adjust(subset, p):
            # open-loop replay scaled by the simplified leg's hip inertia
            p[col] = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, subset) / j_full

    return cm, pv, u, x0, te, events, adjust


def step1(lp, phase: str, cfg: StudyConfig, progress=None):
    """The element sweep of one phase and case (127 simulations, batched)."""
    from reduction import run_sweep

    cm, pv, u, x0, te, events, adjust = _phase_setup(lp, phase, cfg.dt)
    res = run_sweep(cm, pv, x0, te, LL.ELEMENT_PARAMS, test_states=TEST_STATES, unit="deg",
                    levels=range(0, len(LL.ELEMENTS)), events=events, u=u, rtol=cfg.rtol,
                    atol=cfg.atol, adjust=adjust, progress=progress)
    return res


def _sweep_summary(res, lp, phase, case) -> dict:
    rows = []
    for r in res.to_rows():
        rows.append({
            "phase": phase, "case": case, "level": int(r["level"]),
            "removed": None if r["removed"] is None else list(r["removed"]),
            "kept": None if r["kept"] is None else list(r["kept"]),
            "cost": _finite(r["cost"]) if r["cost"] is not None else None,
            "dt_end": _finite(r.get("dt_end")) if r.get("dt_end") is not None else None,
            "status": int(r["status"]) if r.get("status") is not None else None,
            "method": r.get("method"),
        })
    all_rows = []
    for i, sub in enumerate(res.subsets):
        all_rows.append({"removed": list(sub), "level": int(res.level[i]),
                         "cost": _finite(float(res.costs[i])), "status": int(res.status[i]),
                         "message": res.messages[i], "method": res.methods[i],
                         "dt_end": _finite(float(res.dt_end[i]))})
    best_traj = {}
    for lev in res.levels:
        i = res.best.get(lev)
        if i is None:
            continue
        k = int(np.sum(np.isfinite(res.trajectories[i, :, 0])))
        tr = res.trajectories[i, :k]
        best_traj[str(lev)] = {
            "t": res.t[:k].tolist(),
            "th1_deg": np.degrees(tr[:, 0]).tolist(),
            "th2_deg": np.degrees(tr[:, 1] + lp.knee_rest).tolist(),
        }
    grid = res.grid() if callable(res.grid) else res.grid
    return {"rows": rows, "all": all_rows, "grid": str(grid),
            "cost_unit": res.cost_unit, "cost_rule": res.cost_rule, "wall_time": float(res.wall_time),
            "n_simulations": int(res.n_simulations), "trajectories": best_traj,
            "excluded": [list(e) for e in res.excluded]}


# ------------------------------------------------------------------------------ step 2
def _removed_at(sweep: dict, level: int):
    for r in sweep["rows"]:
        if r["level"] == level:
            return r["removed"]
    return None


def step2(lp, phase: str, removed, cfg: StudyConfig) -> dict:
    """The energy ranking of every bond for the leg with `removed` zeroed."""
    from reduction import activity_index, power_matrix, rank_by_energy

    run = leg.simulate_phase(lp, phase, zero=tuple(removed), outputs=True, dt=cfg.dt,
                             rtol=cfg.rtol, atol=cfg.atol)
    if not run.success:
        return {"removed": list(removed), "status": run.status, "message": run.message}
    system = leg.leg_system()

    class _R:  # the shape power_matrix reads
        y = run.y
        output_names = run.output_names
        t = run.t

    if cfg.analyse not in ("all", "elements"):
        raise ModelError(f"`analyse` must be 'all' or 'elements', got {cfg.analyse!r}")
    bonds = None
    if cfg.analyse == "elements":
        bonds = [b["name"] for b in system.bonds if b["name"] in (b["tail"], b["head"])]
    t, P, names = power_matrix(_R, system, bonds=bonds)
    rk = rank_by_energy(t, P, names, r=cfg.r, signed=cfg.signed)
    act = activity_index(t, P, names)
    act_rank = {b: i + 1 for i, b in enumerate(act.order)}
    rows = []
    for j, b in enumerate(rk.order):
        rows.append({"bond": b, "importance": float(rk.sorted_importance[j]), "stage": int(rk.stage[b]),
                     "kept": rk.stage[b] <= cfg.stages, "activity_rank": act_rank.get(b),
                     "element": _bond_element(system, b)})
    meaningful = sum(1 for st in rk.stages() if max(rk.importance[rk.bonds.index(b)] for b in st) >= 0.01)
    return {"removed": list(removed), "status": run.status, "rows": rows, "n_stages": rk.n_stages,
            "meaningful_stages": meaningful,
            "singular_values": [float(s) for s in rk.singular_values[:6]],
            "kept": list(rk.kept(cfg.stages)), "reduced": list(rk.removed(cfg.stages)),
            "activity_kept": list(act.kept(0.99)) if hasattr(act, "kept") else []}


def _bond_element(system, bond: str) -> str:
    """The one-port element a bond is named after (``""`` for a junction-to-junction bond)."""
    for b in system.bonds:
        if b["name"] == bond and bond in (b["tail"], b["head"]):
            return bond
    return ""


# ------------------------------------------------------------------------------ reduced graphs
def reduced_graph(lp, phase: str, removed, ranking: dict, cfg: StudyConfig) -> dict:
    """Cut the bonds outside the kept stages, compile the reduced graph, compare with the leg."""
    import codegen
    from bondgraph import derive
    from reduction import reduce_graph

    # never cut: the test elements (hip and knee), the hip motor, the robot body's translation,
    # and one bond on each junction whose flow a body angle integrates (the J bonds)
    protected = {"thigh.J", "tibia.J", "foot.J", "tendon.J", "hip_motor", "robot.mx", "robot.my"}
    # The reduced bonds of the junction structure (joints, moment arms, rotations) are drawn grey
    # but kept: cutting a kinematic bond of the closed four-bar would change the mechanism's
    # constraints, not remove a negligible energy path. The one-port elements on reduced bonds
    # (inertias, weights, springs, dampers) are removed, each replaced by zero effort on its
    # 1-junction (no force), or zero flow on a 0-junction.
    g = LL.build()
    fg = g.freeze()
    names = {el.name: el for el in fg.elements}
    cut, zero = [], {}
    for b in ranking.get("reduced", []):
        if b in protected or b not in names or names[b].is_junction:
            continue
        i = fg.index(b)
        (bi, _), = fg.incidence[i]
        other = fg.elements[fg.other_end(bi, i)]
        cut.append(b)
        zero[b] = "effort" if other.kind == "1" else "flow"
    info = {"cut": len(cut), "cut_elements": cut, "kept": len(ranking.get("kept", [])),
            "grey_kinematic": len(ranking.get("reduced", [])) - len(cut),
            "protected": sorted(protected)}
    try:
        g2 = reduce_graph(g, cut, zero=zero, name=f"linkage-leg-{phase}-reduced")
        system = derive(g2)
        ev = [codegen.EventSpec("liftoff", leg.LIFTOFF, True, -1)] if "e_ground_ky" in system.outputs \
            and "e_ground_cy" in system.outputs else []
        cm = codegen.compile_model(system, events=ev)
    except BondGraphError as err:
        info.update(status="failed", message=f"{type(err).__name__}: {err}")
        return info
    full = leg.simulate_phase(lp, phase, zero=tuple(removed), dt=cfg.dt, rtol=cfg.rtol, atol=cfg.atol)
    pv, u = leg.phase_inputs(lp, phase, tuple(removed))
    pv = {k: v for k, v in pv.items() if k in cm.param_index}
    x_full = LL.initial_state(lp, phase, leg.compiled_leg().state_names)
    start = dict(zip(leg.compiled_leg().state_names, x_full))
    missing = [n for n in cm.state_names if n not in start]
    if missing or "thigh_theta" not in cm.param_index and "thigh_theta" not in cm.state_names:
        info.update(status="failed", message=f"the reduced graph has states {missing} the leg does not")
        return info
    x0 = [start[n] for n in cm.state_names]
    events = {"liftoff": {"terminal": True, "direction": -1}} if (phase == "stance" and ev) else False
    r = cm.simulate(x0, full.t, cm.params(**pv), u=u if cm.n_inputs else None, events=events,
                    rtol=cfg.rtol, atol=cfg.atol)
    info.update(states=list(cm.state_names), n_states=cm.n_states, status=int(r.status), message=r.message)
    if "thigh_theta" in cm.state_index and "tibia_theta" in cm.state_index:
        th1 = r.x[:, cm.state_index["thigh_theta"]]
        th2 = r.x[:, cm.state_index["tibia_theta"]] - th1
        n = min(len(th1), len(full.th1))
        info["max_diff_hip_deg"] = float(np.degrees(np.max(np.abs(th1[:n] - full.th1[:n]))))
        info["max_diff_knee_deg"] = float(np.degrees(np.max(np.abs(th2[:n] - full.th2[:n]))))
    if "hip_x" in cm.state_index:
        hx = r.x[:, [cm.state_index["hip_x"], cm.state_index["hip_y"]]]
        hx = hx - hx[0]
        n = min(len(hx), len(full.hip))
        info["max_diff_body_m"] = float(np.max(np.linalg.norm(hx[:n] - full.hip[:n], axis=1)))
    return info


# ------------------------------------------------------------------------------ equivalents
@__import__("functools").lru_cache(maxsize=1)
def _dp_model():
    import codegen
    from bondgraph import derive
    from leg_models.equivalents import floating_double_pendulum

    return codegen.compile_model(derive(floating_double_pendulum()))


@__import__("functools").lru_cache(maxsize=1)
def _slip_model():
    import codegen
    from bondgraph import derive
    from leg_models.slip import build_slip, liftoff_event

    return codegen.compile_model(derive(build_slip()), events=[codegen.EventSpec(**liftoff_event())])


def _pct(a, b):
    rng = float(np.max(b) - np.min(b))
    return float(100 * np.max(np.abs(a - b)) / rng) if rng > 0 else float("inf")


def double_pendulum_vs_leg(lp, level: int, removed, cfg: StudyConfig) -> dict:
    """The equivalent double pendulum against the leg with `removed` zeroed (swing, torque replayed).

    The pendulum is lumped from the elements the leg keeps
    (:func:`leg_models.equivalents.dp_params_from_kept`).
    """
    from leg_models.equivalents import dp_hip_inertia, dp_params_from_kept

    legrun = leg.simulate_phase(lp, "swing", zero=tuple(removed), dt=cfg.dt, rtol=cfg.rtol, atol=cfg.atol)
    cm = _dp_model()
    kept = [e for e in LL.ELEMENTS if e not in removed]
    pv = dp_params_from_kept(lp, kept)
    j_dp = dp_hip_inertia(pv, lp.swing_th1, lp.swing_th2)
    t_tab, tau = leg.full_swing_torque(lp, 1e-10, 1e-12)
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


def slip_vs_leg(lp, removed, cfg: StudyConfig) -> dict:
    """The SLIP (derived and fitted stiffness) against the leg at level 6 in stance."""
    from scipy.optimize import minimize_scalar

    from leg_models.slip import leg_stiffness

    legrun = leg.simulate_phase(lp, "stance", zero=tuple(removed), dt=cfg.dt, rtol=cfg.rtol, atol=cfg.atol)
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
           "k_knee_only": k_knee_only,
           "stiffness_rule": "derived: the knee spring through the leg geometry (k_knee/(dL/dth2)^2 at "
                             "touchdown) in series with the ground spring k_ground; knee_only: without "
                             "the ground spring; fitted: minimises the max body-position difference"}
    grid = np.geomspace(1000.0, 50000.0, 25)
    errs = [float(np.max(run(k)[3])) for k in grid]
    j = int(np.argmin(errs))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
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


# ------------------------------------------------------------------------------ claims
def _best(summary, phase, case, level):
    for r in summary["table4"]:
        if r["phase"] == phase and r["case"] == case and r["level"] == level:
            return r
    return None


def _rms(cost, n):
    return math.sqrt(cost / max(n, 1)) if cost is not None else None


def evaluate_claims(s: dict, cfg: StudyConfig) -> list:
    """The ten claims of REFERENCE.md section 7, each holds / does not hold, with its evidence."""
    S = set(LL.ELEMENTS)
    claims = []

    def add(cid, text, holds, evidence, sensitivity):
        claims.append({"id": cid, "claim": text, "holds": holds, "evidence": evidence,
                       "sensitivity": sensitivity})

    rows = [r for r in s["table4"] if r["removed"] is not None]
    sens = s.get("sensitivity", {})

    def sens_line(cid):
        vals = [f"{name}: {'holds' if v.get(str(cid)) else 'does not hold'}" for name, v in sens.items()
                if str(cid) in v]
        return "; ".join(vals) if vals else "not re-checked"

    # 1 mrobot never removed
    bad = [(r["phase"], r["case"], r["level"]) for r in rows if "mrobot" in r["removed"] and r["level"] < 7]
    add(1, "mrobot is never removed, in any case or phase", not bad,
        "mrobot removed at " + ", ".join(f"{p} case {c} level {l}" for p, c, l in bad) if bad
        else f"mrobot kept in all {len(rows)} best subsets (levels 0-6)", sens_line(1))
    cases = sorted({r["case"] for r in rows})
    if "swing" in cfg.phases:
        # 2 lower levels differ between cases, higher agree
        def sets(level):
            return {c: tuple(sorted((_best(s, "swing", c, level) or {}).get("removed") or ())) for c in cases}
        low_differ = [lv for lv in (1, 2, 3) if len(set(sets(lv).values())) > 1]
        high_agree = [lv for lv in (4, 5, 6) if len(set(sets(lv).values())) == 1]
        holds2 = len(cases) > 1 and bool(low_differ) and len(high_agree) == 3
        add(2, "Swing: lower levels differ between cases; higher levels agree across cases", holds2 if len(cases) > 1 else None,
            f"levels 1-3 differing between cases: {low_differ or 'none'}; levels 4-6 agreeing: {high_agree}"
            + ("" if len(cases) > 1 else " (one case only: not testable)"), sens_line(2))
        # 3 level 4 keeps {m1, m3}; level 5 keeps {m2}
        ok3, ev3 = True, []
        for c in cases:
            k4 = S - set((_best(s, "swing", c, 4) or {}).get("removed") or S)
            k5 = S - set((_best(s, "swing", c, 5) or {}).get("removed") or S)
            ok3 &= (k4 - {"mrobot"} == {"m1", "m3"}) and (k5 - {"mrobot"} == {"m2"})
            ev3.append(f"case {c}: level 4 keeps {sorted(k4)}, level 5 keeps {sorted(k5)}")
        add(3, "Swing: level 4 keeps {m1, m3}; level 5 keeps {m2}", ok3, "; ".join(ev3), sens_line(3))
        # 4 levels 5, 6 deviate clearly; 4 stays close
        ev4, ok4 = [], True
        for c in cases:
            n = len(s["step1"][f"swing_case{c}"]["trajectories"]["0"]["t"])
            rms = {lv: _rms((_best(s, "swing", c, lv) or {}).get("cost"), n) for lv in (4, 5, 6)}
            ok4 &= None not in rms.values() and rms[5] > 3 * rms[4] and rms[6] > 3 * rms[4]
            ev4.append(f"case {c}: RMS deviation (deg) level 4 {rms[4]:.3g}, 5 {rms[5]:.3g}, 6 {rms[6]:.3g}")
        add(4, "Swing: levels 5 and 6 deviate clearly from the original; level 4 stays close", ok4,
            "; ".join(ev4) + " (criterion: levels 5 and 6 over 3x the RMS deviation of level 4)", sens_line(4))
    if "stance" in cfg.phases:
        ev5, ok5 = [], True
        for c in cases:
            n = len(s["step1"][f"stance_case{c}"]["trajectories"]["0"]["t"])
            rms = {lv: _rms((_best(s, "stance", c, lv) or {}).get("cost"), n) for lv in range(1, 7)}
            worst = max(rms, key=lambda k: rms[k] or 0)
            small = all((rms[lv] or 0) < 2.0 for lv in range(1, 6))
            ok5 &= small and worst == 6
            ev5.append(f"case {c}: RMS (deg) " + ", ".join(f"L{k} {v:.3g}" for k, v in rms.items()))
        add(5, "Stance: nearly unchanged at every level; removing all leg elements deviates most", ok5,
            "; ".join(ev5) + " (criterion: levels 1-5 under 2 deg RMS, level 6 the largest)", sens_line(5))
    # 6 step 2 alone ranks all links as important
    ev6, ok6 = [], True
    for key, rk in s["step2"].items():
        if not key.endswith("_level0"):
            continue
        kept = set(rk.get("kept", []))
        links = {body: any(b.startswith(f"{body}.") and b.endswith((".mx", ".my", ".J")) for b in kept)
                 for body in ("thigh", "tibia", "foot", "tendon")}
        ok6 &= all(links.values())
        ev6.append(f"{key}: links with an inertia bond in the kept stages: "
                   f"{[b for b, v in links.items() if v]}")
    add(6, "Step 2 alone (without step 1) ranks all links as important", ok6 if ev6 else None,
        "; ".join(ev6) or "not run", "depends on the kept-stage count (here " + str(cfg.stages) + ")")
    # 7 level 4 -> DP with both links massive; level 5 -> massless first link
    ev7, ok7 = [], None
    dpk = s["equivalents"].get("double_pendulum", {})
    if dpk:
        ok7 = True
        for c in cases:
            a, b = dpk.get(f"case{c}_level4"), dpk.get(f"case{c}_level5")
            if not a or not b:
                continue
            ok7 &= a["structure"] == "both links massive" and b["structure"] == "massless first link"
            ev7.append(f"case {c}: level 4 keeps {', '.join(a['kept'])} -> {a['structure']}; level 5 keeps "
                       f"{', '.join(b['kept'])} -> {b['structure']}")
    add(7, "Swing level 4 reduces to a double pendulum with both links massive; level 5 to one with a massless first link",
        ok7, "; ".join(ev7) or "not run (needs swing)", "follows claim 3: it holds exactly when level 4 keeps m1 and m3")
    # 8 DP within 10 % / 5 %
    dp = s["equivalents"].get("double_pendulum", {})
    if dp:
        ours = {k: v for k, v in dp.items() if k.endswith("_level4") and "paper" not in k}
        paper = {k: v for k, v in dp.items() if k.endswith("paper_level4")}
        ok8 = all(v["hip_max_diff_pct"] <= 10 and v["knee_max_diff_pct"] <= 5 for v in ours.values())
        ev8 = "this study's level-4 leg: " + "; ".join(
            f"{k.split('_')[0]} (keeps {', '.join(v['kept'])}; {v['structure']}): hip {v['hip_max_diff_pct']:.3g} %, "
            f"knee {v['knee_max_diff_pct']:.3g} % of range" for k, v in ours.items())
        ev8 += ". The paper's level-4 leg ({m1, m3} kept): " + "; ".join(
            f"{k.split('_')[0]}: hip {v['hip_max_diff_pct']:.3g} %, knee {v['knee_max_diff_pct']:.3g} %"
            for k, v in paper.items())
        add(8, "The double pendulum is within 10 % (hip) and 5 % (knee) of the level-4 leg", ok8, ev8, sens_line(8))
    # 9 stance level 6 -> SLIP within 0.02 m
    sl = s["equivalents"].get("slip", {})
    r6 = s["step2"].get("stance_case3_level6")
    if sl:
        kept = set(r6.get("kept", [])) if r6 else set()
        has = {"body": any(b.startswith("robot.m") for b in kept), "knee spring": "knee_spring" in kept,
               "ground": any(b.startswith("ground_") for b in kept)}
        d = {k: v["derived"]["max_diff_m"] for k, v in sl.items()}
        f = {k: v["fitted"]["max_diff_m"] for k, v in sl.items()}
        ok9 = all(has.values()) and all(v <= 0.02 for v in d.values())
        add(9, "Stance level 6 leaves body mass, knee spring and ground model: a SLIP within 0.02 m", ok9,
            f"kept stages hold {', '.join(k for k, v in has.items() if v) or 'none of them'}; SLIP body position "
            f"max difference with the derived stiffness: " + ", ".join(f"{k} {v:.3g} m" for k, v in d.items())
            + "; with a fitted stiffness: " + ", ".join(f"{k} {v:.3g} m" for k, v in f.items()), sens_line(9))
    # 10 r = 1.5 gives two or three meaningful stages
    ms = {k: v.get("meaningful_stages") for k, v in s["step2"].items() if "rows" in v and not k.endswith("_level0")}
    ok10 = bool(ms) and all(v in (2, 3) for v in ms.values())
    add(10, "r = 1.5 yields two or three meaningful stages", ok10 if ms else None,
        "stages with importance >= 1 % of the top: " + ", ".join(f"{k} {v}" for k, v in ms.items()),
        "depends on which bonds are analysed (here every bond) and on the 1 % reading of 'meaningful'")
    return claims


# ------------------------------------------------------------------------------ sensitivity
SENSITIVITY_VARIANTS = {
    "masses +20%": lambda lp: dataclasses.replace(
        lp, **{k: 1.2 * getattr(lp, k) for k in ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4")}),
    "masses -20%": lambda lp: dataclasses.replace(
        lp, **{k: 0.8 * getattr(lp, k) for k in ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4")}),
    "x3 = 0.5 (m3 at O2)": lambda lp: dataclasses.replace(lp, x3=0.5),
    "mrobot 5 kg": lambda lp: dataclasses.replace(lp, mrobot=5.0),
}


def sensitivity(cfg: StudyConfig) -> dict:
    """Claims 1, 3, 4, 5, 8, 9 re-checked on case 3 with perturbed reconstructed parameters."""
    base = load_case(3)
    out = {}
    for name, fn in SENSITIVITY_VARIANTS.items():
        lp = fn(base)

        res = {}
        if "swing" in cfg.phases:
            sw = step1(lp, "swing", cfg)
            k4 = set(LL.ELEMENTS) - set(sw.best_subset(4) or ())
            k5 = set(LL.ELEMENTS) - set(sw.best_subset(5) or ())
            n = len(sw.t)
            c = {lv: sw.costs[sw.best[lv]] if sw.best.get(lv) is not None else math.inf for lv in (4, 5, 6)}
            res["3"] = k4 - {"mrobot"} == {"m1", "m3"} and k5 - {"mrobot"} == {"m2"}
            res["4"] = bool(c[5] > 9 * c[4] and c[6] > 9 * c[4])
            res["1"] = all("mrobot" not in (sw.best_subset(lv) or ()) for lv in range(7))
            dp = double_pendulum_vs_leg(lp, 4, sw.best_subset(4) or (), cfg)
            res["8"] = dp["hip_max_diff_pct"] <= 10 and dp["knee_max_diff_pct"] <= 5
            res["8_numbers"] = [dp["hip_max_diff_pct"], dp["knee_max_diff_pct"]]
            del n
        if "stance" in cfg.phases:
            st = step1(lp, "stance", cfg)
            n = max(len(st.t), 1)
            rms = {lv: math.sqrt(st.costs[st.best[lv]] / n) if st.best.get(lv) is not None else math.inf
                   for lv in range(1, 7)}
            res["5"] = all(rms[lv] < 2.0 for lv in range(1, 6)) and max(rms, key=rms.get) == 6
            res["1"] = res.get("1", True) and all("mrobot" not in (st.best_subset(lv) or ()) for lv in range(7))
            sl = slip_vs_leg(lp, st.best_subset(6) or (), cfg)
            res["9"] = sl["derived"]["max_diff_m"] <= 0.02
            res["9_numbers"] = [sl["derived"]["max_diff_m"], sl["fitted"]["max_diff_m"]]
        out[name] = res

    return out


# ------------------------------------------------------------------------------ figures
def _figures(s: dict, out: Path, cfg: StudyConfig) -> list:
    from . import plots

    made = []

    def save(fig, name):
        fig.savefig(out / name, dpi=110)
        made.append(name)

    step = leg.simulate_step(3)
    save(plots.step_figure(step, "Linkage Leg, case 3: one step (cf. Fig. 4)"), "fig4_step.png")
    from matplotlib.figure import Figure

    for phase, fig_name, num in (("swing", "fig5_swing_levels.png", 5), ("stance", "fig6_stance_levels.png", 6)):
        key = f"{phase}_case3"
        if key not in s["step1"]:
            continue
        tr = s["step1"][key]["trajectories"]
        fig = Figure(figsize=(11, 4))
        ax = fig.subplots(1, 2)
        for lv, d in sorted(tr.items(), key=lambda kv: int(kv[0])):
            lab = "no simplification" if lv == "0" else f"level {lv}"
            ax[0].plot(d["t"], d["th1_deg"], label=lab, lw=2 if lv == "0" else 1)
            ax[1].plot(d["t"], d["th2_deg"], label=lab, lw=2 if lv == "0" else 1)
        ax[0].set(xlabel="time (s)", ylabel="hip angle (deg)")
        ax[1].set(xlabel="time (s)", ylabel="knee angle (deg)")
        ax[0].legend(fontsize="small")
        for a in ax:
            a.grid(True, alpha=0.3)
        fig.suptitle(f"{phase}, case 3: best subset per simplification level (cf. Fig. {num})")
        fig.tight_layout()
        save(fig, fig_name)
    from .draw import draw_bond_graph

    for key, name, num in (("swing_case3_level5", "fig7_swing_level5_graph.png", 7),
                           ("swing_case3_level4", "fig8_swing_level4_graph.png", 8),
                           ("stance_case3_level6", "fig9_stance_level6_graph.png", 9)):
        rk = s["step2"].get(key)
        if not rk or "reduced" not in rk:
            continue
        fig = draw_bond_graph(LL.build(), grey=rk["reduced"], causality=False,
                              title=f"{key.replace('_', ' ')}: kept bonds black, reduced grey (cf. Fig. {num})")
        save(fig, name)
    dp = s["equivalents"].get("double_pendulum", {}).get("case3_level4")
    if dp:
        fig = Figure(figsize=(11, 4))
        ax = fig.subplots(1, 2)
        ax[0].plot(dp["t"], dp["leg_th1_deg"], label="simplification level 4")
        ax[0].plot(dp["t"], dp["dp_th1_deg"], "--", label="equivalent double pendulum")
        ax[1].plot(dp["t"], dp["leg_th2_deg"], label="simplification level 4")
        ax[1].plot(dp["t"], dp["dp_th2_deg"], "--", label="equivalent double pendulum")
        ax[0].set(xlabel="time (s)", ylabel="hip angle (deg)")
        ax[1].set(xlabel="time (s)", ylabel="knee angle (deg)")
        ax[0].legend(fontsize="small")
        fig.suptitle("swing, case 3: level-4 leg and its double pendulum (cf. Fig. 10)")
        fig.tight_layout()
        save(fig, "fig10_double_pendulum.png")
    sl = s["equivalents"].get("slip", {}).get("case3")
    if sl:
        fig = Figure(figsize=(11, 4))
        ax = fig.subplots(1, 2)
        tl = np.arange(len(sl["leg_x"])) * cfg.dt
        for i, (coord, lab) in enumerate((("x", "body position x (m)"), ("y", "body position y (m)"))):
            ax[i].plot(tl, sl[f"leg_{coord}"], label="simplification level 6")
            ax[i].plot(sl["derived"]["t"], sl["derived"][f"slip_{coord}"], "--",
                       label=f"SLIP, derived k = {sl['derived']['k']:.0f} N/m")
            ax[i].plot(sl["fitted"]["t"], sl["fitted"][f"slip_{coord}"], ":",
                       label=f"SLIP, fitted k = {sl['fitted']['k']:.0f} N/m")
            ax[i].set(xlabel="time (s)", ylabel=lab)
            ax[i].grid(True, alpha=0.3)
        ax[0].legend(fontsize="small")
        fig.suptitle("stance, case 3: level-6 leg and the SLIP (cf. Fig. 11)")
        fig.tight_layout()
        save(fig, "fig11_slip.png")
    return made


# ------------------------------------------------------------------------------ reports
def _table4_md(rows) -> str:
    out = ["# Table 4: element simplification results", "",
           "Best subset per level (removed elements of S = {m1, m2, m3, m4, mrobot, I3, I4}); cost J in "
           "deg^2 on the common 1 ms grid (see study.json for the exact rule).", ""]
    for phase in ("swing", "stance"):
        pr = [r for r in rows if r["phase"] == phase]
        if not pr:
            continue
        cases = sorted({r["case"] for r in pr})
        out += [f"## {phase}", "", "| level | " + " | ".join(f"case {c}: removed (J)" for c in cases) + " |",
                "|---|" + "---|" * len(cases)]
        for lv in sorted({r["level"] for r in pr}):
            cells = []
            for c in cases:
                r = next((x for x in pr if x["case"] == c and x["level"] == lv), None)
                if r is None or r["removed"] is None:
                    cells.append("(all failed)")
                else:
                    cost = "0" if not r["cost"] else f"{r['cost']:.3g}"
                    cells.append(f"{', '.join(r['removed']) or '(none)'} ({cost})")
            out.append(f"| {lv} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _claims_md(claims) -> str:
    out = ["# The paper's claims, reproduced", "",
           "Each claim of REFERENCE.md section 7 with the number behind it. The Linkage Leg's geometry, "
           "masses, initial states and joint laws are a RECONSTRUCTION (the paper lost Tables 1-4); "
           "they were not tuned to make any claim pass.", ""]
    for c in claims:
        verdict = {True: "holds", False: "does not hold", None: "not tested"}[c["holds"]]
        out += [f"## {c['id']}. {c['claim']}", "", f"**{verdict}.** {c['evidence']}", "",
                f"Sensitivity: {c['sensitivity']}", ""]
    return "\n".join(out)


def _equivalents_md(eq) -> str:
    out = ["# Equivalent mechanisms", ""]
    for k, v in eq.get("double_pendulum", {}).items():
        out += [f"## Double pendulum vs the leg, {k.replace('_', ' ')} (swing)", "",
                f"- removed: {', '.join(v['removed'])}",
                f"- hip max difference: {v['hip_max_diff_pct']:.3g} % of the leg's range ({v['hip_max_diff_deg']:.3g} deg)",
                f"- knee max difference: {v['knee_max_diff_pct']:.3g} % of the leg's range ({v['knee_max_diff_deg']:.3g} deg)",
                f"- touchdown angles (hip, knee), leg: {v['touchdown_leg_deg'][0]:.2f}, {v['touchdown_leg_deg'][1]:.2f} deg; "
                f"double pendulum: {v['touchdown_dp_deg'][0]:.2f}, {v['touchdown_dp_deg'][1]:.2f} deg", ""]
    for k, v in eq.get("slip", {}).items():
        out += [f"## SLIP vs the leg at level 6, {k} (stance)", "",
                f"- rest length L0 = {v['L0']:.4f} m (hip to toe at touchdown), mass {v['mass']} kg",
                f"- stiffness rule: {v['stiffness_rule']}",
                *[f"- {lab} k = {v[lab]['k']:.1f} N/m: body position max difference {v[lab]['max_diff_m']:.4f} m, "
                  f"SLIP lift-off {v[lab]['slip_liftoff_s'] if v[lab]['slip_liftoff_s'] is None else round(v[lab]['slip_liftoff_s'], 4)} s"
                  for lab in ("derived", "knee_only", "fitted")],
                f"- leg lift-off {v['leg_liftoff_s']:.4f} s", ""]
    return "\n".join(out)


def _reduced_md(red) -> str:
    if not red:
        return ""
    out = ["", "# Reduced graphs (step 2, case 3)", "",
           "One-port elements on reduced bonds removed (zero effort on their 1-junction); reduced bonds "
           "of the junction structure drawn grey but kept (cutting a kinematic bond of the closed "
           "four-bar changes its constraints). Compared with the leg at the same level.", ""]
    for k, v in red.items():
        if v.get("status") == "failed":
            out.append(f"- {k}: failed: {v.get('message')}")
            continue
        out.append(f"- {k}: removed {v['cut']} elements ({', '.join(v.get('cut_elements', []))}); "
                   f"{v.get('grey_kinematic', 0)} kinematic bonds grey; {v.get('n_states')} states; "
                   f"max difference hip {v.get('max_diff_hip_deg', float('nan')):.3g} deg, knee "
                   f"{v.get('max_diff_knee_deg', float('nan')):.3g} deg, body {v.get('max_diff_body_m', float('nan')):.3g} m")
    return "\n".join(out) + "\n"


STUDY_SCHEMA = {
    "type": "object",
    "required": ["table4", "rankings", "equivalents", "claims", "timings"],
    "properties": {
        "table4": {"type": "array", "items": {"type": "object",
                   "required": ["phase", "case", "level", "removed", "cost"]}},
        "rankings": {"type": "object"},
        "equivalents": {"type": "object"},
        "claims": {"type": "array", "items": {"type": "object", "required": ["id", "holds", "evidence"]}},
        "timings": {"type": "object", "required": ["step1_s", "step2_s", "total_s"]},
    },
}


def validate_summary(data: dict) -> None:
    """Check `data` against :data:`STUDY_SCHEMA` (required keys and types); raise ModelError."""
    def check(obj, schema, where):
        t = schema.get("type")
        types = {"object": dict, "array": list}
        if t in types and not isinstance(obj, types[t]):
            raise ModelError(f"study.json: `{where}` must be an {t}")
        for k in schema.get("required", []):
            if k not in obj:
                raise ModelError(f"study.json: `{where}` lacks the field `{k}`")
        for k, sub in schema.get("properties", {}).items():
            if k in obj:
                check(obj[k], sub, f"{where}.{k}")
        if "items" in schema:
            for i, item in enumerate(obj):
                check(item, schema["items"], f"{where}[{i}]")

    check(data, STUDY_SCHEMA, "$")


# ------------------------------------------------------------------------------ the study
def run_study(cfg: StudyConfig, progress: _Progress | None = None) -> dict:
    """Run the whole study (see the module docstring); returns the ``study.json`` summary."""
    for c in cfg.cases:
        if c not in (1, 2, 3):
            raise ModelError(f"`--cases`: {c} is not a case; the cases are 1, 2, 3")
    for ph in cfg.phases:
        if ph not in LL.PHASES:
            raise ModelError(f"`--phases`: {ph!r} is not a phase; use swing, stance")
    prog = progress or _Progress(False)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t_total = time.perf_counter()
    timings = {}
    t0 = time.perf_counter()
    cm = leg.compiled_leg()
    # load (or JIT-compile) the batch integrators before timing the sweep: step1_s is the
    # wall time of the simulations themselves
    lp3 = load_case(3)
    x_w = LL.initial_state(lp3, "stance", cm.state_names)[None, :]
    p_w = cm.params(**leg.phase_inputs(lp3, "stance")[0])[None, :]
    for meth in ("dopri5", "rosenbrock23"):
        cm.simulate_batch(x_w, np.array([0.0, 1e-3]), p_w, events=False, method=meth)
    timings["compile_s"] = time.perf_counter() - t0
    parts = _Parts(out, cfg.key())
    summary: dict = {"config": dataclasses.asdict(cfg), "step1": {}, "step2": {}, "equivalents": {},
                     "reduced": {}}
    # step 1
    step1_wall = 0.0
    n_sims = 0
    for phase in cfg.phases:
        for case in cfg.cases:
            lp = load_case(case)
            label = f"step 1: {phase}, case {case}"

            def compute(lp=lp, phase=phase, case=case, label=label):
                res = step1(lp, phase, cfg, progress=lambda d, n: prog(label, d, n))
                return _sweep_summary(res, lp, phase, case)

            part = parts.get(f"step1_{phase}_case{case}", compute)
            summary["step1"][f"{phase}_case{case}"] = part
            step1_wall += part["wall_time"]
            n_sims += part["n_simulations"]
    summary["table4"] = [r for k in summary["step1"] for r in summary["step1"][k]["rows"]]
    timings["step1_s"] = step1_wall
    timings["step1_simulations"] = n_sims
    # step 2
    t0 = time.perf_counter()
    jobs = [(ph, c, lv) for ph in cfg.phases for c in cfg.cases for lv in (0,) + ANALYSED_LEVELS[ph]]
    for k, (phase, case, level) in enumerate(jobs):
        prog("step 2: energy rankings", k, len(jobs))
        removed = _removed_at(summary["step1"][f"{phase}_case{case}"], level) or []
        summary["step2"][f"{phase}_case{case}_level{level}"] = parts.get(
            f"step2_{phase}_case{case}_level{level}",
            lambda case=case, phase=phase, removed=removed: step2(load_case(case), phase, removed, cfg))
    prog("step 2: energy rankings", len(jobs), len(jobs))
    timings["step2_s"] = time.perf_counter() - t0
    summary["rankings"] = {k: {"removed": v.get("removed"), "n_stages": v.get("n_stages"),
                               "meaningful_stages": v.get("meaningful_stages"),
                               "kept": v.get("kept"), "rows": v.get("rows")}
                           for k, v in summary["step2"].items()}
    # reduced graphs (case 3, analysed levels)
    t0 = time.perf_counter()
    if cfg.reduced and 3 in cfg.cases:
        for phase in cfg.phases:
            for level in ANALYSED_LEVELS[phase]:
                key = f"{phase}_case3_level{level}"
                prog.note(f"reduced graph: {key}")
                rk = summary["step2"][key]
                summary["reduced"][key] = parts.get(
                    f"reduced_{key}",
                    lambda phase=phase, rk=rk: reduced_graph(load_case(3), phase, rk["removed"], rk, cfg))
    timings["reduced_s"] = time.perf_counter() - t0
    # equivalent mechanisms
    t0 = time.perf_counter()
    eq = {"double_pendulum": {}, "slip": {}}
    for case in cfg.cases:
        lp = load_case(case)
        if "swing" in cfg.phases:
            for level in (4, 5):
                removed = _removed_at(summary["step1"][f"swing_case{case}"], level) or []
                eq["double_pendulum"][f"case{case}_level{level}"] = parts.get(
                    f"dp_case{case}_level{level}",
                    lambda lp=lp, level=level, removed=removed: double_pendulum_vs_leg(lp, level, removed, cfg))
            # the paper's level-4 leg ({m1, m3} kept), whatever this reproduction's step 1 found
            eq["double_pendulum"][f"case{case}_paper_level4"] = parts.get(
                f"dp_case{case}_paper_level4",
                lambda lp=lp: double_pendulum_vs_leg(lp, 4, ("m2", "m4", "I3", "I4"), cfg))
        if "stance" in cfg.phases:
            removed = _removed_at(summary["step1"][f"stance_case{case}"], 6) or []
            eq["slip"][f"case{case}"] = parts.get(
                f"slip_case{case}", lambda lp=lp, removed=removed: slip_vs_leg(lp, removed, cfg))
    summary["equivalents"] = eq
    timings["equivalents_s"] = time.perf_counter() - t0
    # sensitivity
    t0 = time.perf_counter()
    if cfg.sensitivity:
        prog.note("sensitivity: step 1 and equivalents with perturbed parameters (case 3)")
        summary["sensitivity"] = parts.get("sensitivity", lambda: sensitivity(cfg))
    timings["sensitivity_s"] = time.perf_counter() - t0
    summary["claims"] = evaluate_claims(summary, cfg)
    # reports and figures
    t0 = time.perf_counter()
    figs = _figures(summary, out, cfg)
    timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_total
    summary["timings"] = timings
    summary["figures"] = figs
    summary["resumed_parts"] = parts.reused
    _write_reports(summary, out, cfg)
    return summary


def _write_reports(s: dict, out: Path, cfg: StudyConfig) -> None:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["phase", "case", "level", "removed", "kept", "cost_deg2", "dt_end_s", "status"])
    for r in s["table4"]:
        w.writerow([r["phase"], r["case"], r["level"], " ".join(r["removed"] or []),
                    " ".join(r["kept"] or []), "" if r["cost"] is None else f"{r['cost']:.10g}",
                    "" if r["dt_end"] is None else f"{r['dt_end']:.6g}", r["status"]])
    _atomic_write(out / "table4.csv", buf.getvalue())
    _atomic_write(out / "table4.md", _table4_md(s["table4"]))
    for phase in cfg.phases:
        for case in cfg.cases:
            buf = io.StringIO()
            w = csv.writer(buf)
            w.writerow(["level", "removed", "rank", "bond", "importance", "stage", "kept", "activity_rank"])
            for level in (0,) + ANALYSED_LEVELS[phase]:
                rk = s["step2"].get(f"{phase}_case{case}_level{level}", {})
                for j, row in enumerate(rk.get("rows", [])):
                    w.writerow([level, " ".join(rk["removed"]), j + 1, row["bond"], f"{row['importance']:.6g}",
                                row["stage"], int(row["kept"]), row["activity_rank"]])
            _atomic_write(out / f"ranking_{phase}_case{case}.csv", buf.getvalue())
    _atomic_write(out / "equivalents.md", _equivalents_md(s["equivalents"]) + _reduced_md(s.get("reduced", {})))
    _atomic_write(out / "claims.md", _claims_md(s["claims"]))
    slim = json.loads(json.dumps({k: v for k, v in s.items() if k not in ("step1", "step2")},
                                 default=_json_default))
    slim["step1"] = {k: {kk: vv for kk, vv in v.items() if kk not in ("all", "trajectories")}
                     for k, v in s["step1"].items()}
    for eqk in ("double_pendulum", "slip"):
        for v in slim["equivalents"].get(eqk, {}).values():
            for key in [k for k in v if k in ("t", "leg_th1_deg", "leg_th2_deg", "dp_th1_deg", "dp_th2_deg",
                                               "leg_x", "leg_y")]:
                v.pop(key)
            for sub in ("derived", "knee_only", "fitted"):
                if sub in v:
                    for key in ("t", "slip_x", "slip_y"):
                        v[sub].pop(key, None)
    validate_summary(json.loads(json.dumps(slim, default=_json_default)))
    _atomic_write(out / "study.json", json.dumps(slim, indent=1, default=_json_default))
