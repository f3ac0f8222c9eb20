"""gaits on the spring-mass runner, against the independent scipy reference (tests/reference).

The reference strides (``solve_ivp``, DOP853, rtol = atol = 1e-12) are plugged into the return
map as its batched stride function; the reference finds its own fixed points (``brentq`` on
``P(y) - y``), slopes (Richardson central differences) and band edges (``brentq`` on the
saddle-node gap and on the slope + 1). Measured differences (2026-12): fixed point 2e-14 m,
multiplier 5e-10 at alpha = 68 deg, band edges 1e-7 rad (6e-6 deg); the tolerances asserted are
the issue's (1e-8 m, 1e-6, 0.01 deg).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from gaits import (
    LEFT_DOMAIN,
    Hold,
    ReturnMap,
    continuation,
    find_fixed_point,
    fixed_points_1d,
)
from tests.reference import slip_runner as ref

ALPHA = math.radians(68.0)
K = 20000.0


def slip_map(**kw):
    args = dict(section={"body_vy": 0.0}, ignore=("body_x",),
                hold=Hold("energy", ref.energy_batch, "body_vx"),
                param_names=ref.PARAM_NAMES, params=ref.params(K, ALPHA),
                messages=ref.MESSAGES, stride_tol=1e-12)
    args.update(kw)
    return ReturnMap(ref.stride_batch, ref.STATE_NAMES, [0.0, ref.Y_APEX, ref.VX_APEX, 0.0],
                     **args)


def _reference_lower(p, lo=0.935, hi=0.945):
    E = ref.default_energy(p)
    y = brentq(lambda z: ref.apex_map(z, p, E)[0] - z, lo, hi, xtol=1e-14,
               rtol=4 * np.finfo(float).eps)
    r = ref.stride((0.0, y, ref.apex_speed(y, E, p), 0.0), p)
    return y, ref.slope(y, p, E), r


def test_held_energy_is_the_closed_form_speed():
    rm = slip_map()
    assert rm.reduced_names == ("body_y",)
    ys = np.array([[0.93], [1.0], [1.5], [2.2]])
    X, st, _ = rm.assemble(ys, rm.params)
    E = 80.0 * 9.81 * 1.0 + 0.5 * 80.0 * 25.0  # the default apex: 1784.8 J
    assert np.all(st == 0)
    assert np.allclose(X[:, 2], np.sqrt(2.0 * (E / 80.0 - 9.81 * ys[:, 0])), rtol=1e-13, atol=0)
    assert np.all(X[:, 3] == 0.0) and np.all(X[:, 0] == 0.0)
    # the energy is the reference state's under each row's own parameters
    p70 = ref.params(K, ALPHA, m=70.0)
    X, st, _ = rm.assemble(np.array([[1.0]]), p70)
    assert X[0, 2] == pytest.approx(5.0, rel=1e-13)
    # above E / (m g) no forward speed holds the energy: out of the domain, with the reason
    X, st, msg = rm.assemble(np.array([[2.3]]), rm.params)
    assert st[0] == LEFT_DOMAIN and "`energy`" in msg[0] and "`body_vx`" in msg[0]


def test_fixed_point_and_multiplier_against_the_reference():
    rm = slip_map()
    fp = find_fixed_point(rm)
    y, slope, r = _reference_lower(rm.params)
    assert fp.ok and fp.stable, fp
    assert abs(fp.value("body_y") - y) < 1e-8
    assert abs(fp.value("body_vx") - ref.apex_speed(y, ref.default_energy(rm.params),
                                                     rm.params)) < 1e-8
    assert abs(fp.multipliers[0].real - slope) < 1e-6 and fp.multipliers[0].imag == 0
    assert abs(fp.period - r.period) < 1e-8
    assert abs(fp.advance["body_x"] - r.state[0]) < 1e-8
    assert fp.held["energy"] == pytest.approx(1784.8, abs=1e-9)


def _full_jacobian(X, P, h=1e-5):
    """The stride and dX_next/dX by central differences of whole strides, taken here."""
    Xn, per, st = ref.stride_batch(X, P)
    J = np.zeros((X.shape[0], 4, 4))
    for j in range(4):
        Xp, Xm = X.copy(), X.copy()
        Xp[:, j] += h
        Xm[:, j] -= h
        J[:, :, j] = (ref.stride_batch(Xp, P)[0] - ref.stride_batch(Xm, P)[0]) / (2 * h)
    return Xn, J, per, st


def test_a_full_state_jacobian_is_reduced_through_the_hold():
    fd = slip_map()
    an = slip_map(jacobian=_full_jacobian)
    z = np.array([[0.9402671443796052]])
    a = an.evaluate_with_jacobian(z)
    f = fd.evaluate_with_jacobian(z)
    assert a.ok[0] and f.ok[0]
    # d y'/d y = d y'/d y|_vx + d y'/d vx * d vx/d y, d vx/d y = -g / vx from the held energy
    assert abs(a.jacobian[0, 0, 0] - f.jacobian[0, 0, 0]) < 1e-5


def test_the_unheld_apex_map_names_the_energy_multiplier():
    full = slip_map(hold=(), conserved={"energy": ref.energy_batch})
    assert full.reduced_names == ("body_y", "body_vx")
    fp = find_fixed_point(full, guess=[0.94, 5.1])
    assert fp.ok, fp
    assert set(fp.floquet.trivial) == {"energy"}
    assert abs(fp.floquet.trivial["energy"] - 1.0) < 1e-6
    # the other multiplier is the fixed-energy map's slope at this fixed point's energy
    held = slip_map().with_reference(fp.state)
    h = find_fixed_point(held)
    assert abs(h.value("body_y") - fp.value("body_y")) < 1e-8
    assert abs(fp.floquet.nontrivial[0].real - h.multipliers[0].real) < 1e-6


@pytest.mark.slow
def test_stable_band_at_20_kn_per_m_by_continuation():
    rm = slip_map()
    c = continuation(rm, "alpha", np.linspace(1.15, 1.21, 13))
    kinds = [e.kind for e in c.events]
    assert kinds == ["saddle-node", "period-doubling"], c
    (lo, hi), = c.stable_ranges()
    r_lo, r_hi = ref.stable_band(K, np.radians(np.arange(66.0, 69.01, 0.5)))
    assert abs(math.degrees(lo - r_lo)) < 0.01 and abs(math.degrees(hi - r_hi)) < 0.01
    # the saddle-node ends the lower branch with a multiplier near +1, the flip near -1
    assert abs(c.events[0].multiplier - 1) < 0.05 and abs(c.events[1].multiplier + 1) < 1e-3
    assert c.events[0].value == pytest.approx(lo) and c.events[1].value == pytest.approx(hi)


@pytest.mark.slow
def test_all_three_fixed_points_at_68_degrees():
    rm = slip_map()
    E = ref.default_energy(rm.params)
    fs = fixed_points_1d(rm, lambda P: P[:, 1] * np.sin(P[:, 4]), E / (80.0 * 9.81), n=40,
                         spacing="sqrt")
    want = ref.fixed_points(rm.params, E)
    assert [w.forward for w in want] == [True, True, False]
    # the third fixed point of y -> P(y) is thrown back in stance: no gait, and said so
    assert len(fs.points) == 2, fs
    assert any("no periodic orbit" in n and "body_vx" in n for n in fs.notes)
    for got, w in zip(fs.points, want):
        assert abs(got.value("body_y") - w.y) < 1e-8
        assert abs(got.multipliers[0].real - w.multiplier) < 1e-6
    assert [p.stable for p in fs.points] == [True, False]
    assert fs.newton_index == 0  # Newton from the default apex finds the stable one


@pytest.mark.slow
def test_reference_bands_move_with_stiffness():
    """The reference's own band edges (rad), as docs/gaits.md quotes them in degrees."""
    bands = {15000.0: (62.5, 65.5, 62.68074, 65.36731),
             20000.0: (66.0, 69.0, 66.30550, 68.85360),
             30000.0: (70.5, 73.0, 70.53382, 72.87769)}
    got = {}
    for k, (a, b, lo, hi) in bands.items():
        r_lo, r_hi = ref.stable_band(k, np.radians(np.arange(a, b + 1e-9, 0.5)))
        got[k] = (math.degrees(r_lo), math.degrees(r_hi))
        assert abs(got[k][0] - lo) < 1e-4 and abs(got[k][1] - hi) < 1e-4, got
    edges = [got[k] for k in sorted(got)]
    assert all(a[0] < b[0] and a[1] < b[1] for a, b in zip(edges, edges[1:]))
    assert all(2.0 < hi - lo < 3.0 for lo, hi in edges)  # a band a few degrees wide


def test_table_columns_for_the_runner(tmp_path):
    import csv

    from gaits import write_table

    rm = slip_map()
    fp = find_fixed_point(rm)
    bad = find_fixed_point(rm, guess=[0.9], params=ref.params(K, math.radians(64.0)))
    path = write_table(tmp_path / "gait.csv", [fp, bad], varied=("k", "alpha"))
    rows = list(csv.DictReader(path.open()))
    assert list(rows[0]) == ["k", "alpha", "status", "message", "fp.body_x", "fp.body_y",
                             "fp.body_vx", "fp.body_vy", "period", "max_multiplier", "stable",
                             "advance.body_x", "multipliers", "iterations"]
    assert rows[0]["status"] == "0" and rows[0]["stable"] == "1"
    assert float(rows[0]["fp.body_y"]) == fp.value("body_y")
    assert float(rows[0]["alpha"]) == ALPHA
    assert rows[1]["status"] != "0" and rows[1]["fp.body_y"] == "" and rows[1]["message"]
