"""The `compass-walker` model file against the independent reference (tests/reference/compass_walker.py:
its own Lagrangian, its own impact law, solve_ivp with events, scipy.optimize.root).

The model's angles are body angles from +x (foot to hip); the reference's are from the vertical,
positive leaning forward: ``th = pi/2 - theta``, ``dth = -omega``. The impact is derived by bondleg
from the mechanism's mass matrix with the stance pin released and the swing foot's Jacobian.

Measured (rtol = atol = 1e-12): the fixed point within 3.9e-11 rad and rad/s of the
reference's, the period within 1.7e-10 s, the multipliers within 2.4e-9; the impact's velocities
within 5e-15 of the reference impact law at the same pre-impact state (5.4981 J lost, normal
impulse 13.58 N s); the floating-base kinetic energy and the pinned mass matrix equal the
reference's to rounding. Asserted: 1e-8, 1e-8 s, 1e-6; 1e-12; 1e-12.
"""

import math

import numpy as np
import pytest
import sympy as sp

from bondleg.runtime import load_model
from gaits import find_fixed_point
from leg_models.examples import load_example
from mechanisms.impacts import impact_matrices
from tests.mechanisms.strides import map_for
from tests.reference import compass_walker as cw


def to_ref(x, names):
    d = dict(zip(names, x))
    return np.array([math.pi / 2 - d["stance_theta"], math.pi / 2 - d["swing_theta"],
                     -d["stance_omega"], -d["swing_omega"]])


@pytest.fixture(scope="module")
def model():
    return load_model("compass-walker")


@pytest.fixture(scope="module")
def reference():
    return cw.fixed_point(cw.params())


def test_declared_names(model):
    cm = model.compiled()
    assert set(cm.state_names) == {"stance_theta", "swing_theta", "stance_omega", "swing_omega"}
    sec = model.spec.sections["heel-strike"]
    assert (sec.phase, sec.event, sec.relation) == ("walk", "heel_strike",
                                                    {"heel_strike_gap": "swing_theta"})
    p = dict(zip(cm.param_names, cm.params(**model.values("walk"))))
    assert (p["m"], p["m_h"], p["a"], p["b"], p["g"]) == (5.0, 10.0, 0.5, 0.5, 9.81)
    assert p["gamma"] == pytest.approx(math.radians(3.0), abs=1e-16)


def test_period_one_gait_against_the_reference(model, reference):
    rm = map_for(model, "heel-strike")
    assert rm.reduced_names == ("stance_omega", "swing_omega", "stance_theta")
    fp = find_fixed_point(rm)
    assert fp.ok and fp.stable, fp
    got = to_ref(fp.state, model.compiled().state_names)
    np.testing.assert_allclose(got, reference.state, rtol=0, atol=1e-8)
    assert abs(fp.period - reference.period) < 1e-8
    key = lambda m: (round(abs(m), 7), m.imag)  # noqa: E731
    np.testing.assert_allclose(sorted(fp.multipliers, key=key),
                               sorted(reference.multipliers, key=key), rtol=0, atol=1e-6)


def test_impact_against_the_reference_impact_law(model):
    r = model.simulate("walk", strides=2, rtol=1e-12, atol=1e-12)
    assert r.status == 2, r.message
    names = model.compiled().state_names
    strikes = [tr for tr in r.transitions if tr.name == "heel-strike"]
    assert len(strikes) == 2
    p = cw.params()
    for tr in strikes:
        before = to_ref(tr.x_before, names)
        imp = cw.impact(before, p)
        np.testing.assert_allclose(to_ref(tr.x_after, names), imp.state_after, rtol=0, atol=1e-12)
        assert imp.normal_impulse > 0 and imp.trailing_normal_speed > 0
        # the kinetic energy lost, from the reference's own pinned mass matrix on both sides
        after = to_ref(tr.x_after, names)
        ke = [0.5 * s[2:] @ cw.mass_matrix(s[:2], p) @ s[2:] for s in (before, after)]
        lost = ke[0] - ke[1]
        assert lost > 0
        assert abs(lost - imp.energy_lost) < 1e-9


