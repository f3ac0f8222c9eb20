"""The Linkage Leg from Python: its phases, the full step, zeroed elements, the hip-torque replay.

A thin layer over the generic :class:`bondleg.runtime.Model` of the built-in
``linkage-leg`` (:func:`leg_models.linkage_leg.model_spec`): every phase and
every zeroed combination runs on one compiled kernel (the phase is a parameter
choice, zeroing an element of S = {m1, m2, m3, m4, mrobot, I3, I4} sets its
parameter to 0). What this adds is the leg's own view of a run: hip and knee
angles, the hip path relative to the start.

Events (compiled with the model)::

    liftoff    vertical ground force on the toe, -(e_ground_ky + e_ground_cy), falls through 0
    touchdown  toe height hip_y + (a1 + a5) sin(th1) + a4 sin(th1 + th2) falls through 0

Swing hip torque: the full model runs the closed-loop law
``tau = J_hip (kp (th_td - th1) - kd th1')``; a simplified model (some element
zeroed) replays the full model's recorded torque scaled by the ratio of hip
inertias ``J_hip,simplified / J_hip,full`` (open loop, the paper's rule), or,
with ``hip="closed"``, runs the law with its own ``J_hip``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from bondgraph.errors import ModelError
from leg_models import linkage_leg as LL
from leg_models.linkage_leg import LIFTOFF, TOUCHDOWN  # noqa: F401 - re-exported
from leg_models.parameters import LegParameters

from .runtime import grid, load_model

__all__ = [
    "LegRun",
    "StepRun",
    "leg_model",
    "leg_system",
    "compiled_leg",
    "parameter_set",
    "phase_inputs",
    "simulate_phase",
    "simulate_step",
    "swing_torque",
    "leg_events",
]


@functools.lru_cache(maxsize=1)
def leg_model():
    """The built-in ``linkage-leg`` :class:`~bondleg.runtime.Model` (one per process)."""
    return load_model("linkage-leg")


def leg_system():
    """The derived Linkage Leg (disk-cached)."""
    return leg_model().system()


def leg_events() -> list:
    """The Linkage Leg's events (lift-off and touchdown) as ``codegen.EventSpec``."""
    return leg_model().event_specs()


def compiled_leg():
    """The compiled Linkage Leg with its lift-off and touchdown events (disk-cached kernels)."""
    return leg_model().compiled()


_PSETS: dict = {}


def parameter_set(case):
    """The ParameterSet of a case number, a case name, a file path or a LegParameters."""
    if isinstance(case, LegParameters):
        hit = _PSETS.get(id(case))
        if hit is None or hit[0] is not case:
            if len(_PSETS) > 32:
                _PSETS.clear()
            hit = _PSETS[id(case)] = (case, LL.parameter_set(case))
        return hit[1]
    return leg_model().parameter_set(case)


def _check_zero(zero) -> tuple:
    zero = tuple(zero or ())
    bad = [z for z in zero if z not in LL.ELEMENTS]
    if bad:
        raise ModelError(
            f"`zero`: unknown element(s) {bad}; the elements that can be removed are "
            f"{', '.join(LL.ELEMENTS)}"
        )
    return zero


