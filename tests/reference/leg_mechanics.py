"""Independent reference equations of the Linkage Leg, derived with ``sympy.physics.mechanics``.

This module does not use the bond-graph compiler at all: it is the yardstick the compiled leg
model is checked against.

Model
-----
Minimal coordinates ``q = (x, y, th1, th2)``: the hip O0 (robot body) position and the hip and
knee angles; speeds ``qd = dq/dt``.  The four-bar is a parallelogram, so the foot turns with the
thigh (absolute angle th1) and the tendon with the tibia (absolute angle th1 + th2); no loop
constraint is needed.  Kane's method (projection on the partial velocities) gives::

    M(q, p) qdd = F(q, qd, p)

Bodies (``u(a) = (cos a, sin a)``)::

    robot   particle mrobot at O0 (pitch held fixed, so torques on it do no work)
    thigh   m1, I1, centre O0 + a1/2 u(th1)
    tibia   m2, I2, centre O1 + a4/2 u(th1+th2),      O1 = O0 + a1 u(th1)
    foot    m3, I3, centre O3 - x3 u(th1),            O3 = O1 + a4 u(th1+th2) + a5 u(th1)
    tendon  m4, I4, centre O4 + a8/2 u(th1+th2),      O4 = O0 + a3 u(th1)

Loads: gravity ``-m g`` along -y on every body.  Stance adds the knee torque
``tau_k = -k_knee (th2 - th2_rest)`` (on the tibia, ``-tau_k`` on the thigh) and the toe force
``F = -k_ground (toe - toe_td) - c_ground d(toe)/dt`` in x and y.  Swing adds the hip torque
``tau_h = J_hip (kp (th_td - th1) - kd dth1/dt)`` on the thigh (reaction on the pitch-fixed body).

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

from leg_models.parameters import LegParameters, load_case

__all__ = [
    "PARAM_NAMES",
    "ZEROABLE",
    "PHASES",
    "ReferenceResult",
    "derive_equations",
    "mass_matrix_and_forcing",
    "param_vector",
    "hip_inertia",
    "ground_force",
    "energy",
    "loop_points",
    "simulate",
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
    "J_hip", "kp", "kd", "th_td",
)
#: The elements the step-1 study may remove (plus I1, I2 for completeness).
ZEROABLE = ("m1", "m2", "m3", "m4", "mrobot", "I1", "I2", "I3", "I4")

_SINGULAR_RTOL = 1e-12


# ----------------------------------------------------------------------------------------------
# Symbolic derivation
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Derived:
    """Symbolic equations of one phase, in plain symbols ``q``, ``qd`` and ``p``."""

    phase: str
    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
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
    tau_hip = P["J_hip"] * (P["kp"] * (P["th_td"] - th1) - P["kd"] * w1)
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
        phase=phase, q=qs, qd=qds, p=tuple(P[k] for k in PARAM_NAMES),
        M=sp.Matrix(plain(M_dyn)), F=sp.Matrix(plain(F_dyn)),
        kinetic=plain(kinetic), gravity=plain(gravity),
        knee_spring=plain(knee_spring), ground_spring=plain(ground_spring),
        ground_force=sp.Matrix([plain(Fx), plain(Fy)]), hip_torque=plain(tau_hip),
        toe=vec2(toe_pos), O5_tendon=vec2(O5_tendon), O5_foot=vec2(O5_foot),
        J_hip=sp.simplify(plain(J)),
    )
    leftover = (out.M.free_symbols | out.F.free_symbols) - set(qs) - set(qds) - set(out.p)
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
        F=lam([q, qd, p], d.F),
        energy=lam([q, qd, p], [d.kinetic, d.gravity, d.knee_spring, d.ground_spring]),
        ground_force=lam([q, qd, p], d.ground_force),
        hip_torque=lam([q, qd, p], d.hip_torque),
        J_hip=lam([q, p], d.J_hip),
        loop=lam([q, p], [d.O5_tendon, d.O5_foot]),
        toe=lam([q, p], d.toe),
    )


def _as_params(case: int | str | Path | LegParameters) -> LegParameters:
    return case if isinstance(case, LegParameters) else load_case(case)


def hip_inertia(q: Sequence[float], p: Sequence[float]) -> float:
    """Moment of inertia of the four links about O0 (parallel axis) at ``q``, from the sympy model."""
    return float(_compile("swing").J_hip(list(q), list(p)))


def param_vector(case: int | str | Path | LegParameters, phase: str = "stance",
                 zero: Sequence[str] = (), overrides: Mapping[str, float] | None = None,
                 j_hip: float | None = None) -> np.ndarray:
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
    """
    prm = _as_params(case)
    if phase not in PHASES:
        raise ValueError(f"`phase`: expected one of {PHASES}, found {phase!r}")
    values = {name: getattr(prm, name) for name in PARAM_NAMES
              if name in LegParameters.__dataclass_fields__}
    values.update(
        th2_rest=prm.stance_th2, toe_x=prm.stance_toe_touchdown[0], toe_y=prm.stance_toe_touchdown[1],
        kp=prm.hip_kp, kd=prm.hip_kd, th_td=prm.hip_th_td, J_hip=0.0,
    )
    for name, v in dict(overrides or {}).items():
        if name not in values:
            raise ValueError(f"`overrides`: unknown parameter {name!r}; expected one of {PARAM_NAMES}")
        values[name] = float(v)
    for name in zero:
        if name not in values:
            raise ValueError(f"`zero`: unknown parameter {name!r}; expected one of {PARAM_NAMES}")
        values[name] = 0.0
    p = np.array([values[k] for k in PARAM_NAMES], dtype=float)
    if j_hip is not None:
        p[PARAM_NAMES.index("J_hip")] = j_hip
    elif overrides is None or "J_hip" not in overrides:
        p[PARAM_NAMES.index("J_hip")] = hip_inertia(prm.swing_q0, p)
    return p


