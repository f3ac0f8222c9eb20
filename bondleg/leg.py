"""Simulating the Linkage Leg: phases, the full step, zeroed elements, the hip-torque replay.

One compiled kernel serves every phase and every zeroed combination: the phase
is a parameter choice (:func:`leg_models.linkage_leg.param_values`) and zeroing
an element of S = {m1, m2, m3, m4, mrobot, I3, I4} sets its parameter to 0.

Events (compiled with the model)::

    liftoff    vertical ground force on the toe, -(e_ground_ky + e_ground_cy), falls through 0
    touchdown  toe height hip_y + (a1 + a5) sin(th1) + a4 sin(th1 + th2) falls through 0

Swing hip torque: the full model runs the closed-loop law
``tau = J_hip (kp (th_td - th1) - kd th1')``; a simplified model (some element
zeroed) replays the full model's recorded torque scaled by the ratio of hip
inertias ``J_hip,simplified / J_hip,full`` (open loop, REFERENCE.md section 3),
or, with ``hip="closed"``, runs the law with its own ``J_hip``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from bondgraph.errors import ModelError
from leg_models import linkage_leg as LL
from leg_models.parameters import LegParameters, load_case

__all__ = [
    "LegRun",
    "StepRun",
    "leg_system",
    "compiled_leg",
    "phase_inputs",
    "simulate_phase",
    "simulate_step",
    "swing_torque",
    "leg_events",
    "STANCE_T_MAX",
]

STANCE_T_MAX = 1.0  # a stance that has not lifted off by then is reported as such

LIFTOFF = "-(e_ground_ky + e_ground_cy)"
TOUCHDOWN = "hip_y + (a1 + a5)*sin(thigh_theta) + a4*sin(tibia_theta)"


@functools.lru_cache(maxsize=1)
def leg_system():
    """The derived Linkage Leg (cached in this process)."""
    from bondgraph import derive

    return derive(LL.build())


def leg_events() -> list:
    """The Linkage Leg's events: lift-off and touchdown, terminal, falling through 0."""
    import codegen

    return [
        codegen.EventSpec("liftoff", LIFTOFF, terminal=True, direction=-1),
        codegen.EventSpec("touchdown", TOUCHDOWN, terminal=True, direction=-1),
    ]


@functools.lru_cache(maxsize=1)
def compiled_leg():
    """The compiled Linkage Leg with its lift-off and touchdown events (disk-cached kernels)."""
    import codegen

    return codegen.compile_model(leg_system(), events=leg_events())


def _lp(case) -> LegParameters:
    return case if isinstance(case, LegParameters) else load_case(case)


def _check_zero(zero) -> tuple:
    zero = tuple(zero or ())
    bad = [z for z in zero if z not in LL.ELEMENTS]
    if bad:
        raise ModelError(
            f"`zero`: unknown element(s) {bad}; the elements that can be removed are "
            f"{', '.join(LL.ELEMENTS)}"
        )
    return zero


@dataclass(frozen=True)
class LegRun:
    """One phase of the Linkage Leg.

    Attributes
    ----------
    phase : str
    case : str
        The parameter set's name.
    zero : tuple of str
        Elements of S set to 0.
    t : ndarray, shape (n,)
    x : ndarray, shape (n, n_states)
    th1, th2 : ndarray, shape (n,)
        Hip and knee angles (rad), REFERENCE.md section 2.
    hip : ndarray, shape (n, 2)
        Hip O0 position relative to its position at the start of the run (m).
    status : int
        0 success, 1 ended by a terminal event (lift-off, touchdown), negative: failure.
    message : str
    t_end : float
        Where the run ended (the event time for a terminal event).
    y : ndarray or None
        Outputs (every bond's effort, flow, power) when asked for.
    params : dict
        The parameter values used.
    """

    phase: str
    case: str
    zero: tuple
    t: np.ndarray
    x: np.ndarray
    th1: np.ndarray
    th2: np.ndarray
    hip: np.ndarray
    status: int
    message: str
    t_end: float
    y: np.ndarray | None = None
    output_names: tuple = ()
    params: dict = field(default_factory=dict)
    state_names: tuple = ()
    n_rhs: int = 0
    method: str = "dopri5"
    t_events: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status >= 0

    def output(self, name: str) -> np.ndarray:
        if self.y is None:
            raise ModelError("this run has no outputs: simulate with outputs=True")
        try:
            return self.y[:, self.output_names.index(name)]
        except ValueError:
            raise ModelError(f"no output {name!r}; outputs are e_/f_/P_<bond>") from None

    def __repr__(self) -> str:
        return (f"LegRun({self.phase}, {self.case}, zero={list(self.zero)}, n={len(self.t)}, "
                f"t_end={self.t_end:.6g}, status={self.status}: {self.message})")


