"""The Linkage Leg swing in MuJoCo for ``benchmarks/bench_mujoco.py``: MJCF, states, reference.

The problem: the swing phase of case 3, 0.63 s, knee free, no ground contact, the hip law
``tau = J_hip (kp (th_td - th1) - kd dth1/dt)`` on the thigh (reaction on the robot body,
whose pitch is held fixed), gravity ``-g`` along y.

The MuJoCo model (:func:`leg_mjcf`), planar in x-y, set up as MuJoCo's experts would:

* ``robot``: a point mass ``mrobot`` on two slide joints (x, y), no rotation;
* ``thigh`` hinged at the hip O0 (``hip`` = th1), ``tibia`` at the knee O1
  (``knee`` = th2), ``foot`` at the ankle O2, ``tendon`` at O4 on the thigh; masses at
  the same centres, inertias ``I1..I4`` about z;
* the parallelogram closed by a ``connect`` equality at O5, stiffened to rigid with the
  time constant tuned for this leg: ``solref = (10 dt, 1)`` (:data:`SOLREF_STEPS`; at
  1e-5 rad it needs 14 % fewer steps than MuJoCo's floor of 2 dt: 37 against 43) and
  ``solimp = 0.9999`` (MuJoCo's defaults leave a compliant loop; the benchmark measures
  the error floor they leave);
* the hip law as an actuator with affine bias, ``force = b0 + b1 qpos + b2 qvel`` with
  ``b0 = J kp th_td``, ``b1 = -J kp``, ``b2 = -J kd``, so that RK4 evaluates it at every stage;
* RK4; contact, islands and the other unused pipeline stages disabled;
  ``mujoco.rollout`` (C loop, recorded states) for single runs and batches.

The accuracy reference is the project's independent one (``tests/reference/leg_mechanics.py``,
Kane's equations in minimal coordinates with scipy DOP853 at rtol 1e-12); the compared
angles are the hip and knee angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the study's output grid step (s)
GRID_DT = 1e-3
#: the batch's grid of initial angles (deg)
TH1_RANGE_DEG = (-80.0, -70.0)
TH2_RANGE_DEG = (-106.0, -98.0)
#: MuJoCo's validation steps (n over the 0.63 s swing)
VALIDATION_STEPS = (630, 2520, 20160)
#: the connect's time constant in time steps (tuned: see the module docstring)
SOLREF_STEPS = 10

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


def leg_mjcf(values: dict, dt: float, *, rigid_loop: bool = True,
             solref_steps: float = SOLREF_STEPS) -> str:
    """MJCF text of the Linkage Leg in swing (see the module docstring).

    Parameters
    ----------
    values : dict
        Graph parameter values of the swing phase (``bondleg.leg.phase_inputs``).
    dt : float
        MuJoCo's time step (s).
    rigid_loop : bool
        Stiffen the ``connect`` equality at O5 (``solref = (solref_steps dt, 1)``,
        ``solimp = 0.9999``); False keeps MuJoCo's defaults, a compliant loop.
    solref_steps : float
        The connect's time constant in time steps (at least 2: MuJoCo's ``refsafe``
        raises a smaller one to 2 dt).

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
    if not (isinstance(solref_steps, (int, float)) and math.isfinite(solref_steps)
            and solref_steps >= 2):
        raise ModelError(f"leg_mjcf: `solref_steps` = {solref_steps!r} must be a number of "
                         "time steps >= 2 (MuJoCo's refsafe floor)")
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
    loop = (f' solref="{n(solref_steps * dt)} 1" solimp="0.9999 0.9999 0.001 0.5 2"' if rigid_loop else "")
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


class MuJoCoRun:
    """What the MJCF models of ``bench_mujoco`` share: the model compiled from its XML at one
    time step, its full physics state size, rollouts from many states, the output times.
    A subclass gives ``state(x)`` (MuJoCo's state from a bondleg state vector)."""

    def _load(self, xml: str, t_end: float, n_steps: int) -> None:
        import mujoco

        self.mj = mujoco
        self.dt = t_end / n_steps
        self.n_steps = n_steps
        self.xml = xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.model, self.spec)
        self._models: list = []

    def states(self, X) -> np.ndarray:
        return np.array([self.state(x) for x in np.atleast_2d(X)])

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


