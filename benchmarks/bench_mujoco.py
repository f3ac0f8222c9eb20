"""``python -m benchmarks.bench_mujoco``: the Linkage Leg swing against MuJoCo at matched accuracy.

The peer a roboticist would pick instead of bondleg is MuJoCo. This benchmark builds the
same leg in MuJoCo (MJCF generated here from the same parameter values), checks that it is
the same mechanism, and times both at the same accuracy. It needs the optional ``bench``
extra (``pip install -e '.[bench]'``) and skips with a message without it.

The problem: the swing phase of case 3, 0.63 s, knee free, no ground contact, the hip law
``tau = J_hip (kp (th_td - th1) - kd dth1/dt)`` on the thigh (reaction on the robot body,
whose pitch is held fixed), gravity ``-g`` along y.

The MuJoCo model (:func:`leg_mjcf`), planar in x-y, set up as MuJoCo's experts would:

* ``robot``: a point mass ``mrobot`` on two slide joints (x, y), no rotation;
* ``thigh`` hinged at the hip O0 (``hip`` = th1), ``tibia`` at the knee O1
  (``knee`` = th2), ``foot`` at the ankle O2, ``tendon`` at O4 on the thigh; masses at
  the same centres, inertias ``I1..I4`` about z;
* the parallelogram closed by a ``connect`` equality at O5, stiffened to rigid:
  ``solref = (2 dt, 1)`` and ``solimp = 0.9999`` (MuJoCo's defaults leave a compliant
  loop; the benchmark measures the error floor they leave);
* the hip law as an actuator with affine bias, ``force = b0 + b1 qpos + b2 qvel`` with
  ``b0 = J kp th_td``, ``b1 = -J kp``, ``b2 = -J kd``, so that RK4 evaluates it at every stage;
* RK4; contact, islands and the other unused pipeline stages disabled;
  ``mujoco.rollout`` (C loop, recorded states) for single runs and batches.

bondleg: ``leg.compiled_leg().simulate`` with the phase's parameters
(``leg.phase_inputs``) and initial state, output on the study's 1 ms grid, ``atol = rtol``
(the states are O(1) in SI units); batches through ``simulate_batch`` (numba threads).

Accuracy is the largest hip or knee angle error over the swing (rad) against the
project's independent reference (``tests/reference/leg_mechanics.py``, Kane's equations in
minimal coordinates with scipy DOP853 at rtol 1e-12), at MuJoCo's steps and at bondleg's
1 ms output grid. Steps:

1. **Same mechanism**: MuJoCo at a small step must converge to the reference (below
   1e-5 rad); otherwise the benchmark stops and reports no speed ratio.
2. For each target (1e-3, 1e-5 rad): MuJoCo's largest step ``dt = 0.63 s / n`` (smallest
   ``n``) and bondleg's loosest ``rtol`` (on ``10^(-k/8)``) that meet it, each also met at
   the next two finer settings.
3. Timings, best of ``--rounds`` rounds (bondleg and MuJoCo interleaved): single runs, and
   batches of 256 swings from a 16 x 16 grid of initial hip and knee angles on
   ``--threads`` threads. The batch settings meet the target on the grid's corners and
   the nominal state.

The speed-up is MuJoCo's time over bondleg's (above 1: bondleg is faster); MuJoCo's single
run is the faster of ``rollout`` and a Python loop of ``mj_step``. Also reported, as
context: MuJoCo constrained to deliver bondleg's 1 ms output grid (its step must divide
1 ms); bondleg reporting only at MuJoCo's steps (the same output points); the errors of
the timed batches at the grid's corners; ``leg.simulate_phase``; the load average.

Writes ``results/bench_mujoco.json`` (or ``--out``; ``--update-committed`` also the
committed ``benchmarks/mujoco_results.json``) and prints a table.
"""

from __future__ import annotations

import os

if __name__ == "__main__":
    # numba's thread count is fixed when numba is first imported
    import sys as _sys

    _n = "2"
    for _i, _a in enumerate(_sys.argv):
        if _a == "--threads" and _i + 1 < len(_sys.argv):
            _n = _sys.argv[_i + 1]
        elif _a.startswith("--threads="):
            _n = _a.split("=", 1)[1]
    os.environ["NUMBA_NUM_THREADS"] = _n
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent

