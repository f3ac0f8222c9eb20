"""Independent reference of the Linkage Leg: ``sympy.physics.mechanics`` (Kane) and ``solve_ivp``.

This module is the yardstick the bond-graph leg is checked against, so it shares **nothing** with
the project: it imports only the standard library, numpy, sympy and scipy (a test checks this with
``ast`` and by running it with ``bondgraph``, ``codegen``, ``leg_models``, ``reduction`` and
``bondleg`` blocked).  It reads the parameter JSON files itself, converts their units itself from
the field-name suffixes, solves the touchdown hip angle itself (least squares, as
``leg_models/params/README.md`` describes), and builds its own initial states, gains, hip inertia,
toe anchor and hip-torque replay table.

Model
-----
Minimal coordinates ``q = (x, y, th1, th2)``: the hip O0 (robot body) position and the hip and
knee angles; speeds ``qd = dq/dt``.  The four-bar is a parallelogram, so the foot turns with the
thigh (absolute angle th1) and the tendon with the tibia (absolute angle th1 + th2); no loop
constraint is needed.  Kane's method (projection on the partial velocities) gives::

    M(q, p) qdd = F(q, qd, p, u)

Bodies (``u(a) = (cos a, sin a)``)::

    robot   particle mrobot at O0 (pitch held fixed, so torques on it do no work)
    thigh   m1, I1, centre O0 + a1/2 u(th1)
    tibia   m2, I2, centre O1 + a4/2 u(th1+th2),      O1 = O0 + a1 u(th1)
    foot    m3, I3, centre O3 - x3 u(th1),            O3 = O1 + a4 u(th1+th2) + a5 u(th1)
    tendon  m4, I4, centre O4 + a8/2 u(th1+th2),      O4 = O0 + a3 u(th1)

Loads: gravity ``-m g`` along -y on every body.  Stance adds the knee torque
``tau_k = -k_knee (th2 - th2_rest)`` (on the tibia, ``-tau_k`` on the thigh) and the toe force
``F = -k_ground (toe - toe_td) - c_ground d(toe)/dt`` in x and y.  Swing adds the hip torque::

    tau_h = J_hip (kp (th_td - th1) - kd dth1/dt) + u_scale u_hip(t)

on the thigh (reaction on the pitch-fixed body); ``u_hip(t)`` is a piecewise-linear table, held
constant outside it (the open-loop replay of a recorded torque).

Parameter files
---------------
Every numeric field name ends in its unit (``_deg`` degrees, ``_deg_s`` degrees per second,
``_N_m_per_deg`` newton metres per degree, SI otherwise); :data:`UNIT_SUFFIXES` holds the factors
to SI with angles in radians.  The touchdown hip angle ``th1`` minimises
``|toe(th1, th2_td) - O0 - toe_from_hip|^2`` (``scipy.optimize.least_squares``); the hip starts at
``toe_touchdown - (toe - O0)``, the ground is the line ``y = toe_touchdown[1]``.  A swing started
"as after lift-off" (the start of a full step) has the hip at ``x = 0`` and at the height that
puts the toe on the ground line.

All masses, inertias, lengths, gains and spring constants are symbols; the lambdified functions
take the parameter vector ``p`` (order :data:`PARAM_NAMES`) so any of them can be set to zero.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me
from scipy.integrate import solve_ivp

from tests.reference.leg_cases import CASE_DIR, UNIT_SUFFIXES, Case, read_case

__all__ = [
    "PARAM_NAMES",
    "ZEROABLE",
    "PHASES",
    "UNIT_SUFFIXES",
    "CASE_DIR",
    "Case",
    "read_case",
    "ReferenceResult",
    "StepResult",
    "derive_equations",
    "mass_matrix_and_forcing",
    "param_vector",
    "hip_inertia",
    "ground_force",
    "toe_position",
    "hip_torque",
    "energy",
    "loop_points",
    "is_singular",
    "hip_torque_table",
    "simulate",
    "simulate_step",
    "sweep_cost",
    "summary",
]

PHASES = ("stance", "swing")

#: Order of the parameter vector ``p``.
PARAM_NAMES: tuple[str, ...] = (
    "a1", "a2", "a3", "a4", "a5", "a6", "a7", "a8", "x3",
    "m1", "m2", "m3", "m4", "mrobot",
    "I1", "I2", "I3", "I4",
    "g",
    "k_knee", "th2_rest", "k_ground", "c_ground", "toe_x", "toe_y",
    "J_hip", "kp", "kd", "th_td", "u_scale",
)
#: The elements the step-1 study may remove (plus I1, I2 for completeness).
ZEROABLE = ("m1", "m2", "m3", "m4", "mrobot", "I1", "I2", "I3", "I4")

_SINGULAR_RTOL = 1e-12


# ----------------------------------------------------------------------------------------------
# Symbolic derivation
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Derived:
    """Symbolic equations of one phase, in plain symbols ``q``, ``qd``, ``p`` and ``u``."""

    phase: str
    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
    u: sp.Symbol
    M: sp.Matrix
    F: sp.Matrix
    kinetic: sp.Expr
    gravity: sp.Expr
    knee_spring: sp.Expr
    ground_spring: sp.Expr
    ground_force: sp.Matrix   # (Fx, Fy) at the toe
    hip_torque: sp.Expr
    toe: sp.Matrix            # toe O3 position
    O5_tendon: sp.Matrix      # O4 + a8 u(th1+th2)
    O5_foot: sp.Matrix        # O2 - a6 u(th1)
    J_hip: sp.Expr            # sum I_k + m_k |G_k - O0|^2

    def __repr__(self) -> str:
        return f"_Derived(phase={self.phase!r}, M {self.M.shape}, F {self.F.shape})"


@functools.lru_cache(maxsize=None)
def derive_equations(phase: str) -> _Derived:
    """Derive ``M qdd = F`` and the energy terms of one phase with :class:`KanesMethod`.

    Returns sympy objects (cached per phase).
    """
    if phase not in PHASES:
        raise ValueError(f"`phase`: expected one of {PHASES}, found {phase!r}")
    P = dict(zip(PARAM_NAMES, sp.symbols(PARAM_NAMES, real=True), strict=True))
    a1, a3, a4, a5, a6, a8, x3 = (P[k] for k in ("a1", "a3", "a4", "a5", "a6", "a8", "x3"))
    g = P["g"]
    u_hip = sp.Symbol("u_hip", real=True)

    xq, yq, th1, th2 = me.dynamicsymbols("x y th1 th2")
    ux, uy, w1, w2 = me.dynamicsymbols("ux uy w1 w2")
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (th1, N.z))   # thigh and foot
    B = A.orientnew("B", "Axis", (th2, A.z))   # tibia and tendon
    A.set_ang_vel(N, w1 * N.z)
    B.set_ang_vel(A, w2 * A.z)

    O = me.Point("O")
    O.set_vel(N, 0)
    O0 = O.locatenew("O0", xq * N.x + yq * N.y)
    O0.set_vel(N, ux * N.x + uy * N.y)
    O1 = O0.locatenew("O1", a1 * A.x)
    O2 = O1.locatenew("O2", a4 * B.x)
    O3 = O2.locatenew("O3", a5 * A.x)
    O4 = O0.locatenew("O4", a3 * A.x)
    G1 = O0.locatenew("G1", a1 / 2 * A.x)
    G2 = O1.locatenew("G2", a4 / 2 * B.x)
    G3 = O3.locatenew("G3", -x3 * A.x)
    G4 = O4.locatenew("G4", a8 / 2 * B.x)
    for pt, base, frame in ((O1, O0, A), (O2, O1, B), (O3, O2, A), (O4, O0, A),
                            (G1, O0, A), (G2, O1, B), (G3, O3, A), (G4, O4, B)):
        pt.v2pt_theory(base, N, frame)

    robot = me.Particle("robot", O0, P["mrobot"])
    links = [
        me.RigidBody("thigh", G1, A, P["m1"], (me.inertia(A, 0, 0, P["I1"]), G1)),
        me.RigidBody("tibia", G2, B, P["m2"], (me.inertia(B, 0, 0, P["I2"]), G2)),
        me.RigidBody("foot", G3, A, P["m3"], (me.inertia(A, 0, 0, P["I3"]), G3)),
        me.RigidBody("tendon", G4, B, P["m4"], (me.inertia(B, 0, 0, P["I4"]), G4)),
    ]
    bodies = [robot] + links
    centres = [O0, G1, G2, G3, G4]
    mass_names = ["mrobot", "m1", "m2", "m3", "m4"]

    loads: list[tuple[Any, me.Vector]] = [(pt, -P[m] * g * N.y) for pt, m in zip(centres, mass_names, strict=True)]

    toe_pos = O3.pos_from(O)
    toe_vel = O3.vel(N)
    tau_knee = -P["k_knee"] * (th2 - P["th2_rest"])
    Fx = -P["k_ground"] * (toe_pos.dot(N.x) - P["toe_x"]) - P["c_ground"] * toe_vel.dot(N.x)
    Fy = -P["k_ground"] * (toe_pos.dot(N.y) - P["toe_y"]) - P["c_ground"] * toe_vel.dot(N.y)
    tau_hip = P["J_hip"] * (P["kp"] * (P["th_td"] - th1) - P["kd"] * w1) + P["u_scale"] * u_hip
    if phase == "stance":
        # knee spring between thigh (A) and tibia (B); toe held to its touchdown point
        loads += [(B, tau_knee * N.z), (A, -tau_knee * N.z), (O3, Fx * N.x + Fy * N.y)]
    else:
        # hip torque on the thigh; its reaction acts on the body, whose pitch is held fixed
        loads += [(A, tau_hip * N.z)]

    kdes = [xq.diff() - ux, yq.diff() - uy, th1.diff() - w1, th2.diff() - w2]
    km = me.KanesMethod(N, q_ind=[xq, yq, th1, th2], u_ind=[ux, uy, w1, w2], kd_eqs=kdes)
    km.kanes_equations(bodies, loads)
    M_dyn = km.mass_matrix
    F_dyn = km.forcing

    qs = sp.symbols("x y th1 th2", real=True)
    qds = sp.symbols("dx dy dth1 dth2", real=True)
    sub = dict(zip([xq, yq, th1, th2], qs, strict=True)) | dict(zip([ux, uy, w1, w2], qds, strict=True))
    sub_d = {v.diff(): s for v, s in zip([xq, yq, th1, th2], qds, strict=True)}

    def plain(expr):
        return me.msubs(expr, sub_d, sub)

    kinetic = sum(b.kinetic_energy(N) for b in bodies)
    gravity = sum(P[m] * g * pt.pos_from(O).dot(N.y) for pt, m in zip(centres, mass_names, strict=True))
    knee_spring = P["k_knee"] * (th2 - P["th2_rest"]) ** 2 / 2
    ground_spring = P["k_ground"] * ((toe_pos.dot(N.x) - P["toe_x"]) ** 2
                                     + (toe_pos.dot(N.y) - P["toe_y"]) ** 2) / 2
    J = sum(P[f"I{i}"] + P[f"m{i}"] * G.pos_from(O0).magnitude() ** 2
            for i, G in zip((1, 2, 3, 4), (G1, G2, G3, G4), strict=True))
    O2pos = O2.pos_from(O)
    O5_tendon = O4.pos_from(O) + a8 * B.x
    O5_foot = O2pos - a6 * A.x

    def vec2(v):
        return sp.Matrix([plain(v.dot(N.x)), plain(v.dot(N.y))])

    out = _Derived(
        phase=phase, q=qs, qd=qds, p=tuple(P[k] for k in PARAM_NAMES), u=u_hip,
        M=sp.Matrix(plain(M_dyn)), F=sp.Matrix(plain(F_dyn)),
        kinetic=plain(kinetic), gravity=plain(gravity),
        knee_spring=plain(knee_spring), ground_spring=plain(ground_spring),
        ground_force=sp.Matrix([plain(Fx), plain(Fy)]), hip_torque=plain(tau_hip),
        toe=vec2(toe_pos), O5_tendon=vec2(O5_tendon), O5_foot=vec2(O5_foot),
        J_hip=sp.simplify(plain(J)),
    )
    allowed = set(qs) | set(qds) | set(out.p) | {u_hip}
    leftover = (out.M.free_symbols | out.F.free_symbols) - allowed
    if leftover or out.F.atoms(sp.Derivative) or out.F.atoms(sp.core.function.AppliedUndef):
        raise RuntimeError(f"reference derivation left unexpected terms: {leftover}")
    return out


# ----------------------------------------------------------------------------------------------
# Numerical functions
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Compiled:
    M: Callable
    F: Callable
    energy: Callable
    ground_force: Callable
    hip_torque: Callable
    J_hip: Callable
    loop: Callable
    toe: Callable


@functools.lru_cache(maxsize=None)
def _compile(phase: str) -> _Compiled:
    d = derive_equations(phase)
    q, qd, p = list(d.q), list(d.qd), list(d.p)

    def lam(args, expr):
        return sp.lambdify(args, expr, modules="numpy", cse=True)

    return _Compiled(
        M=lam([q, p], d.M),
        F=lam([q, qd, p, d.u], d.F),
        energy=lam([q, qd, p], [d.kinetic, d.gravity, d.knee_spring, d.ground_spring]),
        ground_force=lam([q, qd, p], d.ground_force),
        hip_torque=lam([q, qd, p, d.u], d.hip_torque),
        J_hip=lam([q, p], d.J_hip),
        loop=lam([q, p], [d.O5_tendon, d.O5_foot]),
        toe=lam([q, p], d.toe),
    )


def hip_inertia(q: Sequence[float], p: Sequence[float]) -> float:
    """Moment of inertia of the four links about O0 (parallel axis) at ``q``, from the sympy model."""
    return float(_compile("swing").J_hip(list(q), list(p)))


def param_vector(case: int | str | Path | Case = 3, phase: str = "stance",
                 zero: Sequence[str] = (), overrides: Mapping[str, float] | None = None,
                 j_hip: float | None = None, hip: str = "closed") -> np.ndarray:
    """Parameter vector ``p`` (order :data:`PARAM_NAMES`) for a case and phase.

    Parameters
    ----------
    zero : sequence of str
        Names in :data:`PARAM_NAMES` to set to 0 (``'m1'`` removes the thigh's translational
        inertia and its weight; ``'I3'`` the foot's rotational inertia; ``'c_ground'`` the damper).
    overrides : mapping
        ``{name: value}`` applied before ``zero``.
    j_hip : float, optional
        Swing hip-law inertia.  By default the leg's own moment of inertia about O0 at the swing
        initial state, with the zeroed elements removed (the closed-loop variant).
    hip : {'closed', 'replay'}
        Swing only.  ``'replay'``: no feedback (``kp = kd = 0``) and
        ``u_scale = J(zeroed) / J(full)``, both hip inertias at the swing initial state, so the
        input table (the full leg's recorded torque) is scaled by the ratio of hip inertias.
    """
    c = read_case(case)
    if phase not in PHASES:
        raise ValueError(f"`phase`: expected one of {PHASES}, found {phase!r}")
    if hip not in ("closed", "replay"):
        raise ValueError(f"`hip`: expected 'closed' or 'replay', found {hip!r}")
    values = {k: 0.0 for k in PARAM_NAMES} | dict(c.values)
    values.update(th2_rest=c.stance_th2, toe_x=c.toe_anchor[0], toe_y=c.toe_anchor[1],
                  kp=c.kp, kd=c.kd, th_td=c.th_td, u_scale=1.0)
    for name, v in dict(overrides or {}).items():
        if name not in values:
            raise ValueError(f"`overrides`: unknown parameter {name!r}; expected one of {PARAM_NAMES}")
        values[name] = float(v)
    full = np.array([values[k] for k in PARAM_NAMES], dtype=float)
    for name in zero:
        if name not in values:
            raise ValueError(f"`zero`: unknown parameter {name!r}; expected one of {PARAM_NAMES}")
        values[name] = 0.0
    p = np.array([values[k] for k in PARAM_NAMES], dtype=float)
    q_sw, _ = c.swing_state("file")
    ij = PARAM_NAMES.index("J_hip")
    if phase == "stance":
        for k in ("J_hip", "kp", "kd"):
            p[PARAM_NAMES.index(k)] = 0.0
    elif hip == "replay":
        p[PARAM_NAMES.index("kp")] = p[PARAM_NAMES.index("kd")] = 0.0
        p[ij] = 0.0
        p[PARAM_NAMES.index("u_scale")] = hip_inertia(q_sw, p) / hip_inertia(q_sw, full)
    elif j_hip is not None:
        p[ij] = float(j_hip)
    elif overrides is None or "J_hip" not in overrides:
        p[ij] = hip_inertia(q_sw, p)
    return p


def mass_matrix_and_forcing(phase: str, case: int | str | Path | Case | None = None,
                            ) -> tuple[Callable, Callable]:
    """Fast lambdified ``M(q, p)`` and ``F(q, qd, p, u=0)`` of one phase: ``M qdd = F``.

    If ``case`` is given, ``p`` defaults to ``param_vector(case, phase)``.
    """
    c = _compile(phase)
    p_default = None if case is None else param_vector(case, phase)

    def M_fn(q, p=p_default):
        return np.asarray(c.M(q, p), dtype=float)

    def F_fn(q, qd, p=p_default, u=0.0):
        return np.asarray(c.F(q, qd, p, u), dtype=float).reshape(-1)

    M_fn.__doc__ = f"Mass matrix of the {phase} phase; q = (x, y, th1, th2), p in PARAM_NAMES order."
    F_fn.__doc__ = f"Forcing of the {phase} phase; M qdd = F."
    return M_fn, F_fn


def ground_force(q, qd, p) -> np.ndarray:
    """Toe force ``(Fx, Fy)`` of the stance ground model, shape (2,)."""
    return np.asarray(_compile("stance").ground_force(q, qd, p), dtype=float).reshape(-1)


def toe_position(q, p) -> np.ndarray:
    """World position of the toe O3, shape (2,) or (n, 2)."""
    q2 = np.atleast_2d(q)
    fn = _compile("stance").toe
    out = np.array([np.asarray(fn(a, p), dtype=float).reshape(-1) for a in q2])
    return out[0] if np.ndim(q) == 1 else out


def hip_torque(q, qd, p, u=0.0) -> np.ndarray:
    """Swing hip torque ``J_hip (kp (th_td - th1) - kd dth1) + u_scale u`` along a trajectory."""
    q2, qd2 = np.atleast_2d(q), np.atleast_2d(qd)
    uu = np.broadcast_to(np.asarray(u, dtype=float), (len(q2),))
    fn = _compile("swing").hip_torque
    return np.array([float(fn(a, b, p, w)) for a, b, w in zip(q2, qd2, uu, strict=True)])


def energy(q, qd, p, phase: str = "stance") -> dict[str, np.ndarray]:
    """Energy terms along a trajectory (J).

    Returns ``kinetic``, ``gravity`` (``sum m g y``), ``knee_spring``, ``ground_spring`` and
    ``total``.  In swing the springs are inactive and reported as 0.
    """
    q2, qd2 = np.atleast_2d(q), np.atleast_2d(qd)
    fn = _compile(phase).energy
    parts = np.array([[float(v) for v in fn(a, b, p)] for a, b in zip(q2, qd2, strict=True)])
    if phase == "swing":
        parts[:, 2:] = 0.0
    out = dict(zip(("kinetic", "gravity", "knee_spring", "ground_spring"), parts.T, strict=True))
    out["total"] = parts.sum(axis=1)
    return out


def loop_points(q, p) -> tuple[np.ndarray, np.ndarray]:
    """O5 computed through the tendon (``O4 + a8 u(th1+th2)``) and through the foot
    (``O2 - a6 u(th1)``); equal when the four-bar is a parallelogram.  Each shape (2,) or (n, 2).
    """
    q2 = np.atleast_2d(q)
    fn = _compile("stance").loop
    pts = np.array([[np.asarray(v, dtype=float).reshape(-1) for v in fn(a, p)] for a in q2])
    a, b = pts[:, 0, :], pts[:, 1, :]
    return (a[0], b[0]) if np.ndim(q) == 1 else (a, b)


def is_singular(M: np.ndarray) -> tuple[bool, str]:
    """Is M not symmetric positive definite (smallest eigenvalue <= 1e-12 x largest diagonal)?"""
    if not np.all(np.isfinite(M)):
        return True, "mass matrix has non-finite entries"
    scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    if ev[0] <= _SINGULAR_RTOL * scale:
        return True, (f"mass matrix is singular: smallest eigenvalue {ev[0]:.3g} <= "
                      f"{_SINGULAR_RTOL:g} x largest diagonal entry {scale:.3g}")
    return False, ""


# ----------------------------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReferenceResult:
    """One reference simulation.

    ``status`` is ``'ok'``, ``'singular'`` (M not positive definite at the initial state: nothing
    integrated), ``'no_liftoff'`` (stance reached ``t_end`` before lift-off), ``'no_touchdown'``
    (a swing asked to stop at touchdown did not reach it) or ``'failed'``.  ``t_liftoff`` (stance)
    and ``t_touchdown`` (swing) are the event times.
    """

    phase: str
    case: str
    status: str
    message: str
    t: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)         # shape (n, 4): x, y, th1, th2
    qd: np.ndarray = field(repr=False)
    p: np.ndarray = field(repr=False)
    zero: tuple[str, ...] = ()
    t_liftoff: float | None = None
    t_touchdown: float | None = None
    j_hip: float = float("nan")
    nfev: int = 0
    sol: Any = field(default=None, repr=False, compare=False)
    table: tuple | None = field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        span = f"t=[{self.t[0]:.4g}, {self.t[-1]:.4g}] ({len(self.t)} pts)" if len(self.t) else "t=[]"
        lo = f", t_liftoff={self.t_liftoff:.5g}" if self.t_liftoff is not None else ""
        lo += f", t_touchdown={self.t_touchdown:.5g}" if self.t_touchdown is not None else ""
        return (f"ReferenceResult({self.phase} {self.case}, zero={self.zero}, status={self.status!r}, "
                f"{span}{lo}, J_hip={self.j_hip:.5g}, nfev={self.nfev})")

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Dense-output ``(q, qd)`` at times ``t`` (shape (n, 4) each)."""
        z = self.sol(np.atleast_1d(t))
        return z[:4].T, z[4:].T

    def u(self, t) -> np.ndarray:
        """The replayed input ``u_hip(t)`` (0 without a table)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.table is None:
            return np.zeros_like(t)
        return np.interp(t, self.table[0], self.table[1])


def _grid(t0: float, t1: float, dt: float) -> np.ndarray:
    n = int(round((t1 - t0) / dt))
    return t0 + dt * np.arange(n + 1)


def _torque_table(c: Case, dt: float, rtol: float, atol: float) -> tuple[np.ndarray, np.ndarray]:
    te = _grid(0.0, c.swing_duration, dt)
    r = simulate("swing", c, hip="closed", rtol=rtol, atol=atol, t_eval=te)
    if r.status != "ok":
        raise RuntimeError(f"the full leg's swing failed: {r.message}")
    return r.t.copy(), hip_torque(r.q, r.qd, r.p)


@functools.lru_cache(maxsize=8)
def _cached_table(case, dt: float, rtol: float, atol: float) -> tuple[np.ndarray, np.ndarray]:
    return _torque_table(read_case(case), dt, rtol, atol)


def hip_torque_table(case: int | str | Path | Case = 3, dt: float = 1e-3, rtol: float = 1e-12,
                     atol: float = 1e-13) -> tuple[np.ndarray, np.ndarray]:
    """The full leg's closed-loop swing torque ``(t_k, tau_k)``, ``t_k = k dt``, for the replay.

    Sampled from this module's own closed-loop swing at ``rtol``/``atol`` (cached for the
    shipped cases); replayed by linear interpolation, held constant outside.
    """
    if isinstance(case, Case):
        return _torque_table(case, float(dt), float(rtol), float(atol))
    return _cached_table(case, float(dt), float(rtol), float(atol))


def simulate(phase: str, case: int | str | Path | Case = 3, *, t_end: float | None = None,
             rtol: float = 1e-12, atol: float = 1e-13, zero: Sequence[str] = (),
             overrides: Mapping[str, float] | None = None, j_hip: float | None = None,
             hip: str = "closed", table: tuple | None = None, start: str = "liftoff",
             q0: Sequence[float] | None = None, qd0: Sequence[float] | None = None,
             t0: float = 0.0, p: np.ndarray | None = None, liftoff: bool = True,
             touchdown: bool = False, method: str = "DOP853",
             t_eval: Sequence[float] | None = None, max_step: float = np.inf) -> ReferenceResult:
    """Simulate one phase with ``scipy.integrate.solve_ivp``.

    Parameters
    ----------
    phase : {'stance', 'swing'}
    case : 1, 2, 3, a path or a :class:`Case`
    t_end : float, optional
        Stance: the cap (default the file's ``t_max_s``); swing: the end (default the file's
        ``duration_s``).
    zero, overrides, j_hip, hip : see :func:`param_vector`.
    table : (times, values), optional
        The replayed hip torque (swing, ``hip='replay'``); default :func:`hip_torque_table`.
    start : {'liftoff', 'file'}
        Swing initial hip position (see :meth:`Case.swing_state`); the joint motion does not
        depend on it.
    q0, qd0, t0, p : optional
        Start elsewhere, or with an explicit parameter vector.
    liftoff : bool
        Stance: stop at lift-off, when the vertical toe force Fy, after it has become positive,
        crosses zero downwards.  False: integrate to ``t_end``.
    touchdown : bool
        Swing: stop when the toe falls through the ground line.
    method : str
        solve_ivp method; ``'Radau'`` for stiff combinations.
    """
    c = read_case(case)
    if p is None:
        p = param_vector(c, phase, zero=zero, overrides=overrides, j_hip=j_hip, hip=hip)
    p = np.asarray(p, dtype=float)
    fn = _compile(phase)
    jh = float(p[PARAM_NAMES.index("J_hip")])
    if q0 is None or qd0 is None:
        sq, sqd = c.stance_state() if phase == "stance" else c.swing_state(start)
        q0 = sq if q0 is None else q0
        qd0 = sqd if qd0 is None else qd0
    if t_end is None:
        t_end = t0 + (c.stance_t_max if phase == "stance" else c.swing_duration)
    if phase == "swing" and hip == "replay" and table is None:
        table = hip_torque_table(c)
    if table is not None:
        tt, tv = (np.asarray(a, dtype=float).reshape(-1) for a in table)
        table = (tt, tv)
    z0 = np.array(list(q0) + list(qd0), dtype=float)
    empty = np.empty((0, 4))
    no_t = np.empty(0)

    def result(status, message, t=no_t, q=empty, qd=empty, t_lo=None, t_td=None, nfev=0, sol=None):
        return ReferenceResult(phase=phase, case=c.name, status=status, message=message, t=t, q=q,
                               qd=qd, p=p, zero=tuple(zero), t_liftoff=t_lo, t_touchdown=t_td,
                               j_hip=jh, nfev=nfev, sol=sol, table=table)

    singular, why = is_singular(np.asarray(fn.M(z0[:4], p), dtype=float))
    if singular:
        return result("singular", f"zero={tuple(zero)}: {why}; the phase cannot be simulated")

    def u_of(t):
        return 0.0 if table is None else float(np.interp(t, table[0], table[1]))

    def rhs(t, z):
        q, qd = z[:4], z[4:]
        qdd = np.linalg.solve(np.asarray(fn.M(q, p), dtype=float),
                              np.asarray(fn.F(q, qd, p, u_of(t)), dtype=float).reshape(-1))
        return np.concatenate([qd, qdd])

    def fy(t, z):
        return float(ground_force(z[:4], z[4:], p)[1])

    def toe_y(t, z):
        return float(np.asarray(fn.toe(z[:4], p), dtype=float).reshape(-1)[1]) - c.ground_y

    opts = dict(method=method, rtol=rtol, atol=atol, dense_output=True, max_step=max_step)
    segments = []
    nfev = 0
    ts = float(t0)
    t_lo = t_td = None
    try:
        if phase == "stance" and liftoff:
            # Arm the lift-off event only once Fy > 0 (it is 0 at touchdown when c_ground = 0).
            if not fy(ts, z0) > 0.0:
                def rising(t, z):
                    return fy(t, z) - 1e-9
                rising.terminal, rising.direction = True, 1
                seg = solve_ivp(rhs, (ts, t_end), z0, events=rising, **opts)
                segments.append(seg)
                nfev += seg.nfev
                if seg.status < 0:
                    raise RuntimeError(seg.message)
                ts, z0 = seg.t[-1], seg.y[:, -1]
            if ts < t_end:
                def lift(t, z):
                    return fy(t, z)
                lift.terminal, lift.direction = True, -1
                seg = solve_ivp(rhs, (ts, t_end), z0, events=lift, **opts)
                segments.append(seg)
                nfev += seg.nfev
                if seg.status < 0:
                    raise RuntimeError(seg.message)
                if seg.status == 1 and len(seg.t_events[0]):
                    t_lo = float(seg.t_events[0][0])
        else:
            ev = None
            if phase == "swing" and touchdown:
                def down(t, z):
                    return toe_y(t, z)
                down.terminal, down.direction = True, -1
                ev = down
            # a replayed table is smooth between its knots only: integrate knot to knot
            knots = [] if table is None else [k for k in table[0] if ts < k < t_end]
            for a, b in zip([ts, *knots], [*knots, t_end]):
                seg = solve_ivp(rhs, (a, b), z0, events=ev, **opts)
                segments.append(seg)
                nfev += seg.nfev
                if seg.status < 0:
                    raise RuntimeError(seg.message)
                if ev is not None and seg.status == 1:
                    t_td = float(seg.t_events[0][0])
                    break
                z0 = seg.y[:, -1]
    except (RuntimeError, np.linalg.LinAlgError) as err:
        return result("failed", f"zero={tuple(zero)}: integration failed: {err}", nfev=nfev)

    t = np.concatenate([s.t if i == 0 else s.t[1:] for i, s in enumerate(segments)])
    z = np.concatenate([s.y if i == 0 else s.y[:, 1:] for i, s in enumerate(segments)], axis=1)
    sol = _Piecewise([s.sol for s in segments], [s.t[0] for s in segments])
    if t_eval is not None:
        te = np.asarray(t_eval, dtype=float)
        te = te[te <= t[-1] + 1e-15]
        t, z = te, sol(te)
    status, msg = "ok", "ok"
    if phase == "stance" and liftoff and t_lo is None:
        status, msg = "no_liftoff", f"no lift-off before t_end = {t_end:g} s"
    if phase == "swing" and touchdown and t_td is None:
        status, msg = "no_touchdown", f"no touchdown before t_end = {t_end:g} s"
    return result(status, msg, t=t, q=z[:4].T.copy(), qd=z[4:].T.copy(), t_lo=t_lo, t_td=t_td,
                  nfev=nfev, sol=sol)


class _Piecewise:
    """Dense output over consecutive solve_ivp segments."""

    def __init__(self, sols, starts):
        self.sols, self.starts = sols, np.asarray(starts)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.sols) - 1)
        out = np.empty((8, t.size))
        for i, s in enumerate(self.sols):
            m = idx == i
            if m.any():
                out[:, m] = s(t[m])
        return out


@dataclass(frozen=True)
class StepResult:
    """A full step: swing from lift-off, touchdown, stance, lift-off (the paper's Fig. 4)."""

    swing: ReferenceResult
    stance: ReferenceResult
    t_touchdown: float
    q_touchdown: np.ndarray
    qd_touchdown: np.ndarray
    toe_anchor: np.ndarray
    t_liftoff: float | None


def simulate_step(case: int | str | Path | Case = 3, *, rtol: float = 1e-12, atol: float = 1e-13,
                  swing_t_max: float = 1.5) -> StepResult:
    """Swing (closed-loop hip law, hip starting with the toe on the ground) until the toe falls
    through the ground line, then stance: the toe anchored where it touched down, the knee
    spring at rest at the touchdown knee angle, until lift-off."""
    c = read_case(case)
    sw = simulate("swing", c, hip="closed", start="liftoff", touchdown=True, t_end=swing_t_max,
                  rtol=rtol, atol=atol)
    if sw.status != "ok":
        raise RuntimeError(f"reference step: {sw.message}")
    t_td = float(sw.t_touchdown)
    q_td, qd_td = sw.at(t_td)
    q_td, qd_td = q_td[0], qd_td[0]
    anchor = toe_position(q_td, sw.p)
    p = param_vector(c, "stance", overrides={"th2_rest": q_td[3], "toe_x": anchor[0],
                                             "toe_y": anchor[1]})
    st = simulate("stance", c, p=p, q0=q_td, qd0=qd_td, t0=t_td, t_end=t_td + 1.0,
                  rtol=rtol, atol=atol)
    return StepResult(swing=sw, stance=st, t_touchdown=t_td, q_touchdown=q_td, qd_touchdown=qd_td,
                      toe_anchor=anchor, t_liftoff=st.t_liftoff)


def sweep_cost(run: ReferenceResult, base: ReferenceResult, t: np.ndarray) -> float:
    """The study's step-1 cost ``sum_k (deg(th1 - th1_0))^2 + (deg(th2 - th2_0))^2`` on ``t``."""
    a, _ = base.at(t)
    b, _ = run.at(t)
    d = np.degrees(b[:, 2:] - a[:, 2:])
    return float(np.sum(d * d))


def summary(res: ReferenceResult) -> dict[str, float]:
    """Headline numbers of a run (angles in deg, lengths in m)."""
    th1, th2 = np.degrees(res.q[:, 2]), np.degrees(res.q[:, 3])
    x, y = res.q[:, 0], res.q[:, 1]
    out = {
        "duration": float(res.t[-1] - res.t[0]),
        "hip_start": th1[0], "hip_end": th1[-1], "hip_min": th1.min(), "hip_max": th1.max(),
        "knee_start": th2[0], "knee_end": th2[-1], "knee_min": th2.min(), "knee_max": th2.max(),
        "x_start": x[0], "x_end": x[-1], "y_start": y[0], "y_end": y[-1],
        "y_min": y.min(), "y_max": y.max(), "j_hip": res.j_hip,
    }
    return {k: float(v) for k, v in out.items()}