class MuJoCoLeg(MuJoCoRun):
    """The MJCF leg at one time step: state conversion, rollouts, angles."""

    def __init__(self, prob: Swing, n_steps: int, rigid_loop: bool = True,
                 solref_steps: float = SOLREF_STEPS):
        self.prob = prob
        self._load(leg_mjcf(prob.values, prob.t_end / n_steps, rigid_loop=rigid_loop,
                            solref_steps=solref_steps), prob.t_end, n_steps)
        mujoco = self.mj
        jnt = {mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT, j): j
               for j in range(self.model.njnt)}
        self.qadr = {k: int(self.model.jnt_qposadr[j]) for k, j in jnt.items()}
        self.dofadr = {k: int(self.model.jnt_dofadr[j]) for k, j in jnt.items()}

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

    def angles(self, rolled) -> tuple:
        """(th1, th2) from rollout states (..., nstep, nstate); time is column 0."""
        q = rolled[..., 1:1 + self.model.nq]
        return q[..., self.qadr["hip"]], q[..., self.qadr["knee"]]

    def compared(self, rolled) -> np.ndarray:
        """The compared angles (hip, knee) from rollout states: shape (..., nstep, 2)."""
        return np.stack(self.angles(rolled), axis=-1)

    def loop_gap(self, rolled) -> float:
        """Largest departure of the loop's joints from the parallelogram (rad)."""
        q = rolled[..., 1:1 + self.model.nq]
        k = q[..., self.qadr["knee"]]
        return float(max(np.abs(q[..., self.qadr["ankle"]] + k).max(),
                         np.abs(q[..., self.qadr["o4"]] - k).max()))

class LegCase:
    """The leg swing as ``bench_mujoco`` compares it (see :class:`benchmarks.mujoco_jansen.JansenCase`).

    Attributes: ``prob`` (the :class:`Swing`), ``cm`` (the compiled leg), ``ref``
    (:class:`Reference`); ``x0``, ``grid``, ``p``, ``t_end``, ``batch_x0``, ``check_rows``
    of the swing.
    """

    name = "leg"
    title = "Linkage Leg swing (case 3, 0.63 s)"
    angle_names = ("hip", "knee")
    validation_steps = VALIDATION_STEPS
    solref_steps = SOLREF_STEPS
    refsafe = True
    mujoco_setup = (f"RK4, rigid connect at O5 (solref {SOLREF_STEPS} dt, solimp 0.9999), "
                    "affine-bias hip actuator, rollout")

    def __init__(self, case: int = 3):
        from bondleg import leg

        self.prob = swing_problem(case)
        self.cm = leg.compiled_leg()
        self.ref = Reference(case)
        pr = self.prob
        self.x0, self.grid, self.p, self.t_end = pr.x0, pr.grid, pr.p, pr.t_end
        self.batch_x0, self.check_rows = pr.batch_x0, pr.check_rows
        self.problem = {"case": case, "phase": "swing", "t_end_s": pr.t_end,
                        "grid_dt_s": GRID_DT, "batch": len(pr.batch_x0),
                        "batch_th1_deg": TH1_RANGE_DEG, "batch_th2_deg": TH2_RANGE_DEG,
                        "compared": "hip and knee angles (rad)",
                        "reference": "tests/reference/leg_mechanics.py (Kane, DOP853 rtol 1e-12)"}

    def ref_angles(self, x0, t) -> np.ndarray:
        """The reference's compared angles from the bondleg state `x0`: shape (len(t), 2)."""
        return np.stack(self.ref.angles(x0, self.prob.state_names, t), axis=-1)

    def bondleg_angles(self, x) -> np.ndarray:
        """The compared angles of bondleg states ``(..., n_states)``: shape (..., 2)."""
        return np.stack(_angles(x, self.prob.state_names), axis=-1)

    def mujoco(self, n_steps: int, tuned: bool = True, solref_steps=None):
        """The MJCF leg at ``t_end / n_steps``; ``tuned=False``: MuJoCo's default connect."""
        return MuJoCoLeg(self.prob, n_steps, rigid_loop=tuned,
                         solref_steps=SOLREF_STEPS if solref_steps is None else solref_steps)

    def extra_calls(self, rtol: float) -> dict:
        """Context timings: ``leg.simulate_phase`` at the single run's tolerance."""
        from bondleg import leg

        return {"bondleg_simulate_phase": lambda: leg.simulate_phase(3, "swing", rtol=rtol,
                                                                     atol=rtol)}