#: accuracy targets (max hip/knee angle error over the swing, rad)
TARGETS = (1e-3, 1e-5)
#: the model must converge below this at the validation step, or no ratio is reported
SAME_MODEL_RAD = 1e-5
#: MuJoCo's validation steps (n over the 0.63 s swing)
VALIDATION_STEPS = (630, 2520, 20160)
#: the study's output grid step (s)
GRID_DT = 1e-3
#: batch size and the grid of initial angles (deg) the batch spans
BATCH = 256
TH1_RANGE_DEG = (-80.0, -70.0)
TH2_RANGE_DEG = (-106.0, -98.0)
#: physical parameters the MJCF uses (checked finite; masses and inertias > 0)
MJCF_PARAMS = ("a1", "a3", "a4", "a5", "a6", "a8", "x3", "m1", "m2", "m3", "m4", "mrobot",
               "I1", "I2", "I3", "I4", "g", "J_hip", "kp", "kd", "th_td")
#: disabled pipeline stages: none of them acts in the swing model
_DISABLED = ("contact", "island", "filterparent", "midphase", "sensor", "limit", "frictionloss",
             "spring", "damper", "clampctrl", "autoreset")


def _num(v: float) -> str:
    """A float as MJCF text (repr of a checked finite float: never user text)."""
    return repr(float(v))


def _check_values(values: dict) -> None:
    from bondgraph.errors import ModelError

    missing = [k for k in MJCF_PARAMS if k not in values]
    if missing:
        raise ModelError(f"leg_mjcf: parameter(s) {', '.join(f'`{k}`' for k in missing)} "
                         "missing; pass the swing values of `bondleg.leg.phase_inputs`")
    for k in MJCF_PARAMS:
        try:
            v = float(values[k])
        except (TypeError, ValueError):
            raise ModelError(f"leg_mjcf: parameter `{k}` = {values[k]!r} is not a number") from None
        if not math.isfinite(v):
            raise ModelError(f"leg_mjcf: parameter `{k}` = {v} is not finite")
        if k[0] in "mI" and not v > 0:
            raise ModelError(f"leg_mjcf: parameter `{k}` = {v:g} must be > 0: MuJoCo needs a "
                             "positive mass and inertia on every moving body")


def leg_mjcf(values: dict, dt: float, *, rigid_loop: bool = True) -> str:
    """MJCF text of the Linkage Leg in swing (see the module docstring).

    Parameters
    ----------
    values : dict
        Graph parameter values of the swing phase (``bondleg.leg.phase_inputs``).
    dt : float
        MuJoCo's time step (s).
    rigid_loop : bool
        Stiffen the ``connect`` equality at O5 (``solref = (2 dt, 1)``, ``solimp =
        0.9999``); False keeps MuJoCo's defaults, a compliant loop.

    Returns
    -------
    str

    Notes
    -----
    Body frames at ``qpos = 0`` lie along x (every angle 0), which puts O5 of the tendon,
    ``a3 + a8`` from the hip, on O5 of the foot, ``a1 + a4 - a6`` from the hip: the
    ``connect`` anchor is defined there. Joints: ``hip`` = th1, ``knee`` = th2,
    ``ankle`` = -th2 and ``o4`` = th2 when the loop is closed.
    """
    from bondgraph.errors import ModelError

    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ModelError(f"leg_mjcf: `dt` = {dt!r} must be a positive time step (s)")
    _check_values(values)
    v = {k: float(values[k]) for k in MJCF_PARAMS}
    gap = (v["a3"] + v["a8"]) - (v["a1"] + v["a4"] - v["a6"])
    if abs(gap) > 1e-9:
        raise ModelError(f"leg_mjcf: O5 through the tendon (`a3` + `a8`) and through the foot "
                         f"(`a1` + `a4` - `a6`) differ by {gap:.3g} m: not a parallelogram")
    n = _num

    def inertial(x, m, inertia):
        return (f'<inertial pos="{n(x)} 0 0" mass="{n(m)}" '
                f'diaginertia="{n(inertia)} {n(inertia)} {n(inertia)}"/>')

    J = v["J_hip"]
    bias = f"{n(J * v['kp'] * v['th_td'])} {n(-J * v['kp'])} {n(-J * v['kd'])}"
    loop = (f' solref="{n(2 * dt)} 1" solimp="0.9999 0.9999 0.001 0.5 2"' if rigid_loop else "")
    flags = " ".join(f'{f}="disable"' for f in _DISABLED)
    return f"""<mujoco model="linkage-leg-swing">
  <compiler angle="radian"/>
  <option timestep="{n(dt)}" integrator="RK4" gravity="0 {n(-v['g'])} 0">
    <flag {flags}/>
  </option>
  <worldbody>
    <body name="robot">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{n(v['mrobot'])}" diaginertia="1e-6 1e-6 1e-6"/>
      <body name="thigh">
        <joint name="hip" type="hinge" axis="0 0 1"/>
        {inertial(v['a1'] / 2, v['m1'], v['I1'])}
        <body name="tibia" pos="{n(v['a1'])} 0 0">
          <joint name="knee" type="hinge" axis="0 0 1"/>
          {inertial(v['a4'] / 2, v['m2'], v['I2'])}
          <body name="foot" pos="{n(v['a4'])} 0 0">
            <joint name="ankle" type="hinge" axis="0 0 1"/>
            {inertial(v['a5'] - v['x3'], v['m3'], v['I3'])}
          </body>
        </body>
        <body name="tendon" pos="{n(v['a3'])} 0 0">
          <joint name="o4" type="hinge" axis="0 0 1"/>
          {inertial(v['a8'] / 2, v['m4'], v['I4'])}
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="O5" body1="tendon" body2="foot" anchor="{n(v['a8'])} 0 0"{loop}/>
  </equality>
  <actuator>
    <general name="hip_law" joint="hip" gainprm="0" biastype="affine" biasprm="{bias}"/>
  </actuator>
</mujoco>
"""


