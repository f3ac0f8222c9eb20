"""The crank-rocker four-bar of issue 8 and a second geometry, against a Lagrangian reference.

Reference: tests/mechanisms/reference.py (closed-form four-bar kinematics, minimal-coordinate
Lagrangian in the crank angle, solve_ivp DOP853 at rtol 1e-12). bondleg: the model file
leg_models/examples/fourbar.toml (or the same mechanism built from Python), compiled with
codegen.compile_model and integrated by its Dormand-Prince at rtol 1e-11.
"""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

from codegen import compile_model
from leg_models.examples import example_path
from mechanisms.mechanism import Body, InitialState, Joint, Mechanism, Torque

from . import denominators
from .reference import PHI, PHID, OneDofLagrangian, fourbar_bodies, wrap


def fourbar(crank=0.0, name="fourbar-parametric"):
    """The issue's four-bar built from Python, its geometry and motor as parameters.

    One compiled kernel serves every geometry (parameters are run-time arguments).
    """
    return Mechanism(
        name, parameters=dict(dx=0.30, dy=0.0, lc=0.10, lk=0.35, lr=0.25, tau0=2.0),
        ground={"A": (0, 0), "D": ("dx", "dy")},
        bodies=[Body("crank", 0.5, "slender", {"A": (0, 0), "B": ("lc", 0)}),
                Body("coupler", 1.0, "slender", {"B": (0, 0), "C": ("lk", 0)}),
                Body("rocker", 0.8, "slender", {"D": (0, 0), "C": ("lr", 0)})],
        joints=[Joint("ground.A", "crank.A"), Joint("crank.B", "coupler.B"),
                Joint("coupler.C", "rocker.C"), Joint("rocker.D", "ground.D")],
        torques=[Torque("tau0 - 0.5*crank_omega", joint="A", name="motor")],
        initial_states=[InitialState(values={"crank_theta": crank}, assembly={"C": "elbow-up"})])


GEOMETRIES = {
    "issue": dict(dx=0.30, dy=0.0, lc=0.10, lk=0.35, lr=0.25, tau0=2.0),
    "repro": dict(dx=0.20, dy=-0.25, lc=0.10, lk=0.35, lr=0.25, tau0=2.0),
    # coupler angle from -0.07 to 1.65 rad: through horizontal and vertical every revolution
    "hv": dict(dx=0.25, dy=-0.10, lc=0.15, lk=0.20, lr=0.25, tau0=5.0),
}


@pytest.fixture(scope="module")
def parametric():
    mech = fourbar()
    return mech, compile_model(mech.derive())


def run_and_compare(mech, cm, p, t_end, crank0=0.0, x0=None, sim_params=True):
    if x0 is None:
        x0 = mech.state_vector(mech.assemble({"crank_theta": crank0}, params=p,
                                             assembly={"C": "elbow-up"}).states, cm.state_names)
    t = np.linspace(0.0, t_end, 601)
    res = cm.simulate(x0, t, p=cm.params(**p) if sim_params else None, rtol=1e-12, atol=1e-13)
    assert res.success, res.message
    bodies, th = fourbar_bodies((0, 0), (p["dx"], p["dy"]), p["lc"], p["lk"], p["lr"],
                                0.5, 1.0, 0.8)
    ref = OneDofLagrangian(bodies, 9.81, p["tau0"] - 0.5 * PHID)
    z = ref.solve([crank0, 0.0], t)
    ix = cm.state_index
    err = {"crank": np.max(np.abs(res.x[:, ix["crank_theta"]] - z[:, 0]))}
    for body in ("coupler", "rocker"):
        f = sp.lambdify(PHI, th[body], "numpy")
        err[body] = np.max(np.abs(wrap(res.x[:, ix[f"{body}_theta"]] - f(z[:, 0]))))
    revolutions = (res.x[-1, ix["crank_theta"]] - crank0) / (2 * math.pi)
    return err, revolutions, res


def test_the_file_is_the_parametric_model_at_the_issue_geometry(examples, parametric):
    """Same states, same M and F at random states (so the fast tests below cover the file)."""
    mech, _ = parametric
    s_file, s_par = examples("fourbar").derive(), mech.derive()
    assert s_file.state_names == s_par.state_names
    syms_f = list(s_file.states) + list(s_file.params)
    syms_p = list(s_par.states) + list(s_par.params)
    f = sp.lambdify(syms_f, [s_file.M, s_file.F], "numpy")
    g = sp.lambdify(syms_p, [s_par.M, s_par.F], "numpy")
    pf = [s_file.param_defaults[p.name] for p in s_file.params]
    pp = [{**s_par.param_defaults, **GEOMETRIES["issue"]}[p.name] for p in s_par.params]
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(50):
        x = rng.uniform(-4, 4, s_file.n_states)
        (M1, F1), (M2, F2) = f(*x, *pf), g(*x, *pp)
        for a, b in ((M1, M2), (F1, F2)):
            a, b = np.array(a, float), np.array(b, float)
            worst = max(worst, np.max(np.abs(a - b)) / np.max(np.abs(b)))
    assert worst < 1e-13, worst  # measured 5.4e-15 relative: round-off only