@dataclass(slots=True)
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
        Hip and knee angles (rad): ``th1`` the thigh from the body's x axis, ``th2``
        the tibia relative to the thigh.
    hip : ndarray, shape (n, 2)
        Hip O0 position relative to its position at the start of the run (m).
    status : int
        0 success, 1 ended by a terminal event (lift-off, touchdown), negative: failure.
    message : str
    t_end : float
        Where the run ended (the event time for a terminal event).
    y : ndarray or None
        Outputs (every bond's effort, flow, power, and the named ones) when asked for.
    params : dict
        The parameter values used.
    """

    phase: str
    case: str
    zero: tuple
    t: np.ndarray
    x: np.ndarray
    status: int
    message: str
    t_end: float
    y: np.ndarray | None = None
    output_names: tuple = ()
    param_vector: np.ndarray | None = None
    param_names: tuple = ()
    state_names: tuple = ()
    n_rhs: int = 0
    method: str = "dopri5"
    t_events: dict = field(default_factory=dict)
    x_events: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status >= 0

    @property
    def th1(self) -> np.ndarray:
        return self.x[:, _columns(self.state_names)[0]]

    @property
    def th2(self) -> np.ndarray:
        i1, i12, _ = _columns(self.state_names)
        return self.x[:, i12] - self.x[:, i1]

    @property
    def hip(self) -> np.ndarray:
        hip = self.x[:, _columns(self.state_names)[2]]
        return hip - hip[0] if len(hip) else hip

    @property
    def params(self) -> dict:
        return dict(zip(self.param_names, self.param_vector.tolist()))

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


@functools.lru_cache(maxsize=8)
def _columns(names: tuple) -> tuple:
    idx = {n: i for i, n in enumerate(names)}
    return idx["thigh_theta"], idx["tibia_theta"], [idx["hip_x"], idx["hip_y"]]


def _leg_run(run, zero=()) -> LegRun:
    names = tuple(run.values)
    return LegRun(
        phase=run.phase, case=run.parameter_set, zero=tuple(zero), t=run.t, x=run.x,
        status=run.status, message=run.message, t_end=run.t_end, y=run.y,
        output_names=run.output_names, param_vector=np.fromiter(run.values.values(), float),
        param_names=names, state_names=tuple(run.state_names), n_rhs=run.n_rhs,
        method=run.method, t_events=dict(run.t_events), x_events=dict(run.x_events))


def swing_torque(lp: LegParameters, t, x, state_names, j_hip: float | None = None) -> np.ndarray:
    """The closed-loop hip torque ``J_hip (kp (th_td - th1) - kd th1')`` along a trajectory."""
    idx = {n: i for i, n in enumerate(state_names)}
    J = lp.swing_j_hip if j_hip is None else j_hip
    th1 = x[:, idx["thigh_theta"]]
    w1 = x[:, idx["thigh_omega"]]
    return J * (lp.hip_kp * (lp.hip_th_td - th1) - lp.hip_kd * w1)


def full_swing_torque(case, rtol: float = 1e-10, atol: float = 1e-12):
    """The full leg's recorded swing hip torque ``(t, tau)`` on the 1 ms grid (cached)."""
    return LL.swing_torque_history(leg_model(), parameter_set(case), rtol, atol)


def phase_inputs(lp, phase: str, zero=(), hip: str = "replay", rtol: float = 1e-10,
                 atol: float = 1e-12, overrides: dict | None = None):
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
    m = leg_model()
    ps = parameter_set(lp)
    values = m.values(phase, ps, zero=zero, overrides=overrides)
    ph = m.spec.phase(phase)
    if ph.prepare is None:
        return values, None
    ctx = {"model": m, "phase": phase, "values": values, "zero": zero, "parameter_set": ps,
           "overrides": dict(overrides or {}), "rtol": rtol, "atol": atol, "options": {"hip": hip}}
    return ph.prepare(ctx)


def simulate_phase(case=3, phase: str = "stance", *, zero=(), overrides: dict | None = None,
                   t_end: float | None = None, dt: float = 1e-3, rtol: float = 1e-10,
                   atol: float = 1e-12, method: str = "dopri5", outputs: bool = False,
                   hip: str = "replay", x0=None) -> LegRun:
    """Simulate one phase of the Linkage Leg.

    Parameters
    ----------
    case : int, str, path or LegParameters
        1, 2, 3 (the shipped cases), a case name, or a parameter file.
    phase : {"stance", "swing"}
    zero : iterable of str
        Elements of S to remove (set to 0).
    overrides : dict, optional
        Parameter values to set (graph parameter names, e.g. ``{"c_ground": 0}``).
    t_end : float, optional
        Stance: the longest it may last (default the file's ``stance.t_max_s``; it ends at
        lift-off). Swing: its duration (default the file's ``swing.duration_s``).
    dt : float
        Output grid step (rows at ``t = k dt``).
    hip : {"replay", "closed"}
        Swing hip torque of a simplified model (see the module docstring).
    x0 : dict, optional
        Initial state values by state name, over the phase's own initial state.
    """
    m = leg_model()
    # a repeated call (same case, phase and settings) reuses its checked inputs: the case's
    # file is still checked for changes (parameter_set), nothing else is redone
    key = None
    if overrides is None and x0 is None and isinstance(case, (int, str, LegParameters)):
        ref = ("file", id(case)) if isinstance(case, LegParameters) else case
        key = (ref, phase, tuple(zero or ()), t_end, dt, rtol, atol, bool(outputs), hip)
        hit = _REPEAT.get(key)
        if hit is not None and hit[0] is parameter_set(case):
            return _run_prepared(m, hit[1], hit[2], method)
    if phase not in LL.PHASES:
        raise ModelError(f"`phase` must be one of {', '.join(LL.PHASES)}, got {phase!r}")
    zero = _check_zero(zero)
    ps = parameter_set(case)
    prep = m._prepare(phase, ps, zero=zero, overrides=overrides, x0=x0, t_end=t_end, dt=dt,
                      rtol=rtol, atol=atol, outputs="all" if outputs else False,
                      options={"hip": hip} if phase == "swing" else None)
    info = (phase, ps.name, zero, rtol, atol)
    if key is not None:
        if len(_REPEAT) > 64:
            _REPEAT.clear()
        _REPEAT[key] = (ps, prep, info)
    return _run_prepared(m, prep, info, method)


#: simulate_phase's checked inputs of a repeated call: key -> (parameter set, prepared, info)
_REPEAT: dict = {}


def _run_prepared(m, prep, info, method) -> "LegRun":
    phase, name, zero, rtol, atol = info
    cm = m.compiled()
    r, used = m._integrate(cm, prep["p"], prep["u"], prep["x0"], prep["t_eval"],
                           prep["events"], prep["outputs"], rtol, atol, method, 1_000_000, True)
    te, xe = r.t_events, r.x_events
    return LegRun(
        phase=phase, case=name, zero=zero, t=r.t, x=r.x, status=r.status,
        message=r.message, t_end=r.t_reached, y=r.y, output_names=r.output_names,
        param_vector=prep["p"].copy(), param_names=cm.param_names, state_names=cm.state_names,
        n_rhs=r.n_rhs, method=used,
        t_events={k: v for k, v in te.items() if len(v)} if te else {},
        x_events={k: v for k, v in xe.items() if len(v)} if xe else {})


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
    angle, and the stance parameters take over (the ``step`` phase sequence).
    """
    m = leg_model()
    run = m.simulate("step", parameter_set(case), dt=dt, rtol=rtol, atol=atol,
                     t_end=swing_t_max + 1.0, outputs="all" if outputs else False)
    if "touchdown" not in run.t_events:
        raise ModelError(f"the swing did not touch down within {swing_t_max} s ({run.message})")
    t_td = float(run.t_events["touchdown"][0])
    if t_td > swing_t_max:
        raise ModelError(f"the swing did not touch down within {swing_t_max} s (at {t_td:.4f} s)")
    parts = []
    for k, name in enumerate(run.segments):
        sel = run.segment == k
        part = replace(run, phase=name, t=run.t[sel], x=run.x[sel],
                       y=None if run.y is None else run.y[sel], segment=run.segment[sel])
        parts.append(part)
    swing = _leg_run(parts[0])
    stance = _leg_run(parts[1]) if len(parts) > 1 else None
    if stance is None:
        raise ModelError(f"the step stopped after the swing: {run.message}")
    # the stance's hip path continues the swing's (relative to the step's start)
    t_lo = float(run.t_events["liftoff"][0]) if "liftoff" in run.t_events else float("nan")
    return StepRun(swing=swing, stance=stance, t_touchdown=t_td, t_liftoff=t_lo)


def _grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    if not dt > 0:
        raise ModelError(f"`dt` must be positive, got {dt}")
    return grid(t0, t_end, dt)