def mass_matrix_and_forcing(phase: str, params: int | str | Path | LegParameters | None = None,
                            ) -> tuple[Callable, Callable]:
    """Fast lambdified ``M(q, p)`` and ``F(q, qd, p)`` of one phase: ``M qdd = F``.

    Parameters
    ----------
    phase : {'stance', 'swing'}
    params : case number, path or LegParameters, optional
        If given, ``p`` becomes optional in the returned functions and defaults to
        ``param_vector(params, phase)``.

    Returns
    -------
    M_fn : callable ``(q, p) -> ndarray, shape (4, 4)``
    F_fn : callable ``(q, qd, p) -> ndarray, shape (4,)``
    """
    c = _compile(phase)
    p_default = None if params is None else param_vector(params, phase)

    def M_fn(q, p=p_default):
        return np.asarray(c.M(q, p), dtype=float)

    def F_fn(q, qd, p=p_default):
        return np.asarray(c.F(q, qd, p), dtype=float).reshape(-1)

    M_fn.__doc__ = f"Mass matrix of the {phase} phase; q = (x, y, th1, th2), p in PARAM_NAMES order."
    F_fn.__doc__ = f"Forcing of the {phase} phase; M qdd = F."
    return M_fn, F_fn


def ground_force(q, qd, p) -> np.ndarray:
    """Toe force ``(Fx, Fy)`` of the stance ground model, shape (2,)."""
    return np.asarray(_compile("stance").ground_force(q, qd, p), dtype=float).reshape(-1)