def test_mechanism_mass_matrices_against_the_lagrangian():
    mech = load_example("compass-walker")
    parts = impact_matrices(mech, "swing.F", release="stance_foot", slope="gamma")
    vals = mech.param_values()
    subs = {sp.Symbol(k, real=True): v for k, v in vals.items()}
    rng = np.random.default_rng(3)
    p = cw.params()
    l = 1.0
    for _ in range(5):
        th = rng.uniform(1.0, 2.1, 2)
        v = rng.normal(size=4)
        at = {**subs, sp.Symbol("stance_theta", real=True): th[0],
              sp.Symbol("swing_theta", real=True): th[1]}
        M = np.array(parts["M"].xreplace(at).evalf(), dtype=float)
        ke = 0.5 * v @ M @ v
        # the same motion in the reference's floating coordinates (hip, angles from vertical)
        hip_v = v[:2] + l * v[2] * np.array([-math.sin(th[0]), math.cos(th[0])])
        qf = np.array([0.0, 0.0, math.pi / 2 - th[0], math.pi / 2 - th[1]])
        qfd = np.array([hip_v[0], hip_v[1], -v[2], -v[3]])
        ke_ref = 0.5 * qfd @ cw.floating_mass_matrix(qf, p) @ qfd
        assert abs(ke - ke_ref) < 1e-12 * max(1.0, ke_ref)
    # the derived system's mass matrix (the pinned walker's bond graph) is the reference's
    system = mech.derive()
    names = [s.name for s in system.states]
    iw = [names.index("stance_omega"), names.index("swing_omega")]
    for _ in range(3):
        th = rng.uniform(1.0, 2.1, 2)
        at = {**subs, sp.Symbol("stance_theta", real=True): th[0],
              sp.Symbol("swing_theta", real=True): th[1]}
        M = np.array(sp.Matrix(system.M).xreplace(at).evalf(), dtype=float)[np.ix_(iw, iw)]
        ref = cw.mass_matrix(np.array([math.pi / 2 - th[0], math.pi / 2 - th[1]]), p)
        np.testing.assert_allclose(M, ref, rtol=0, atol=1e-12)


def test_energy_lost_is_never_negative_and_the_impulse_pushes():
    """Random pre-impact states on the strike surface: the derived impact loses kinetic energy
    (``1/2 dv^T M dv``) and its normal impulse pushes, as the reference's."""
    mech = load_example("compass-walker")
    parts = impact_matrices(mech, "swing.F", release="stance_foot", slope="gamma")
    vals = mech.param_values()
    subs = {sp.Symbol(k, real=True): v for k, v in vals.items()}
    rng = np.random.default_rng(7)
    gamma = vals["gamma"]
    p = cw.params()
    for _ in range(8):
        phi = rng.uniform(0.1, 0.4)
        th_st, th_sw = gamma + phi, gamma - phi  # reference angles on the strike surface
        w = np.array([rng.uniform(0.5, 2.0), rng.uniform(-1.0, 1.0)])  # dth_st, dth_sw
        imp = cw.impact(np.array([th_st, th_sw, *w]), p)
        theta = (math.pi / 2 - th_st, math.pi / 2 - th_sw)
        at = {**subs, sp.Symbol("stance_theta", real=True): theta[0],
              sp.Symbol("swing_theta", real=True): theta[1]}
        M = np.array(parts["M"].xreplace(at).evalf(), dtype=float)
        Jn = np.array(parts["Jn"].xreplace(at).evalf(), dtype=float)
        Jt = np.array(parts["Jt"].xreplace(at).evalf(), dtype=float)
        J = np.vstack([Jn, Jt])
        vm = np.array([0.0, 0.0, -w[0], -w[1]])
        A = np.block([[M, -J.T], [J, np.zeros((2, 2))]])
        z = np.linalg.solve(A, np.concatenate([M @ vm, np.zeros(2)]))
        vp, lam = z[:4], z[4:]
        dv = vm - vp
        lost = 0.5 * vm @ M @ vm - 0.5 * vp @ M @ vp
        assert lost >= 0 and abs(lost - 0.5 * dv @ M @ dv) < 1e-12
        assert abs(lost - imp.energy_lost) < 1e-10
        assert lam[0] == pytest.approx(imp.normal_impulse, abs=1e-10)
        if imp.normal_impulse > 0:
            assert lam[0] > 0
