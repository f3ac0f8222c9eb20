"""Closed kinematic chains: the loop solve divides only by the loop determinant.

Reference: a crank-rocker four-bar (ground pins A = (0, 0) and D; crank AB, coupler BC,
rocker DC, slender bars). Its velocity constraints are singular only where the coupler and the
rocker are parallel, ``sin(coupler_theta - rocker_theta) = 0`` (textbook four-bar kinematics).
An LU solve of the torn loop used to pivot on ``sin(coupler_theta)`` as well, which vanishes
at a regular configuration (coupler horizontal) and gave NaN there.
"""

import math

import numpy as np
import sympy as sp

from bondgraph import BondGraph, Se, derive
from mechanisms.rigid_body import pin_to_ground, planar_body, revolute


def fourbar():
    g = BondGraph("fourbar")
    for k, v in dict(lc=0.10, lk=0.35, lr=0.25, mc=0.5, mk=1.0, mr=0.8, gg=9.81).items():
        g.param(k, v)
    bars = {"crank": ("A", "B", "lc", "mc", "state"), "coupler": ("B", "C", "lk", "mk", "dependent"),
            "rocker": ("D", "C", "lr", "mr", "dependent")}
    for name, (p0, p1, ln, m, rot) in bars.items():
        body = planar_body({p0: ("-l/2", 0), p1: ("l/2", 0)}, geometry={"l": 1.0}, rotation=rot,
                           translation="dependent", name=name)
        g.add_submodel(body, name, params=dict(m=m, J=f"{m}*{ln}**2/12", g="gg", l=ln))
    pin_to_ground(g, "crank.A", "pinA")
    pin_to_ground(g, "rocker.D", "pinD")
    revolute(g, "crank.B", "coupler.B")
    revolute(g, "coupler.C", "rocker.C")
    w = g.flow_of("crank.J")
    g.add(Se("motor", 2.0 - 0.5 * w))
    g.bond("motor", "crank.omega")
    return g


def _denominators(exprs):
    dens = set()
    for e in exprs:
        for a in sp.preorder_traversal(e):
            if a.is_Pow and a.exp.is_negative:
                dens.add(a.base)
    return dens


def test_fourbar_divides_only_by_the_true_singularity():
    s = derive(fourbar())
    states = set(s.states)
    moving = [d for d in _denominators(list(s.M) + list(s.F)) if d.free_symbols & states]
    assert moving, "the closed loop must produce a state-dependent denominator"
    th_c, th_r = sp.Symbol("coupler_theta", real=True), sp.Symbol("rocker_theta", real=True)
    for d in moving:
        ratio = sp.simplify(d / sp.sin(th_c - th_r))
        assert not (ratio.free_symbols & states), f"denominator {d} is not a multiple of the singularity"


def _assemble(crank, A=(0.0, 0.0), D=(0.20, -0.25), lc=0.10, lk=0.35, lr=0.25):
    """Coupler and rocker angles of the crank-rocker at a crank angle (elbow branch +1)."""
    B = np.array(A) + lc * np.array([math.cos(crank), math.sin(crank)])
    d = np.array(D) - B
    L = np.hypot(*d)
    a = math.acos((lk**2 + L**2 - lr**2) / (2 * lk * L))
    th_k = math.atan2(d[1], d[0]) + a
    C = B + lk * np.array([math.cos(th_k), math.sin(th_k)])
    th_r = math.atan2(C[1] - D[1], C[0] - D[0])
    return th_k, th_r


def test_fourbar_rhs_finite_with_the_coupler_horizontal():
    # the reproduction: pins (0, 0) and (0.20, -0.25), coupler exactly horizontal
    from scipy.optimize import brentq

    crank = brentq(lambda c: _assemble(c)[0], 3.0, 3.4)
    th_k, th_r = _assemble(crank)
    assert abs(th_k) < 1e-12 and abs(math.sin(th_k - th_r)) > 0.1  # regular configuration
    s = derive(fourbar())
    vals = {str(k): v for k, v in s.param_defaults.items()}
    x = {"crank_omega": 1.3, "crank_theta": crank, "coupler_theta": 0.0, "rocker_theta": th_r}
    sub = {sym: x[sym.name] for sym in s.states}
    sub.update({p: vals[p.name] for p in s.params})
    M = np.array(s.M.xreplace(sub).evalf(), dtype=float)
    F = np.array(s.F.xreplace(sub).evalf(), dtype=float).ravel()
    assert np.all(np.isfinite(M)) and np.all(np.isfinite(F))
    xd = np.linalg.solve(M, F)
    assert np.all(np.isfinite(xd))