# ----------------------------------------------------------------------------------------------
# The problem, both simulators and the reference
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Swing:
    """The swing problem: parameters, initial states and the output grid."""

    values: dict
    p: np.ndarray
    x0: np.ndarray
    state_names: tuple
    t_end: float
    grid: np.ndarray
    batch_x0: np.ndarray
    check_rows: tuple


def swing_problem(case=3) -> Swing:
    """The swing of `case` in bondleg's terms, with the batch's initial states."""
    from bondleg import leg

    model = leg.leg_model()
    cm = leg.compiled_leg()
    pset = leg.parameter_set(case)
    values, table = leg.phase_inputs(pset, "swing")
    if table is not None:
        raise RuntimeError("the full leg's swing runs the closed hip law, but "
                           "`leg.phase_inputs` returned an input table")
    x0 = model.initial_state("swing", pset)
    t_end = float(pset.durations["swing"])
    n = int(round(t_end / GRID_DT))
    grid = np.linspace(0.0, t_end, n + 1)
    th1s = np.deg2rad(np.linspace(*TH1_RANGE_DEG, 16))
    th2s = np.deg2rad(np.linspace(*TH2_RANGE_DEG, 16))
    rows = []
    for a in th1s:
        for b in th2s:
            rows.append(model.initial_state("swing", pset, x0={
                "thigh_theta": a, "tibia_theta": a + b, "foot_theta": a, "tendon_theta": a + b}))
    batch = np.array(rows)
    return Swing(values=dict(values), p=cm.params(**values), x0=x0,
                 state_names=tuple(cm.state_names), t_end=t_end, grid=grid, batch_x0=batch,
                 check_rows=(0, 15, 240, 255))


def _angles(x, names) -> tuple:
    i1, i12 = names.index("thigh_theta"), names.index("tibia_theta")
    return x[..., i1], x[..., i12] - x[..., i1]


def _q0(x, names) -> tuple:
    g = {k: x[names.index(k)] for k in ("hip_x", "hip_y", "thigh_theta", "tibia_theta",
                                          "thigh_omega", "tibia_omega", "robot_vx", "robot_vy")}
    th1, th2 = g["thigh_theta"], g["tibia_theta"] - g["thigh_theta"]
    w1, w2 = g["thigh_omega"], g["tibia_omega"] - g["thigh_omega"]
    return (g["hip_x"], g["hip_y"], th1, th2), (g["robot_vx"], g["robot_vy"], w1, w2)


class Reference:
    """The independent reference (tests/reference/leg_mechanics.py, DOP853 at rtol 1e-12)."""

    def __init__(self, case=3, rtol=1e-12, atol=1e-13):
        from tests.reference import leg_mechanics as R

        self._R, self.case, self.rtol, self.atol = R, case, rtol, atol
        self._sol: dict = {}

    def angles(self, x0, names, t) -> tuple:
        """(th1, th2) of the reference from the bondleg state `x0` at times `t`."""
        key = tuple(np.round(x0, 15))
        if key not in self._sol:
            q0, qd0 = _q0(x0, names)
            r = self._R.simulate("swing", self.case, q0=q0, qd0=qd0, rtol=self.rtol,
                                 atol=self.atol)
            if r.status != "ok":
                raise RuntimeError(f"the reference swing failed: {r.message}")
            self._sol[key] = r.sol
        z = self._sol[key](np.asarray(t, dtype=float))
        return z[2], z[3]


