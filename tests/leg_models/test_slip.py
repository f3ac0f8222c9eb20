"""The SLIP bond graph against the SLIP written directly in Cartesian coordinates.

References (no bondleg code): the Cartesian SLIP

    L = |r - r_t|,  m r'' = -k (L - L0) (r - r_t) / L - m g e_y

as sympy expressions (for the equations) and as a scipy ``solve_ivp`` right-hand
side (DOP853, rtol 1e-12, atol 1e-14, with a lift-off event ``L - L0 = 0`` rising).
Tolerances are stated at each assertion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from bondgraph import derive
from leg_models import slip


@pytest.fixture(scope="module")
def system():
    return derive(slip.build_slip())


@pytest.fixture(scope="module")
def model(system):
    from codegen import EventSpec, compile_model

    return compile_model(system, events=[EventSpec(**slip.liftoff_event())])


def cartesian_rhs(t, s, m, k, L0, g, xt, yt):
    """s = (x, y, vx, vy)."""
    x, y, vx, vy = s
    L = math.hypot(x - xt, y - yt)
    f = -k * (L - L0) / L
    return [vx, vy, f * (x - xt) / m, f * (y - yt) / m - g]


def cartesian_liftoff(t, s, m, k, L0, g, xt, yt):
    return math.hypot(s[0] - xt, s[1] - yt) - L0


cartesian_liftoff.terminal = True
cartesian_liftoff.direction = 1


def test_structure_and_defaults(system):
    fg = slip.build_slip().freeze()
    kinds = sorted(e.kind for e in fg.elements)
    assert kinds == sorted(["1", "1", "I", "I", "Se", "MTF", "MTF", "0", "1", "C"])
    assert system.state_names == slip.STATE_NAMES
    assert system.param_names == ("m", "k", "L0", "g", "xt", "yt")
    d = system.param_defaults
    assert d["m"] == 10.0 and d["g"] == 9.81 and d["xt"] == 0.0 and d["yt"] == 0.0
    # L0: the hip-to-toe distance at th2 = -102 deg with a1 + a5 = 0.95, a4 = 0.56
    L0 = math.sqrt(0.95**2 + 0.56**2 + 2 * 0.95 * 0.56 * math.cos(math.radians(-102)))
    assert d["L0"] == pytest.approx(L0, rel=1e-15) and abs(d["L0"] - 0.9975) < 1e-3
    # k = k_knee / (dL/dth2)^2, dL/dth2 by central difference of L(th2)
    h = 1e-6
    th = math.radians(-102)
    dl = (slip.leg_length(th + h) - slip.leg_length(th - h)) / (2 * h)
    assert d["k"] == pytest.approx(38.4 * 180 / math.pi / dl**2, rel=8e-9)  # measured 8.2e-11


def test_equations_equal_cartesian(system, rng):
    """M xdot = F of the bond graph equals the hand-written SLIP at 50 random states
    (measured: M exact, M^-1 F 4.0e-16 relative)."""
    sym = {s.name: s for s in (*system.states, *system.params)}
    x, y, vx, vy, q = (sym[n] for n in ("x", "y", "body_vx", "body_vy", "q_spring"))
    m, k, L0, g, xt, yt = (sym[n] for n in ("m", "k", "L0", "g", "xt", "yt"))
    args = (*system.states, *system.params)
    f_M = sp.lambdify(args, system.M, "numpy")
    f_F = sp.lambdify(args, system.F, "numpy")
    # the hand-written SLIP, with the deflection state q = L - L0
    L = sp.sqrt((x - xt) ** 2 + (y - yt) ** 2)
    hand = {
        "body_vx": -k * q * (x - xt) / (m * L),
        "body_vy": -k * q * (y - yt) / (m * L) - g,
        "q_spring": ((x - xt) * vx + (y - yt) * vy) / L,
        "x": vx,
        "y": vy,
    }
    f_hand = sp.lambdify(args, [hand[n] for n in system.state_names], "numpy")
    for i in range(50):
        pv = {"m": rng.uniform(1, 20), "k": rng.uniform(1e3, 2e4), "L0": rng.uniform(0.5, 1.5),
              "g": rng.uniform(1, 20), "xt": rng.uniform(-1, 1), "yt": rng.uniform(-1, 1)}
        st = {"x": rng.uniform(-2, 2), "y": rng.uniform(-2, 2), "body_vx": rng.uniform(-5, 5),
              "body_vy": rng.uniform(-5, 5)}
        st["q_spring"] = math.hypot(st["x"] - pv["xt"], st["y"] - pv["yt"]) - pv["L0"]
        a = [st[n] for n in system.state_names] + [pv[n] for n in system.param_names]
        M = np.asarray(f_M(*a), dtype=float)
        F = np.asarray(f_F(*a), dtype=float).ravel()
        np.testing.assert_allclose(M, np.diag([pv["m"], pv["m"], 1, 1, 1]), rtol=1e-14, atol=0,
                                   err_msg=f"state {i}")
        np.testing.assert_allclose(np.linalg.solve(M, F), f_hand(*a), rtol=4e-14, atol=4e-14,
                                   err_msg=f"state {i}")


def test_spring_pushes_away_when_compressed(system):
    """A compressed leg (q < 0) accelerates the mass away from the anchor."""
    subs = {s: v for s, v in zip(system.params, (1.0, 100.0, 1.0, 0.0, 0.0, 0.0), strict=True)}
    subs.update({system.states[0]: 0, system.states[1]: 0, system.states[2]: -0.1,
                 system.states[3]: 0.6, system.states[4]: 0.3})
    F = system.F.xreplace(subs)
    assert float(F[0]) > 0 and float(F[1]) > 0  # (x, y) - anchor = (0.6, 0.3)


def test_stance_energy_and_liftoff_against_scipy(model):
    """One stance from the docs/reconstruction.md touchdown state to lift-off.

    Measured: energy (kinetic + gravity + spring) conserved to 4.5e-12 relative at rtol 1e-11;
    the lift-off time agrees with scipy's DOP853 (rtol 1e-12, atol 1e-14) to 3.5e-14 s, the body
    state at lift-off to 1.5e-11.  Tolerances are 100x these.
    """
    names = model.state_names
    x0 = slip.slip_initial_state(names)
    idx = model.state_index
    assert x0[idx["q_spring"]] == pytest.approx(0.0, abs=1e-15)
    p = model.default_params()
    pd = dict(zip(model.param_names, p, strict=True))
    t = np.linspace(0.0, 0.5, 501)
    res = model.simulate(x0, t, p, rtol=1e-11, atol=1e-13)
    assert res.status == 1, res.message  # stopped by the terminal lift-off event
    (t_lo,) = res.t_events["liftoff"]
    H = slip.energy(np.vstack([res.x, res.x_events["liftoff"]]), names, pd)
    assert np.max(np.abs(H - H[0])) / abs(H[0]) < 4.5e-10
    # the invariant q = L - L0 holds along the run
    L = np.hypot(res.x[:, idx["x"]] - pd["xt"], res.x[:, idx["y"]] - pd["yt"])
    np.testing.assert_allclose(res.x[:, idx["q_spring"]], L - pd["L0"], rtol=0, atol=5e-13)  # 5.4e-15

    s0 = [x0[idx["x"]], x0[idx["y"]], x0[idx["body_vx"]], x0[idx["body_vy"]]]
    args = tuple(pd[n] for n in ("m", "k", "L0", "g", "xt", "yt"))
    ref = solve_ivp(cartesian_rhs, (0.0, 0.5), s0, method="DOP853", rtol=1e-12, atol=1e-14,
                    events=cartesian_liftoff, args=args)
    assert ref.status == 1 and len(ref.t_events[0]) == 1
    t_ref = ref.t_events[0][0]
    assert abs(t_lo - t_ref) < 3.5e-12, (t_lo, t_ref)
    xe = res.x_events["liftoff"][0]
    np.testing.assert_allclose([xe[idx["x"]], xe[idx["y"]], xe[idx["body_vx"]], xe[idx["body_vy"]]],
                               ref.y_events[0][0], rtol=0, atol=1.5e-9)
    # sanity range of docs/reconstruction.md (the leg model's stance: about 0.156 s, 0.977 -> 0.814 m)
    assert 0.08 < t_lo < 0.3
    assert 0.6 < res.x[:, idx["y"]].min() < 0.95


def test_flight_touchdown_and_touchdown_state():
    angle = math.atan2(-0.977, 0.2)
    L0 = slip.DEFAULTS["L0"]
    t, (x, y, vx, vy) = slip.flight_to_touchdown(0.0, 1.5, 3.0, 0.0, angle=angle, L0=L0, g=9.81)
    assert y + L0 * math.sin(angle) == pytest.approx(0.0, abs=1e-14)  # measured 0
    assert vy < 0 and x == pytest.approx(3.0 * t) and vx == 3.0
    # falling from a 1.5 m apex: touchdown at the hip height 1.5 - vy^2/(2 g)
    assert y == pytest.approx(1.5 - vy**2 / (2 * 9.81), rel=1e-14)  # measured 0
    x0, anchor = slip.touchdown_state(slip.STATE_NAMES, (x, y, vx, vy), angle=angle)
    assert anchor["yt"] == pytest.approx(0.0, abs=1e-14)  # measured 0
    assert x0[2] == pytest.approx(0.0, abs=1e-14)  # the spring starts at rest length (1.1e-16)
    with pytest.raises(slip.ModelError, match="below the ground"):
        slip.flight_to_touchdown(0.0, 0.5, 3.0, 0.0, angle=angle)


def test_touchdown_event_expression_in_flight(tmp_path, monkeypatch):
    """A flight phase on the same graph with k = 0 stops where the closed form says."""
    from codegen import EventSpec, compile_model

    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path))
    angle = math.atan2(-0.977, 0.2)
    sysf = derive(slip.build_slip("slip_flight"))
    mdl = compile_model(sysf, events=[EventSpec(**slip.touchdown_event(angle))])
    x0 = slip.slip_initial_state(mdl.state_names, (3.0, 0.0), (0.0, 1.5))
    res = mdl.simulate(x0, np.linspace(0, 1, 11), mdl.params(k=0.0), rtol=1e-10, atol=1e-12)
    t_cf, _ = slip.flight_to_touchdown(0.0, 1.5, 3.0, 0.0, angle=angle)
    assert res.t_events["touchdown"][0] == pytest.approx(t_cf, abs=2e-14)  # measured 1.7e-16 s


@pytest.mark.parametrize("bad", [{"mass": 1.0}, {"k": 1.0, "L": 2.0}])
def test_unknown_parameter_is_named(bad):
    with pytest.raises(slip.ModelError, match="unknown"):
        slip.slip_initial_state(slip.STATE_NAMES, p=bad)