def swing_torque(lp: LegParameters, t, x, state_names, j_hip: float | None = None) -> np.ndarray:
    """The closed-loop hip torque ``J_hip (kp (th_td - th1) - kd th1')`` along a trajectory."""
    idx = {n: i for i, n in enumerate(state_names)}
    J = lp.swing_j_hip if j_hip is None else j_hip
    th1 = x[:, idx["thigh_theta"]]
    w1 = x[:, idx["thigh_omega"]]
    return J * (lp.hip_kp * (lp.hip_th_td - th1) - lp.hip_kd * w1)


@functools.lru_cache(maxsize=8)
def _full_swing_torque(case_key, rtol, atol):
    lp = _lp(case_key)
    run = simulate_phase(lp, "swing", dt=1e-3, rtol=rtol, atol=atol, hip="closed")
    return run.t.copy(), swing_torque(lp, run.t, run.x, run.state_names)


def phase_inputs(lp: LegParameters, phase: str, zero=(), hip: str = "replay",
                 rtol: float = 1e-10, atol: float = 1e-12, overrides: dict | None = None):
    """Parameter values and the input table of a phase with `zero` removed.

    Returns
    -------
    params : dict
    u : tuple (times, values) or None
        The hip-torque replay table (swing of a simplified model), else None.
    """
    zero = _check_zero(zero)
    if hip not in ("replay", "closed"):
        raise ModelError(f"`hip` must be 'replay' or 'closed', got {hip!r}")
    j_full = lp.swing_j_hip
    j_simple = LL.hip_inertia(lp, lp.swing_th1, lp.swing_th2, zero)
    pv = LL.param_values(lp, phase, j_hip=j_simple if hip == "closed" else j_full)
    for z in zero:
        for pn in LL.ELEMENT_PARAMS[z]:
            pv[pn] = 0.0
    for k, v in (overrides or {}).items():
        if k not in pv:
            raise ModelError(f"`set`: unknown parameter {k!r}; parameters are {', '.join(pv)}")
        pv[k] = float(v)
    u = None
    if phase == "swing" and zero and hip == "replay":
        t_tab, tau = _full_swing_torque(lp, rtol, atol)
        pv.update(kp=0.0, kd=0.0, u_scale=j_simple / j_full)
        u = (t_tab, tau[:, None])
    return pv, u


def _grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    if not dt > 0:
        raise ModelError(f"`dt` must be positive, got {dt}")
    n = int(np.floor((t_end - t0) / dt + 1e-9))
    te = t0 + dt * np.arange(n + 1)
    if te[-1] < t_end - 1e-12:
        te = np.append(te, t_end)
    return te


def simulate_phase(case=3, phase: str = "stance", *, zero=(), overrides: dict | None = None,
                   t_end: float | None = None, dt: float = 1e-3, rtol: float = 1e-10,
                   atol: float = 1e-12, method: str = "dopri5", outputs: bool = False,
                   hip: str = "replay", x0=None) -> LegRun:
    """Simulate one phase of the Linkage Leg.

    Parameters
    ----------
    case : int, str, path or LegParameters
        1, 2, 3 (the shipped cases) or a parameter file.
    phase : {"stance", "swing"}
    zero : iterable of str
        Elements of S to remove (set to 0).
    overrides : dict, optional
        Parameter values to set (graph parameter names, e.g. ``{"c_ground": 0}``).
    t_end : float, optional
        Stance: the longest it may last (default 1 s; it ends at lift-off).
        Swing: its duration (default from the parameter file, 0.63 s).
    dt : float
        Output grid step (rows at ``t = k dt``).
    hip : {"replay", "closed"}
        Swing hip torque of a simplified model (see the module docstring).
    """
    if phase not in LL.PHASES:
        raise ModelError(f"`phase` must be one of {', '.join(LL.PHASES)}, got {phase!r}")
    lp = _lp(case)
    zero = _check_zero(zero)
    cm = compiled_leg()
    pv, u = phase_inputs(lp, phase, zero, hip=hip, overrides=overrides)
    p = cm.params(**pv)
    if x0 is None:
        x0 = LL.initial_state(lp, phase, cm.state_names)
    if phase == "stance":
        t_stop = STANCE_T_MAX if t_end is None else float(t_end)
        events = {"liftoff": {"terminal": True, "direction": -1}}
    else:
        t_stop = lp.swing_duration if t_end is None else float(t_end)
        events = False
    te = _grid(0.0, t_stop, dt)
    r = cm.simulate(x0, te, p, u=u, events=events, outputs=outputs, rtol=rtol, atol=atol,
                    method=method)
    if not r.success and method == "dopri5":
        r2 = cm.simulate(x0, te, p, u=u, events=events, outputs=outputs, rtol=rtol, atol=atol,
                         method="rosenbrock23")
        if r2.success:
            r, method = r2, "rosenbrock23"
    return _leg_run(r, lp, phase, zero, pv, method)