class MuJoCoLeg:
    """The MJCF leg at one time step: state conversion, rollouts, angles."""

    def __init__(self, prob: Swing, n_steps: int, rigid_loop: bool = True):
        import mujoco

        self.mj = mujoco
        self.prob = prob
        self.dt = prob.t_end / n_steps
        self.n_steps = n_steps
        self.xml = leg_mjcf(prob.values, self.dt, rigid_loop=rigid_loop)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.model, self.spec)
        jnt = {mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT, j): j
               for j in range(self.model.njnt)}
        self.qadr = {k: int(self.model.jnt_qposadr[j]) for k, j in jnt.items()}
        self.dofadr = {k: int(self.model.jnt_dofadr[j]) for k, j in jnt.items()}
        self._models: list = []

    def state(self, x) -> np.ndarray:
        """MuJoCo's full physics state from a bondleg state vector (loop closed)."""
        (hx, hy, th1, th2), (vx, vy, w1, w2) = _q0(x, self.prob.state_names)
        m, d = self.model, self.data
        mujoco = self.mj
        mujoco.mj_resetData(m, d)
        qpos = {"x": hx, "y": hy, "hip": th1, "knee": th2, "ankle": -th2, "o4": th2}
        qvel = {"x": vx, "y": vy, "hip": w1, "knee": w2, "ankle": -w2, "o4": w2}
        for k in qpos:
            d.qpos[self.qadr[k]] = qpos[k]
            d.qvel[self.dofadr[k]] = qvel[k]
        mujoco.mj_forward(m, d)
        s = np.empty(self.nstate)
        mujoco.mj_getState(m, d, s, self.spec)
        return s

    def states(self, X) -> np.ndarray:
        return np.array([self.state(x) for x in np.atleast_2d(X)])

    def angles(self, rolled) -> tuple:
        """(th1, th2) from rollout states (..., nstep, nstate); time is column 0."""
        q = rolled[..., 1:1 + self.model.nq]
        return q[..., self.qadr["hip"]], q[..., self.qadr["knee"]]

    def loop_gap(self, rolled) -> float:
        """Largest departure of the loop's joints from the parallelogram (rad)."""
        q = rolled[..., 1:1 + self.model.nq]
        k = q[..., self.qadr["knee"]]
        return float(max(np.abs(q[..., self.qadr["ankle"]] + k).max(),
                         np.abs(q[..., self.qadr["o4"]] - k).max()))

    def rollout(self, S0, out=None, runner=None, datas=None):
        """Roll out from the states `S0` (B, nstate) into `out` (B, nstep, nstate).

        Without checks (the arguments are built here): one model per run, one MjData per
        thread of `runner` (a ``mujoco.rollout.Rollout``), else in this thread.
        """
        from mujoco import rollout

        S0 = np.ascontiguousarray(np.atleast_2d(S0))
        if out is None:
            out = np.empty((S0.shape[0], self.n_steps, self.nstate))
        if len(self._models) != S0.shape[0]:
            self._models = [self.model] * S0.shape[0]
        call = rollout.rollout if runner is None else runner.rollout
        call(self._models, [self.data] if datas is None else datas, S0, nstep=self.n_steps,
             state=out, skip_checks=True)
        return out

    def times(self) -> np.ndarray:
        return self.dt * np.arange(1, self.n_steps + 1)


def _starts(prob: Swing, batch: bool) -> np.ndarray:
    """The states accuracy is checked from: the nominal one, and for a batch its corners too."""
    if not batch:
        return prob.x0[None]
    return np.vstack([prob.x0[None], prob.batch_x0[list(prob.check_rows)]])


def angle_error(prob: Swing, ref: Reference, X, t, th1, th2) -> float:
    """Largest |th1 - th1_ref|, |th2 - th2_ref| over the runs from `X` (rows of th1, th2)."""
    err = 0.0
    for b, x in enumerate(X):
        r1, r2 = ref.angles(x, prob.state_names, t)
        err = max(err, float(np.abs(th1[b] - r1).max()), float(np.abs(th2[b] - r2).max()))
    return err