def energy(q, qd, p, phase: str = "stance") -> dict[str, np.ndarray]:
    """Energy terms along a trajectory (J).

    Parameters
    ----------
    q, qd : ndarray, shape (4,) or (n, 4)
    p : ndarray, shape (n_params,)

    Returns
    -------
    dict with ``kinetic``, ``gravity`` (``sum m g y``), ``knee_spring``, ``ground_spring`` and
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


# ----------------------------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReferenceResult:
    """One reference simulation.

    ``status`` is ``'ok'``, ``'singular'`` (M not positive definite at the initial state: nothing
    integrated), ``'no_liftoff'`` (stance reached ``t_end`` before lift-off) or ``'failed'``.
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
    j_hip: float = float("nan")
    nfev: int = 0
    sol: Any = field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        span = f"t=[{self.t[0]:.4g}, {self.t[-1]:.4g}] ({len(self.t)} pts)" if len(self.t) else "t=[]"
        lo = f", t_liftoff={self.t_liftoff:.5g}" if self.t_liftoff is not None else ""
        return (f"ReferenceResult({self.phase} {self.case}, zero={self.zero}, status={self.status!r}, "
                f"{span}{lo}, J_hip={self.j_hip:.5g}, nfev={self.nfev})")

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Dense-output ``(q, qd)`` at times ``t`` (shape (n, 4) each)."""
        z = self.sol(np.atleast_1d(t))
        return z[:4].T, z[4:].T


def _pd_check(M: np.ndarray) -> tuple[bool, str]:
    """Is M symmetric positive definite (pivots above ``_SINGULAR_RTOL`` max diag)?"""
    if not np.all(np.isfinite(M)):
        return False, "mass matrix has non-finite entries"
    scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    if ev[0] <= _SINGULAR_RTOL * scale:
        return False, (f"mass matrix is singular: smallest eigenvalue {ev[0]:.3g} <= "
                       f"{_SINGULAR_RTOL:g} x largest diagonal entry {scale:.3g}")
    return True, ""


def simulate(phase: str, case: int | str | Path | LegParameters = 3, t_end: float | None = None,
             rtol: float = 1e-10, atol: float = 1e-12, zero: Sequence[str] = (), *,
             overrides: Mapping[str, float] | None = None, j_hip: float | None = None,
             method: str = "DOP853", t_eval: Sequence[float] | None = None,
             max_step: float = np.inf) -> ReferenceResult:
    """Simulate one phase from the case's initial state with ``scipy.integrate.solve_ivp``.

    Parameters
    ----------
    phase : {'stance', 'swing'}
    case : 1, 2, 3, a path or a LegParameters
    t_end : float, optional
        Stance: the cap (default the file's ``t_max_s``); the run stops at lift-off, when the
        vertical toe force Fy, after it has become positive, crosses zero downwards.
        Swing: the duration (default the file's ``duration_s``).
    zero : sequence of str
        Parameters set to 0, e.g. ``('m1', 'I3', 'mrobot')`` (see :func:`param_vector`).
    overrides, j_hip : see :func:`param_vector`.
    method : str
        solve_ivp method; ``'Radau'`` for stiff combinations.

    Returns
    -------
    ReferenceResult
        ``t``, ``q``, ``qd`` at the solver steps (or ``t_eval``), ``t_liftoff`` for stance.
    """
    prm = _as_params(case)
    p = param_vector(prm, phase, zero=zero, overrides=overrides, j_hip=j_hip)
    c = _compile(phase)
    jh = float(p[PARAM_NAMES.index("J_hip")])
    if phase == "stance":
        q0, qd0 = prm.stance_q0, prm.stance_qd0
        t_end = prm.stance_t_max if t_end is None else float(t_end)
    else:
        q0, qd0 = prm.swing_q0, prm.swing_qd0
        t_end = prm.swing_duration if t_end is None else float(t_end)
    z0 = np.array(list(q0) + list(qd0), dtype=float)
    empty = np.empty((0, 4))
    no_t = np.empty(0)

    def result(status, message, t=no_t, q=empty, qd=empty, t_lo=None, nfev=0, sol=None):
        return ReferenceResult(phase=phase, case=prm.name, status=status, message=message, t=t, q=q,
                               qd=qd, p=p, zero=tuple(zero), t_liftoff=t_lo, j_hip=jh, nfev=nfev,
                               sol=sol)

    ok, why = _pd_check(np.asarray(c.M(q0, p), dtype=float))
    if not ok:
        return result("singular", f"zero={tuple(zero)}: {why}; the phase cannot be simulated")

    def rhs(t, z):
        q, qd = z[:4], z[4:]
        qdd = np.linalg.solve(np.asarray(c.M(q, p), dtype=float),
                              np.asarray(c.F(q, qd, p), dtype=float).reshape(-1))
        return np.concatenate([qd, qdd])

    def fy(t, z):
        return float(np.asarray(c.ground_force(z[:4], z[4:], p), dtype=float).reshape(-1)[1])

    opts = dict(method=method, rtol=rtol, atol=atol, dense_output=True, max_step=max_step)
    segments = []
    nfev = 0
    t0 = 0.0
    t_lo = None
    try:
        if phase == "stance":
            # Arm the lift-off event only once Fy > 0 (it is 0 at touchdown when c_ground = 0).
            if not fy(0.0, z0) > 0.0:
                def rising(t, z):
                    return fy(t, z) - 1e-9
                rising.terminal, rising.direction = True, 1
                seg = solve_ivp(rhs, (t0, t_end), z0, events=rising, **opts)
                segments.append(seg)
                nfev += seg.nfev
                if seg.status < 0:
                    raise RuntimeError(seg.message)
                t0, z0 = seg.t[-1], seg.y[:, -1]
            if t0 < t_end:
                def liftoff(t, z):
                    return fy(t, z)
                liftoff.terminal, liftoff.direction = True, -1
                seg = solve_ivp(rhs, (t0, t_end), z0, events=liftoff, **opts)
                segments.append(seg)
                nfev += seg.nfev
                if seg.status < 0:
                    raise RuntimeError(seg.message)
                if seg.status == 1 and len(seg.t_events[0]):
                    t_lo = float(seg.t_events[0][0])
        else:
            seg = solve_ivp(rhs, (t0, t_end), z0, **opts)
            segments.append(seg)
            nfev += seg.nfev
            if seg.status < 0:
                raise RuntimeError(seg.message)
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
    if phase == "stance" and t_lo is None:
        status, msg = "no_liftoff", f"no lift-off before t_end = {t_end:g} s"
    return result(status, msg, t=t, q=z[:4].T.copy(), qd=z[4:].T.copy(), t_lo=t_lo, nfev=nfev, sol=sol)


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