@pytest.mark.slow
def test_fourbar_file_matches_the_lagrangian(examples):
    mech = examples("fourbar")
    cm = compile_model(mech.derive())
    x0 = mech.state_vector(mech.initial_state(), cm.state_names)
    err, revs, res = run_and_compare(mech, cm, GEOMETRIES["issue"], 6.0, x0=x0, sim_params=False)
    assert revs > 3
    # measured: 1.2e-12 (crank), 4.9e-13 (rocker) rad over 3.36 revolutions
    assert max(err.values()) < 1e-10, err
    assert {"crank_theta", "rocker_theta"} <= set(res.state_names)


def test_fourbar_file_is_about_25_lines():
    lines = example_path("fourbar").read_text().splitlines()
    assert len(lines) <= 25


def test_second_geometry_coupler_horizontal_and_vertical(parametric):
    mech, cm = parametric
    err, revs, res = run_and_compare(mech, cm, GEOMETRIES["hv"], 6.0)
    th_k = res.x[:, res.state_names.index("coupler_theta")]
    assert np.any(np.diff(np.sign(np.sin(th_k)))) and np.any(np.diff(np.sign(np.cos(th_k))))
    assert revs > 8
    assert max(err.values()) < 1e-9, err  # measured: 2.5e-11 rad over 8.6 revolutions


def test_issue_reproduction_assembled_with_the_coupler_horizontal(parametric):
    # ground pins (0, 0) and (0.20, -0.25); the crank angle that puts the coupler horizontal
    mech, cm = parametric
    p = GEOMETRIES["repro"]

    def coupler(c):
        return math.sin(mech.assemble({"crank_theta": c}, params=p, assembly={"C": "elbow-up"})
                        .coordinates["coupler_theta"])

    crank = brentq(coupler, 3.0, 3.4, xtol=1e-15)
    assert abs(crank - 3.1924) < 1e-3
    a = mech.assemble({"crank_theta": crank}, params=p, assembly={"C": "elbow-up"})
    assert abs(math.sin(a.coordinates["coupler_theta"])) < 1e-13
    x0 = mech.state_vector(a.states, cm.state_names)
    xdot = np.empty(cm.n_states)
    status = cm.kernels.rhs(0.0, x0, np.zeros(max(cm.n_inputs, 1)), cm.params(**p), xdot)
    assert status == 0 and np.all(np.isfinite(xdot))
    err, revs, res = run_and_compare(mech, cm, p, 6.0, crank0=crank)
    assert revs > 3
    assert max(err.values()) < 1e-10, err  # measured: 2.0e-12 rad over 3.0 revolutions


@pytest.mark.parametrize("geometry", sorted(GEOMETRIES))
def test_denominators_vanish_only_at_singular_configurations(parametric, geometry):
    mech, _ = parametric
    rep = denominators.check(mech, mech.derive(), params=GEOMETRIES[geometry], n=720,
                             revolutions=2)
    assert rep.denominators, "a closed loop must give a state-dependent denominator"
    assert not rep.bad, rep.bad
    assert rep.samples >= 1440


def test_the_check_catches_a_spurious_denominator(parametric):
    # the old LU pivot sin(coupler_theta) vanishes at a regular configuration of this geometry
    import dataclasses

    mech, _ = parametric
    system = mech.derive()
    th = sp.Symbol("coupler_theta", real=True)
    F = sp.Matrix(system.F)
    F[0] = sp.Mul(system.F[0], sp.Pow(sp.sin(th), -1, evaluate=False), sp.sin(th), evaluate=False)
    fake = dataclasses.replace(system, F=sp.ImmutableMatrix(F))
    rep = denominators.check(mech, fake, params=GEOMETRIES["repro"], n=360)
    assert rep.bad and all(z.denominator == "sin(coupler_theta)" for z in rep.bad)
    assert min(z.conditioning for z in rep.bad) > 0.1  # a regular configuration
    assert len(rep.bad) == 2  # the coupler is horizontal twice per revolution