def mujoco_error(prob: Swing, ref: Reference, n_steps: int, batch=False,
                 rigid_loop=True) -> tuple:
    """(max angle error at MuJoCo's steps, loop gap), from the nominal state or a batch's."""
    leg = MuJoCoLeg(prob, n_steps, rigid_loop)
    X = _starts(prob, batch)
    out = leg.rollout(leg.states(X))
    th1, th2 = leg.angles(out)
    return angle_error(prob, ref, X, leg.times(), th1, th2), leg.loop_gap(out)


def bondleg_error(prob: Swing, ref: Reference, rtol: float, batch=False, grid=None) -> tuple:
    """(max angle error on `grid` (default the 1 ms grid), n_rhs of the nominal run)."""
    from bondleg import leg

    cm = leg.compiled_leg()
    X = _starts(prob, batch)
    grid = prob.grid if grid is None else grid
    err, n_rhs = 0.0, 0
    for x in X:
        r = cm.simulate(x, grid, prob.p, events=False, rtol=rtol, atol=rtol)
        if r.status != 0:
            return math.inf, r.n_rhs
        th1, th2 = _angles(r.x, prob.state_names)
        r1, r2 = ref.angles(x, prob.state_names, grid)
        err = max(err, float(np.abs(th1 - r1).max()), float(np.abs(th2 - r2).max()))
        n_rhs = n_rhs or r.n_rhs
    return err, n_rhs


