"""Theo Jansen's leg (leg_models/examples/jansen.toml) against its compass construction.

Kinematics: the foot S from the closed-form circle intersections of reference.jansen_points at
every crank angle. Dynamics: a minimal-coordinate Lagrangian in the crank angle with derivatives
by Taylor arithmetic (reference.JetLagrangian), solve_ivp DOP853 at rtol 1e-12.
"""

import math

import numpy as np
import pytest
import sympy as sp

from . import denominators
from .reference import JANSEN_CM, JetLagrangian, jansen_bodies, jansen_points

L = {k: v / 100 for k, v in JANSEN_CM.items()}  # metres


@pytest.fixture(scope="module")
def jansen(examples):
    return examples("jansen")


def test_the_file_has_the_published_lengths(jansen):
    pv = jansen.param_values()
    for k, v in L.items():
        assert pv[f"l{k}"] == pytest.approx(v, abs=1e-15)


def test_foot_path_matches_the_closed_form(jansen):
    nk = jansen.numeric()
    kin = jansen.kinematics
    a = jansen.assemble()
    q0 = np.array([a.coordinates[c.name] for c in kin.coordinates])
    sw = nk.sweep(q0, kin.coord_index["crank_theta"], [], n=720)
    assert sw.complete
    phi = sw.values
    ref = np.array(jansen_points(phi, L, np)["S"]).T
    # the foot from the mechanism's own kinematics ...
    foot = np.array([nk.point("lower", "S", q) for q in sw.q])
    # ... and from the output expressions of its derived system
    system = jansen.derive()
    syms = [sp.Symbol(c.name, real=True) for c in kin.coordinates]
    pv = jansen.param_values()
    f = sp.lambdify(syms, [system.outputs["foot_x"].xreplace(
        {p: pv[p.name] for p in system.params}), system.outputs["foot_y"].xreplace(
        {p: pv[p.name] for p in system.params})], "numpy")
    out = np.array([f(*q) for q in sw.q], dtype=float)
    e1 = np.max(np.abs(foot - ref))
    e2 = np.max(np.abs(out - ref))
    assert e1 < 1e-13 and e2 < 1e-13, (e1, e2)  # measured 1.5e-15 m (the issue asks 1e-9 m)
    # every loop closed along the way
    assert max(np.max(np.abs(nk.phi(q))) for q in sw.q) < 1e-13
    # Jansen's gait: a flat stance, the foot's path spans about 0.68 m by 0.22 m
    span = foot.max(0) - foot.min(0)
    assert 0.6 < span[0] < 0.75 and 0.18 < span[1] < 0.26


def test_jansen_denominators(jansen):
    rep = denominators.check(jansen, jansen.derive(), n=720)
    assert len(rep.denominators) == 3  # one loop determinant per dyad
    assert not rep.bad, rep.bad


@pytest.mark.slow
def test_jansen_dynamics_matches_the_lagrangian(jansen):
    from codegen import compile_model

    cm = compile_model(jansen.derive())  # about a minute to generate the first time
    x0 = jansen.state_vector(jansen.initial_state(), cm.state_names)
    t = np.linspace(0.0, 3.0, 301)
    res = cm.simulate(x0, t, rtol=1e-12, atol=1e-13, outputs=True)
    assert res.success, res.message
    pv = jansen.param_values()
    ref = JetLagrangian(lambda phi, lib: jansen_bodies(L, pv["rho"], phi, lib)[0], pv["g"],
                        lambda p, pd: pv["tau0"] - pv["c_motor"] * pd)
    z = ref.solve([0.0, 0.0], t)
    crank = res.x[:, cm.state_index["crank_theta"]]
    err = np.max(np.abs(crank - z[:, 0]))
    assert (crank[-1] - crank[0]) / (2 * math.pi) > 4
    assert err < 1e-9, err  # measured: 2.0e-11 rad over 4.5 revolutions
    # the foot output along the simulated motion against the compass construction
    foot = res.y[:, [cm.output_names.index("foot_x"), cm.output_names.index("foot_y")]]
    ref_foot = np.array(jansen_points(crank, L, np)["S"]).T
    assert np.max(np.abs(foot - ref_foot)) < 2e-10  # measured 2.6e-12 m


def test_the_hold_on_jansen_keeps_only_the_dyad_determinants(jansen):
    # three 2x2 blocks (one per dyad) in the block-triangular solve of J_D^-1 Phi
    rep = denominators.check(jansen, jansen.derive(hold=2.0), n=360)
    assert not rep.bad, rep.bad
    bases = {d.lstrip("-").replace(" ", "") for d in rep.denominators}
    assert len(rep.denominators) <= 6 and all("sin" in d for d in bases)
