"""Theo Jansen's linkage in MuJoCo for ``benchmarks/bench_mujoco.py``: MJCF, states, reference.

The mechanism of ``leg_models/examples/jansen.toml``: a crank driven at the axle Z by the
motor ``tau = tau0 - c_motor crank_omega``, four bars and two triangular plates, gravity
``-g`` along y, from rest at crank angle 0 for :data:`T_END` s (the crank spins up and
turns about three times).

The MuJoCo model (:func:`jansen_mjcf`), planar in x-y, as MuJoCo's users build a linkage:

* 7 hinges about z: the crank at Z, the upper triangle and bar c at the fixed pivot Y
  (children of the world), bars j and k on the crank pin X, the lower triangle on bar c at
  V and bar f on the upper triangle at U;
* the 3 other joints of the file (W, V between bars k and c, T) as ``connect`` equalities,
  rigid with the time constant tuned for this linkage: ``solref = (1 dt, 1)`` with
  ``refsafe`` off (MuJoCo's default floor is 2 dt; a stiffer loop has the smaller error
  floor here) and ``solimp = 0.9999``;
* the bodies' masses, centres and inertias of the file (slender bars ``m L^2 / 12``, the
  plates ``m (s1^2 + s2^2 + s3^2) / 36`` at their centroids);
* the motor as an actuator with affine bias ``force = tau0 - c_motor qvel`` on the crank;
* RK4, contact and the other unused pipeline stages disabled, ``mujoco.rollout``.

Body frames are those of the model file (origin at the body's first point, x along its
first side), placed at the assembled configuration of the initial state, so that
``qpos = 0`` is assembled and ``connect`` finds the second anchor there. The compared
angle is the crank's; the reference is independent of the project: the minimal-coordinate
Lagrangian of ``tests/mechanisms/reference.py`` (compass construction, derivatives by Taylor
arithmetic) with scipy DOP853 at rtol 1e-12.
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks.mujoco_leg import MuJoCoRun

#: the run (s) and the output grid step (s)
T_END = 2.0
GRID_DT = 1e-3
#: the batch's 16 x 16 grid of initial crank angles (rad) and rates (rad/s)
THETA_RANGE = (0.0, math.pi)
OMEGA_RANGE = (0.0, 6.0)
#: MuJoCo's validation steps (n over T_END)
VALIDATION_STEPS = (2000, 8000, 32000)
#: the connects' time constant in time steps, with refsafe off (see the module docstring)
SOLREF_STEPS = 1
#: the tree: body -> (parent body or None for the world, hinge name, the parent's point)
TREE = {"crank": (None, "Z", "Z"), "upper": (None, "Yb", "Y"), "bar_c": (None, "Yc", "Y"),
        "bar_j": ("crank", "Xj", "X"), "bar_k": ("crank", "Xk", "X"),
        "lower": ("bar_c", "Vl", "V"), "bar_f": ("upper", "U", "U")}
#: the loops closed by equalities: (name, body1, its point, body2, its point)
CLOSURES = (("W", "bar_j", "W", "upper", "W"), ("V", "bar_k", "V", "bar_c", "V"),
            ("T", "bar_f", "T", "lower", "T"))
#: lengths and derived points of the file the MJCF uses, and per body its mass and inertia
LENGTHS = ("la", "lb", "lc", "lf", "lg", "lj", "lk", "ll", "lm", "ux", "uy", "sx", "sy")
BODIES = tuple(TREE)
_DISABLED = ("contact", "island", "filterparent", "midphase", "sensor", "limit", "frictionloss",
             "spring", "damper", "clampctrl", "autoreset")


def _num(v: float) -> str:
    """A float as MJCF text (repr of a checked finite float: never user text)."""
    return repr(float(v))


def body_points(v: dict) -> dict:
    """Per body, its points and centre of mass in its own frame (the model file's)."""
    bar = {"crank": ("Z", "X", "lm"), "bar_j": ("X", "W", "lj"), "bar_k": ("X", "V", "lk"),
           "bar_c": ("Y", "V", "lc"), "bar_f": ("U", "T", "lf")}
    pts = {b: {a: (0.0, 0.0), c: (v[ln], 0.0), "com": (v[ln] / 2, 0.0)}
           for b, (a, c, ln) in bar.items()}
    pts["upper"] = {"Y": (0.0, 0.0), "W": (v["lb"], 0.0), "U": (v["ux"], v["uy"]),
                    "com": ((v["lb"] + v["ux"]) / 3, v["uy"] / 3)}
    pts["lower"] = {"V": (0.0, 0.0), "T": (v["lg"], 0.0), "S": (v["sx"], v["sy"]),
                    "com": ((v["lg"] + v["sx"]) / 3, v["sy"] / 3)}
    return pts


def _check(values: dict, angles: dict) -> dict:
    from bondgraph.errors import ModelError

    need = LENGTHS + ("g", "tau0", "c_motor") + tuple(f"{b}_{k}" for b in BODIES for k in "mJ")
    missing = [k for k in need if k not in values]
    if missing:
        raise ModelError(f"jansen_mjcf: parameter(s) {', '.join(f'`{k}`' for k in missing)} "
                         "missing; pass the mechanism's `param_values()`")
    v = {}
    for k in need:
        try:
            v[k] = float(values[k])
        except (TypeError, ValueError):
            raise ModelError(f"jansen_mjcf: parameter `{k}` = {values[k]!r} is not a number"
                             ) from None
        if not math.isfinite(v[k]):
            raise ModelError(f"jansen_mjcf: parameter `{k}` = {v[k]} is not finite")
        if k[-2:] in ("_m", "_J") and not v[k] > 0:
            raise ModelError(f"jansen_mjcf: parameter `{k}` = {v[k]:g} must be > 0: MuJoCo "
                             "needs a positive mass and inertia on every moving body")
    for b in BODIES:
        a = angles.get(f"{b}_theta")
        if a is None or not math.isfinite(float(a)):
            raise ModelError(f"jansen_mjcf: the assembled angle `{b}_theta` is missing or not "
                             "finite; pass the coordinates of `mechanism.assemble()`")
    return v


def _rot(a: float, p) -> tuple:
    c, s = math.cos(a), math.sin(a)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def frames(v: dict, angles: dict) -> dict:
    """World origin and angle of every body frame at the assembled `angles`."""
    pts = body_points(v)
    ground = {"Z": (0.0, 0.0), "Y": (-v["la"], -v["ll"])}
    out: dict = {}
    for b, (parent, _, at) in TREE.items():  # parents come first in TREE
        th = float(angles[f"{b}_theta"])
        if parent is None:
            o = ground[at]
        else:
            po, pth = out[parent]
            d = _rot(pth, pts[parent][at])
            o = (po[0] + d[0], po[1] + d[1])
        out[b] = (o, th)
    return out


def jansen_mjcf(values: dict, angles: dict, dt: float, *, solref_steps: float = SOLREF_STEPS,
                refsafe: bool = False, rigid_loops: bool = True) -> str:
    """MJCF text of Jansen's linkage (see the module docstring).

    Parameters
    ----------
    values : dict
        The mechanism's parameter values (``Mechanism.param_values()``).
    angles : dict
        The body angles ``<body>_theta`` of an assembled configuration (the reference
        configuration, ``qpos = 0``).
    dt : float
        MuJoCo's time step (s).
    solref_steps : float
        The connects' time constant in time steps.
    refsafe : bool
        MuJoCo's ``refsafe`` flag (on, it raises a time constant below 2 dt to 2 dt).
    rigid_loops : bool
        False: MuJoCo's default (compliant) equality parameters.

    Returns
    -------
    str
    """
    from bondgraph.errors import ModelError

    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ModelError(f"jansen_mjcf: `dt` = {dt!r} must be a positive time step (s)")
    if not (isinstance(solref_steps, (int, float)) and math.isfinite(solref_steps)
            and solref_steps > 0):
        raise ModelError(f"jansen_mjcf: `solref_steps` = {solref_steps!r} must be a positive "
                         "number of time steps")
    v = _check(values, angles)
    n = _num
    pts = body_points(v)
    fr = frames(v, angles)
    kids: dict = {}
    for b, (parent, _, _) in TREE.items():
        kids.setdefault(parent, []).append(b)
    sites = {}
    for name, b1, p1, b2, p2 in CLOSURES:
        sites.setdefault(b1, []).append((f"{name}_1", pts[b1][p1]))
        sites.setdefault(b2, []).append((f"{name}_2", pts[b2][p2]))

    def body(b, depth):
        parent, hinge, _ = TREE[b]
        (ox, oy), th = fr[b]
        if parent is None:
            pos, rel = (ox, oy), th
        else:
            (px, py), pth = fr[parent]
            pos, rel = _rot(-pth, (ox - px, oy - py)), th - pth
        m, J = v[f"{b}_m"], v[f"{b}_J"]
        cx, cy = pts[b]["com"]
        ind = "  " * depth
        lines = [f'{ind}<body name="{b}" pos="{n(pos[0])} {n(pos[1])} 0" euler="0 0 {n(rel)}">',
                 f'{ind}  <joint name="{hinge}" type="hinge" axis="0 0 1"/>',
                 f'{ind}  <inertial pos="{n(cx)} {n(cy)} 0" mass="{n(m)}" '
                 f'diaginertia="{n(J)} {n(J)} {n(J)}"/>']
        for s, (sx, sy) in sites.get(b, []):
            lines.append(f'{ind}  <site name="{s}" pos="{n(sx)} {n(sy)} 0"/>')
        for k in kids.get(b, []):
            lines.extend(body(k, depth + 1))
        lines.append(f"{ind}</body>")
        return lines

    tree = "\n".join(line for b in kids[None] for line in body(b, 2))
    stiff = (f' solref="{n(solref_steps * dt)} 1" solimp="0.9999 0.9999 0.001 0.5 2"'
             if rigid_loops else "")
    eqs = "\n".join(f'    <connect name="{name}" body1="{b1}" body2="{b2}" '
                    f'anchor="{n(pts[b1][p1][0])} {n(pts[b1][p1][1])} 0"{stiff}/>'
                    for name, b1, p1, b2, p2 in CLOSURES)
    flags = " ".join(f'{f}="disable"' for f in _DISABLED + (() if refsafe else ("refsafe",)))
    return f"""<mujoco model="jansen">
  <compiler angle="radian"/>
  <option timestep="{n(dt)}" integrator="RK4" gravity="0 {n(-v['g'])} 0">
    <flag {flags}/>
  </option>
  <worldbody>
{tree}
  </worldbody>
  <equality>
{eqs}
  </equality>
  <actuator>
    <general name="motor" joint="Z" gainprm="0" biastype="affine" biasprm="{n(v['tau0'])} 0 {n(-v['c_motor'])}"/>
  </actuator>
</mujoco>
"""


class JansenReference:
    """The crank angle of the independent Lagrangian (tests/mechanisms/reference.py)."""

    def __init__(self, values: dict, rtol=1e-12, atol=1e-12):
        from tests.mechanisms.reference import JANSEN_CM, JetLagrangian, jansen_bodies

        L = {k: x / 100 for k, x in JANSEN_CM.items()}
        rho, g = float(values["rho"]), float(values["g"])
        tau0, c = float(values["tau0"]), float(values["c_motor"])
        self.lagrangian = JetLagrangian(lambda phi, lib: jansen_bodies(L, rho, phi, lib)[0], g,
                                        lambda phi, w: tau0 - c * w)
        self.rtol, self.atol = rtol, atol
        self._sol: dict = {}

    def crank(self, theta0: float, omega0: float, t_end: float, t) -> np.ndarray:
        """The crank angle at times `t` (s) from ``(theta0, omega0)`` at t = 0."""
        from scipy.integrate import solve_ivp

        key = (round(float(theta0), 15), round(float(omega0), 15), float(t_end))
        if key not in self._sol:
            sol = solve_ivp(self.lagrangian.rhs, (0.0, t_end), [theta0, omega0],
                            method="DOP853", rtol=self.rtol, atol=self.atol, dense_output=True)
            if not sol.success:
                raise RuntimeError(f"the Jansen reference failed: {sol.message}")
            self._sol[key] = sol.sol
        return self._sol[key](np.asarray(t, dtype=float))[0]


class MuJoCoJansen(MuJoCoRun):
    """The MJCF linkage at one time step: state conversion, rollouts, the crank angle."""

    def __init__(self, case: "JansenCase", n_steps: int, tuned: bool = True,
                 solref_steps: float = SOLREF_STEPS, refsafe: bool = False):
        self.case = case
        self._load(jansen_mjcf(case.values, case.ref_angles0, case.t_end / n_steps,
                               solref_steps=solref_steps, refsafe=refsafe, rigid_loops=tuned),
                   case.t_end, n_steps)
        mujoco, m = self.mj, self.model
        jid = {TREE[b][1]: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, TREE[b][1])
               for b in BODIES}
        self.qadr = {h: int(m.jnt_qposadr[j]) for h, j in jid.items()}
        self.dofadr = {h: int(m.jnt_dofadr[j]) for h, j in jid.items()}
        self.site_pairs = [(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{c[0]}_1"),
                            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{c[0]}_2"))
                           for c in CLOSURES]

    def qpos_of(self, x) -> np.ndarray:
        """MuJoCo's joint angles from a bondleg state (body angles relative to the reference)."""
        names = self.case.state_names
        q = np.zeros(self.model.nq)
        ref = self.case.ref_angles0
        for b, (parent, hinge, _) in TREE.items():
            d = x[names.index(f"{b}_theta")] - ref[f"{b}_theta"]
            if parent is not None:
                d -= x[names.index(f"{parent}_theta")] - ref[f"{parent}_theta"]
            q[self.qadr[hinge]] = d
        return q

    def loop_jacobian(self) -> np.ndarray:
        """d(site1 - site2)/dqvel in x and y for the three closures, at ``self.data``."""
        mujoco, m, d = self.mj, self.model, self.data
        rows = []
        j1, j2 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for s1, s2 in self.site_pairs:
            mujoco.mj_jacSite(m, d, j1, None, s1)
            mujoco.mj_jacSite(m, d, j2, None, s2)
            rows.append((j1 - j2)[:2])
        return np.vstack(rows)

    def state(self, x) -> np.ndarray:
        """MuJoCo's full physics state from a bondleg state: the crank rate given, the other
        joint rates solved from the closures' Jacobian (MuJoCo's own), so the loops stay shut."""
        mujoco, m, d = self.mj, self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.qpos_of(x)
        mujoco.mj_forward(m, d)
        C = self.loop_jacobian()
        w = float(x[self.case.state_names.index("crank_omega")])
        iz = self.dofadr["Z"]
        rest = [i for i in range(m.nv) if i != iz]
        v_rest = np.linalg.lstsq(C[:, rest], -C[:, iz] * w, rcond=None)[0]
        qv = np.zeros(m.nv)
        qv[iz] = w
        qv[rest] = v_rest
        d.qvel[:] = qv
        mujoco.mj_forward(m, d)
        s = np.empty(self.nstate)
        mujoco.mj_getState(m, d, s, self.spec)
        return s

    def compared(self, rolled) -> np.ndarray:
        """The crank angle from rollout states (..., nstep, nstate): shape (..., nstep, 1)."""
        q = rolled[..., 1:1 + self.model.nq]
        return (q[..., self.qadr["Z"]] + self.case.ref_angles0["crank_theta"])[..., None]

    def loop_gap(self, rolled, every: int = 10) -> float:
        """Largest distance (m) between the two sides of a closure, every `every`-th state."""
        mujoco, m, d = self.mj, self.model, self.data
        q = np.asarray(rolled)[..., 1:1 + m.nq].reshape(-1, m.nq)
        gap = 0.0
        for row in q[::every]:
            d.qpos[:] = row
            mujoco.mj_kinematics(m, d)
            for s1, s2 in self.site_pairs:
                gap = max(gap, float(np.linalg.norm(d.site_xpos[s1] - d.site_xpos[s2])))
        return gap


class JansenCase:
    """Jansen's linkage as ``bench_mujoco`` compares it (the interface of
    :class:`benchmarks.mujoco_leg.LegCase`)."""

    name = "jansen"
    title = f"Jansen's linkage (from rest, {T_END:g} s)"
    angle_names = ("crank",)
    validation_steps = VALIDATION_STEPS
    solref_steps = SOLREF_STEPS
    refsafe = False
    mujoco_setup = (f"RK4, 7 hinges and 3 rigid connects (solref {SOLREF_STEPS} dt, refsafe off, "
                    "solimp 0.9999), affine-bias motor, rollout")

    def __init__(self):
        from leg_models.examples import load_example

        mech = load_example("jansen")
        self.mechanism = mech
        self.values = dict(mech.param_values())
        self.system = mech.derive()
        self.state_names = tuple(self.system.state_names)
        init = mech.initial_state()
        self.ref_angles0 = {f"{b}_theta": float(init[f"{b}_theta"]) for b in BODIES}
        self.x0 = mech.state_vector(init, self.state_names)
        self.t_end = T_END
        self.grid = np.linspace(0.0, T_END, int(round(T_END / GRID_DT)) + 1)
        self.check_rows = (0, 15, 240, 255)
        self.ref = JansenReference(self.values)
        self._cm = self._batch = None
        self.problem = {"model": "leg_models/examples/jansen.toml", "t_end_s": T_END,
                        "grid_dt_s": GRID_DT, "batch": 256,
                        "batch_crank_theta_rad": THETA_RANGE,
                        "batch_crank_omega_rad_s": OMEGA_RANGE,
                        "compared": "crank angle (rad)",
                        "reference": "tests/mechanisms/reference.py JetLagrangian (DOP853 "
                                     "rtol 1e-12)"}

    @property
    def cm(self):
        """bondleg's compiled model of the file (compiled, or loaded from the cache, on first use)."""
        if self._cm is None:
            from codegen import compile_model

            cm = compile_model(self.system)
            if tuple(cm.state_names) != self.state_names:
                raise RuntimeError("the compiled Jansen model's states differ from the system's")
            want = np.array([self.values[k] for k in cm.param_names])
            if not np.allclose(cm.default_params(), want, rtol=1e-14, atol=0):
                raise RuntimeError("the compiled Jansen model's defaults differ from the file's")
            self._cm, self._p = cm, cm.default_params()
        return self._cm

    @property
    def p(self) -> np.ndarray:
        """The file's parameter values as the compiled model's vector."""
        _ = self.cm  # compiles, and sets _p
        return self._p

    @property
    def batch_x0(self) -> np.ndarray:
        """The batch's 256 assembled states over the grid of crank angles and rates."""
        if self._batch is None:
            mech, rows = self.mechanism, []
            for a in np.linspace(*THETA_RANGE, 16):
                for w in np.linspace(*OMEGA_RANGE, 16):
                    s = mech.assemble({"crank_theta": float(a), "crank_omega": float(w)},
                                      initial="default").states
                    rows.append(mech.state_vector(s, self.state_names))
            self._batch = np.array(rows)
        return self._batch

    def ref_angles(self, x0, t) -> np.ndarray:
        """The reference crank angle from the bondleg state `x0`: shape (len(t), 1)."""
        i, w = self.state_names.index("crank_theta"), self.state_names.index("crank_omega")
        return self.ref.crank(x0[i], x0[w], self.t_end, t)[:, None]

    def bondleg_angles(self, x) -> np.ndarray:
        """The crank angle of bondleg states ``(..., n_states)``: shape (..., 1)."""
        return x[..., self.state_names.index("crank_theta")][..., None]

    def mujoco(self, n_steps: int, tuned: bool = True, solref_steps=None, refsafe=None):
        """The MJCF linkage at ``t_end / n_steps``; ``tuned=False``: MuJoCo's default connects."""
        return MuJoCoJansen(self, n_steps, tuned=tuned,
                            solref_steps=SOLREF_STEPS if solref_steps is None else solref_steps,
                            refsafe=self.refsafe if refsafe is None else refsafe)

    def extra_calls(self, rtol: float) -> dict:
        return {}