def largest_step(prob, ref, target, batch=False, n_max=20000) -> dict:
    """MuJoCo's largest ``dt = t_end / n`` meeting `target` (and at n + 1, n + 2)."""
    errs: dict = {}

    def e(n):
        if n not in errs:
            errs[n] = mujoco_error(prob, ref, n, batch)[0]
        return errs[n]

    n = 2
    while n <= n_max:
        if e(n) <= target and e(n + 1) <= target and e(n + 2) <= target:
            return {"n_steps": n, "dt": prob.t_end / n, "error": e(n)}
        n += 1 if n < 200 else max(1, n // 50)
    raise RuntimeError(f"MuJoCo did not reach {target:g} rad with up to {n_max} steps")


def loosest_rtol(prob, ref, target, batch=False) -> dict:
    """bondleg's loosest ``rtol = 10^(-k/8)`` meeting `target` (and at the next two tighter)."""
    errs: dict = {}

    def e(k):
        if k not in errs:
            errs[k] = bondleg_error(prob, ref, 10 ** (-k / 8), batch)
        return errs[k][0]

    for k in range(8, 97):
        if e(k) <= target and e(k + 1) <= target and e(k + 2) <= target:
            return {"rtol": 10 ** (-k / 8), "atol": 10 ** (-k / 8), "error": e(k),
                    "n_rhs": errs[k][1]}
    raise RuntimeError(f"bondleg did not reach {target:g} rad with rtol down to 1e-12")


# ----------------------------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------------------------
def _best(rows: dict, key: str, fn, inner: int) -> None:
    """Append the mean time (us) of `inner` calls of `fn` to ``rows[key]``."""
    t0 = time.perf_counter()
    for _ in range(inner):
        fn()
    rows.setdefault(key, []).append((time.perf_counter() - t0) / inner * 1e6)


def _inner(fn, budget_s=0.05) -> int:
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    return max(1, min(2000, int(budget_s / one)))


def _bondleg_calls(prob, c) -> dict:
    """The timed bondleg calls of one target's settings."""
    from bondleg import leg

    cm = leg.compiled_leg()
    rt, rb = c["bondleg_single"]["rtol"], c["bondleg_batch"]["rtol"]

    def single():
        return cm.simulate(prob.x0, prob.grid, prob.p, events=False, rtol=rt, atol=rt)

    def simulate_phase():
        return leg.simulate_phase(3, "swing", rtol=rt, atol=rt)

    te_mj = np.linspace(0.0, prob.t_end, c["mujoco_single"]["n_steps"] + 1)

    def at_mujoco_steps():  # output only where MuJoCo's single run has its states
        return cm.simulate(prob.x0, te_mj, prob.p, events=False, rtol=rt, atol=rt)

    def batch():
        return cm.simulate_batch(prob.batch_x0, prob.grid, prob.p, events=False, rtol=rb, atol=rb)

    return {"bondleg_single": single, "bondleg_simulate_phase": simulate_phase,
            "bondleg_single_at_mujoco_steps": at_mujoco_steps, "bondleg_batch": batch}


def _mujoco_calls(prob, c, runner, threads) -> tuple:
    """The timed MuJoCo calls of one target's settings, and the batch's MuJoCoLeg."""
    import mujoco

    sl = MuJoCoLeg(prob, c["mujoco_single"]["n_steps"])
    s0 = sl.state(prob.x0)
    out1 = np.empty((1, sl.n_steps, sl.nstate))
    rec = np.empty((sl.n_steps, sl.model.nq))
    bl = MuJoCoLeg(prob, c["mujoco_batch"]["n_steps"])
    S0 = bl.states(prob.batch_x0)
    outb = np.empty((len(S0), bl.n_steps, bl.nstate))
    datas = [mujoco.MjData(bl.model) for _ in range(threads)]
    gl = MuJoCoLeg(prob, c["mujoco_grid"]["n_steps"])
    g0 = gl.state(prob.x0)
    outg = np.empty((1, gl.n_steps, gl.nstate))

    def single():
        return sl.rollout(s0, out1)

    def python_loop():  # mj_step from Python, recording qpos
        m, d = sl.model, sl.data
        mujoco.mj_setState(m, d, s0, sl.spec)
        for k in range(sl.n_steps):
            mujoco.mj_step(m, d)
            rec[k] = d.qpos

    def batch():
        return bl.rollout(S0, outb, runner=runner, datas=datas)

    def on_grid():
        return gl.rollout(g0, outg)

    return ({"mujoco_single": single, "mujoco_single_python_loop": python_loop,
             "mujoco_batch": batch, "mujoco_single_1ms_grid": on_grid}, bl)


def time_cells(prob, ref, cells: dict, rounds: int, threads: int) -> tuple:
    """Best-of-`rounds` times (us per run) for every target's settings, interleaved.

    Also returns the angle errors of the timed batches on the grid's corners.
    """
    from mujoco import rollout

    rows: dict = {}
    checked: dict = {}
    corners = list(prob.check_rows)
    Xc = prob.batch_x0[corners]
    with rollout.Rollout(nthread=threads) as runner:
        calls, batch_legs = {}, {}
        for tgt, c in cells.items():
            fns = _bondleg_calls(prob, c)
            mj, batch_legs[tgt] = _mujoco_calls(prob, c, runner, threads)
            fns.update(mj)
            for what, f in fns.items():
                f()  # warm up (kernels, thread pools)
                calls[(tgt, what)] = (f, _inner(f))
        for _ in range(rounds):
            for key, (f, inner) in calls.items():
                _best(rows, key, f, inner)
        for tgt in cells:
            rb = calls[(tgt, "bondleg_batch")][0]()
            if not np.all(rb.status == 0):
                raise RuntimeError(f"a bondleg batch run failed: {rb.messages[0]}")
            th1, th2 = _angles(rb.x[corners], prob.state_names)
            eb = angle_error(prob, ref, Xc, prob.grid, th1, th2)
            bl = batch_legs[tgt]
            th1, th2 = bl.angles(calls[(tgt, "mujoco_batch")][0]()[corners])
            em = angle_error(prob, ref, Xc, bl.times(), th1, th2)
            checked[tgt] = {"bondleg": eb, "mujoco": em}
    out: dict = {}
    for (tgt, what), v in rows.items():
        per_run = BATCH if what.endswith("batch") else 1
        out.setdefault(tgt, {})[what] = {"best_us": min(v) / per_run,
                                         "all_us": [x / per_run for x in v]}
    return out, checked


# ----------------------------------------------------------------------------------------------
def bench(rounds: int = 7, threads: int = 2) -> dict:
    """Validate, search the settings, time; returns the results dict."""
    import mujoco

    from bondleg import leg

    load0 = os.getloadavg()
    prob = swing_problem(3)
    ref = Reference(3)
    cm = leg.compiled_leg()
    res: dict = {"problem": {"case": 3, "phase": "swing", "t_end_s": prob.t_end,
                             "grid_dt_s": GRID_DT, "batch": BATCH,
                             "batch_th1_deg": TH1_RANGE_DEG, "batch_th2_deg": TH2_RANGE_DEG},
                 "mujoco_version": mujoco.__version__}
    # 1. the same mechanism
    val = []
    for n in VALIDATION_STEPS:
        err, gap = mujoco_error(prob, ref, n)
        val.append({"n_steps": n, "dt": prob.t_end / n, "error": err, "loop_gap_rad": gap})
    e_def, _ = mujoco_error(prob, ref, VALIDATION_STEPS[0], rigid_loop=False)
    tight = cm.simulate(prob.x0, prob.grid, prob.p, events=False, rtol=1e-12, atol=1e-14)
    th1, th2 = _angles(tight.x, prob.state_names)
    r1, r2 = ref.angles(prob.x0, prob.state_names, prob.grid)
    e_tight = max(float(np.abs(th1 - r1).max()), float(np.abs(th2 - r2).max()))
    same = val[-1]["error"] <= SAME_MODEL_RAD
    res["validation"] = {"mujoco": val, "same_mechanism": same,
                         "threshold_rad": SAME_MODEL_RAD,
                         "mujoco_default_equality_error_rad": e_def,
                         "mujoco_default_equality_dt": prob.t_end / VALIDATION_STEPS[0],
                         "bondleg_rtol_1e-12_error_rad": e_tight}
    if not same:
        res["error"] = (f"MuJoCo's model did not converge to the reference: error "
                        f"{val[-1]['error']:.3g} rad at dt = {val[-1]['dt']:.3g} s (threshold "
                        f"{SAME_MODEL_RAD:g}); it is not the same mechanism, no ratio reported")
        return res
    # 2. matched accuracy
    cells: dict = {}
    n_grid = int(round(prob.t_end / GRID_DT))
    for tgt in TARGETS:
        c = {"mujoco_single": largest_step(prob, ref, tgt),
             "bondleg_single": loosest_rtol(prob, ref, tgt),
             "mujoco_batch": largest_step(prob, ref, tgt, batch=True),
             "bondleg_batch": loosest_rtol(prob, ref, tgt, batch=True)}
        # MuJoCo delivering the 1 ms grid: dt = 1 ms / k
        for k in range(1, 65):
            err, _ = mujoco_error(prob, ref, n_grid * k)
            if err <= tgt:
                c["mujoco_grid"] = {"n_steps": n_grid * k, "dt": prob.t_end / (n_grid * k),
                                    "error": err}
                break
        else:
            raise RuntimeError(f"MuJoCo did not reach {tgt:g} rad with dt down to 1 ms / 64")
        te_mj = np.linspace(0.0, prob.t_end, c["mujoco_single"]["n_steps"] + 1)
        c["bondleg_single_at_mujoco_steps_error"] = bondleg_error(
            prob, ref, c["bondleg_single"]["rtol"], grid=te_mj)[0]
        cells[f"{tgt:g}"] = c
    # 3. timings
    times, checked = time_cells(prob, ref, cells, rounds, threads)
    for tgt, c in cells.items():
        t = times[tgt]
        c["timed_batch_corner_error_rad"] = checked[tgt]
        c["times_us"] = {k: v["best_us"] for k, v in t.items()}
        c["times_all_us"] = {k: v["all_us"] for k, v in t.items()}
        mj_single = min(t["mujoco_single"]["best_us"], t["mujoco_single_python_loop"]["best_us"])
        c["speedup_single"] = mj_single / t["bondleg_single"]["best_us"]
        c["speedup_batch"] = t["mujoco_batch"]["best_us"] / t["bondleg_batch"]["best_us"]
        c["speedup_single_1ms_grid"] = (t["mujoco_single_1ms_grid"]["best_us"]
                                        / t["bondleg_single"]["best_us"])
        c["speedup_single_same_points"] = (mj_single
                                           / t["bondleg_single_at_mujoco_steps"]["best_us"])
    res["cells"] = cells
    res["settings"] = {"rounds": rounds, "threads": threads,
                       "numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
                       "bondleg": "CompiledModel.simulate, dopri5, atol = rtol, 1 ms output grid",
                       "mujoco": "RK4, rigid connect at O5, affine-bias hip actuator, rollout"}
    res["target_speedup_1e-05_ge_10"] = {
        "single": cells["1e-05"]["speedup_single"] >= 10,
        "batch": cells["1e-05"]["speedup_batch"] >= 10}
    res["load_average"] = {"start": list(load0), "end": list(os.getloadavg())}
    return res


def format_table(r) -> str:
    v = r["validation"]
    lines = [f"Linkage Leg swing (case 3, 0.63 s) against MuJoCo {r['mujoco_version']}"]
    lines.append("same mechanism (MuJoCo vs the independent reference, max angle error):")
    for e in v["mujoco"]:
        lines.append(f"    dt {e['dt']:.3g} s ({e['n_steps']} steps): {e['error']:.2e} rad, "
                     f"loop {e['loop_gap_rad']:.1e} rad")
    lines.append(f"    MuJoCo's default (compliant) connect at dt {v['mujoco_default_equality_dt']:.3g}"
                 f" s: {v['mujoco_default_equality_error_rad']:.2e} rad; bondleg at rtol 1e-12: "
                 f"{v['bondleg_rtol_1e-12_error_rad']:.1e} rad")
    if "error" in r:
        lines.append("NOT THE SAME MECHANISM: " + r["error"])
        return "\n".join(lines)
    lines.append(f"{'target':>7s} {'':6s} {'MuJoCo dt':>10s} {'err':>8s} {'us':>8s}   "
                 f"{'bondleg rtol':>12s} {'err':>8s} {'us':>8s}   speed-up")
    for tgt, c in r["cells"].items():
        t = c["times_us"]
        for kind in ("single", "batch"):
            m, b = c[f"mujoco_{kind}"], c[f"bondleg_{kind}"]
            mt = (min(t["mujoco_single"], t["mujoco_single_python_loop"]) if kind == "single"
                  else t["mujoco_batch"])
            lines.append(f"{tgt:>7s} {kind:6s} {m['dt']:10.3g} {m['error']:8.1e} {mt:8.1f}   "
                         f"{b['rtol']:12.3g} {b['error']:8.1e} {t[f'bondleg_{kind}']:8.1f}   "
                         f"{c[f'speedup_{kind}']:.2f}x")
        g = c.get("mujoco_grid")
        if g:
            lines.append(f"{'':7s} MuJoCo on the 1 ms grid: dt {g['dt']:.3g} s, {g['error']:.1e} "
                         f"rad, {t['mujoco_single_1ms_grid']:.0f} us "
                         f"({c['speedup_single_1ms_grid']:.1f}x); leg.simulate_phase "
                         f"{t['bondleg_simulate_phase']:.1f} us; MuJoCo mj_step loop "
                         f"{t['mujoco_single_python_loop']:.1f} us")
        lines.append(f"{'':7s} bondleg output only at MuJoCo's steps: "
                     f"{t['bondleg_single_at_mujoco_steps']:.1f} us, "
                     f"{c['bondleg_single_at_mujoco_steps_error']:.1e} rad "
                     f"({c['speedup_single_same_points']:.2f}x)")
        ce = c["timed_batch_corner_error_rad"]
        lines.append(f"{'':7s} the timed batches at the grid's corners: MuJoCo {ce['mujoco']:.1e}, "
                     f"bondleg {ce['bondleg']:.1e} rad")
    s = r["settings"]
    lines.append(f"batch: {BATCH} runs on {s['threads']} threads, us per run; best of "
                 f"{s['rounds']} rounds; speed-up = MuJoCo time / bondleg time")
    la = r["load_average"]
    lines.append(f"load average at start {la['start'][0]:.2f}, at end {la['end'][0]:.2f} "
                 f"({r['machine']['cores']} cores)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_mujoco",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2,
                    help="threads for the batches (numba and mujoco.rollout; default 2)")
    ap.add_argument("--out", default="results/bench_mujoco.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/mujoco_results.json")
    args = ap.parse_args(argv)
    try:
        import mujoco  # noqa: F401
        from mujoco import rollout  # noqa: F401
    except ImportError as err:
        print(f"bench_mujoco: skipped: MuJoCo is not installed ({err}); install the optional "
              "extra with `pip install -e '.[bench]'`")
        return 0
    if os.environ.get("NUMBA_NUM_THREADS") != str(args.threads):
        print(f"bench_mujoco: note: NUMBA_NUM_THREADS is "
              f"{os.environ.get('NUMBA_NUM_THREADS', 'unset')}, not {args.threads}; run as "
              "`python -m benchmarks.bench_mujoco` so the batch uses the asked threads",
              file=sys.stderr)
    r = bench(args.rounds, args.threads)
    from .run import _machine, write_results

    r["machine"] = _machine()
    r["date"] = time.strftime("%Y-%m-%d")
    outs = write_results(r, args.out, "mujoco_results.json", args.update_committed)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0 if "error" not in r else 1


if __name__ == "__main__":
    sys.exit(main())