def _leg_run(r, lp, phase, zero, pv, method) -> LegRun:
    names = r.state_names
    th1, th2 = LL.hip_knee(r.x, names)
    idx = {n: i for i, n in enumerate(names)}
    hip = r.x[:, [idx["hip_x"], idx["hip_y"]]]
    if len(hip):
        hip = hip - hip[0]
    return LegRun(
        phase=phase, case=lp.name, zero=tuple(zero), t=r.t, x=r.x, th1=th1, th2=th2, hip=hip,
        status=r.status, message=r.message, t_end=r.t_reached, y=r.y,
        output_names=r.output_names, params=pv, state_names=names, n_rhs=r.n_rhs, method=method,
        t_events={k: v for k, v in r.t_events.items() if len(v)},
    )


@dataclass(frozen=True)
class StepRun:
    """A full step: swing, touchdown, stance, lift-off (the paper's Fig. 4)."""

    swing: LegRun
    stance: LegRun
    t_touchdown: float
    t_liftoff: float

    @property
    def t(self):
        return np.concatenate([self.swing.t, self.stance.t])

    @property
    def th1(self):
        return np.concatenate([self.swing.th1, self.stance.th1])

    @property
    def th2(self):
        return np.concatenate([self.swing.th2, self.stance.th2])

    @property
    def hip(self):
        i = self.stance.state_names.index("hip_x")
        start = self.swing.x[0, [i, i + 1]]
        return np.concatenate([self.swing.x[:, [i, i + 1]], self.stance.x[:, [i, i + 1]]]) - start

    @property
    def in_stance(self):
        return np.concatenate([np.zeros(len(self.swing.t), bool), np.ones(len(self.stance.t), bool)])

    @property
    def success(self) -> bool:
        return self.swing.success and self.stance.success

    def __repr__(self) -> str:
        return (f"StepRun(touchdown at {self.t_touchdown:.4f} s, lift-off at {self.t_liftoff:.4f} s, "
                f"swing: {self.swing.message}; stance: {self.stance.message})")


def simulate_step(case=3, *, dt: float = 1e-3, rtol: float = 1e-10, atol: float = 1e-12,
                  swing_t_max: float = 1.5, outputs: bool = False) -> StepRun:
    """Swing from just after lift-off until the toe touches the ground, then stance until lift-off.

    The swing runs the closed-loop hip law; at touchdown the ground model is
    anchored at the toe, the knee spring's rest angle is the touchdown knee
    angle, and the stance parameters take over.
    """
    lp = _lp(case)
    cm = compiled_leg()
    names = cm.state_names
    idx = {n: i for i, n in enumerate(names)}
    pv_sw, _ = phase_inputs(lp, "swing")
    x0 = LL.initial_state(lp, "swing", names)
    te = _grid(0.0, swing_t_max, dt)
    r1 = cm.simulate(x0, te, cm.params(**pv_sw), events={"touchdown": {"terminal": True, "direction": -1}},
                     outputs=outputs, rtol=rtol, atol=atol)
    swing = _leg_run(r1, lp, "swing", (), pv_sw, "dopri5")
    if r1.status != 1 or not len(r1.t_events.get("touchdown", ())):
        raise ModelError(f"the swing did not touch down within {swing_t_max} s ({r1.message})")
    t_td = float(r1.t_events["touchdown"][0])
    x_td = np.array(r1.x_events["touchdown"][0], float)
    x_td[idx["q_knee"]] = 0.0
    x_td[idx["q_ground_x"]] = 0.0
    x_td[idx["q_ground_y"]] = 0.0
    pv_st, _ = phase_inputs(lp, "stance")
    grid = _grid(0.0, t_td + STANCE_T_MAX, dt)
    te2 = np.concatenate([[t_td], grid[grid > t_td + 1e-12]])
    r2 = cm.simulate(x_td, te2, cm.params(**pv_st),
                     events={"liftoff": {"terminal": True, "direction": -1}},
                     outputs=outputs, rtol=rtol, atol=atol)
    stance_full = _leg_run(r2, lp, "stance", (), pv_st, "dopri5")
    keep = slice(1, None)  # drop the touchdown row: rows stay on the grid t = k dt
    stance = LegRun(**{**stance_full.__dict__, "t": stance_full.t[keep], "x": stance_full.x[keep],
                       "th1": stance_full.th1[keep], "th2": stance_full.th2[keep],
                       "hip": stance_full.hip[keep],
                       "y": None if stance_full.y is None else stance_full.y[keep]})
    t_lo = float(r2.t_events["liftoff"][0]) if len(r2.t_events.get("liftoff", ())) else float("nan")
    return StepRun(swing=swing, stance=stance, t_touchdown=t_td, t_liftoff=t_lo)
