"""Batches of the compiled Linkage Leg with events and input tables, against single runs and the
reference.

``simulate_batch`` runs every row in parallel with its own parameters; each row must equal the
same run through ``simulate`` (bitwise: the same compiled integrator) and the reference.
Covered: per-run terminal events (lift-off at different times, a singular row beside them),
non-terminal events in every direction with a different number of crossings per run, and a
shared input table (the hip-torque replay) with per-run ``u_scale``, also with a terminal event
after the table's end (where the input is held at its last value).
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

from . import project as P

STANCE = [(), ("m1",), ("m2", "m4", "I3", "I4"), ("mrobot",), ("m1", "m2", "m3", "m4", "mrobot")]
SWING = [(), ("m2",), ("I3", "I4"), ("m2", "m4", "I3", "I4")]


@pytest.fixture(scope="module")
def lp():
    return load_case(3)


@pytest.fixture(scope="module")
def cm():
    return P.compiled_leg()


def _rows(cm, lp, phase, subsets, hip="closed"):
    return np.array([cm.params(**P.params(lp, phase, z, hip=hip)) for z in subsets])


def _same_as_single(cm, batch, k, x0, te, p, **kw):
    s = cm.simulate(x0, te, p, **kw)
    n = int(batch.n_out[k])
    assert n == len(s.t) and batch.status[k] == s.status and batch.messages[k] == s.message
    np.testing.assert_array_equal(batch.x[k, :n], s.x)
    assert np.all(np.isnan(batch.x[k, n:]))
    for name in cm.event_names:
        np.testing.assert_array_equal(batch.t_events[k][name], s.t_events[name])
        np.testing.assert_array_equal(batch.x_events[k][name], s.x_events[name])
    return s


def test_terminal_event_per_run(cm, lp):
    """Stance, lift-off terminal: each row stops at its own lift-off; the singular row fails
    alone (-1, nothing integrated) and leaves its neighbours alone."""
    P_rows = _rows(cm, lp, "stance", STANCE)
    x0 = P.initial_state(lp, "stance", cm.state_names)
    te = P.grid(1.0)
    ev = {"liftoff": {"terminal": True, "direction": -1}}
    b = cm.simulate_batch(x0, te, P_rows, events=ev, rtol=1e-12, atol=1e-13)
    t_lo = []
    for k, z in enumerate(STANCE):
        _same_as_single(cm, b, k, x0, te, P_rows[k], events=ev, rtol=1e-12, atol=1e-13)
        r = ref.simulate("stance", 3, zero=z)
        if r.status == "singular":
            assert b.status[k] == -1 and b.n_out[k] == 1 and len(b.t_events[k]["liftoff"]) == 0
            continue
        assert b.status[k] == 1 and len(b.t_events[k]["liftoff"]) == 1
        # measured 4.6e-15 s
        assert abs(b.t_events[k]["liftoff"][0] - r.t_liftoff) < 5e-13, z
        assert b.t_reached[k] == b.t_events[k]["liftoff"][0]
        assert b.n_out[k] == int(np.floor(r.t_liftoff / 1e-3)) + 1
        t_lo.append(r.t_liftoff)
    assert len(set(np.round(t_lo, 6))) == len(t_lo)  # the rows really stop at different times


def _roots(f, t0, t1, direction, n=5001):
    """Sign changes of f on a fine grid, refined by Brent (the rising/falling ones as asked)."""
    t = np.linspace(t0, t1, n)
    v = np.array([f(s) for s in t])
    out = []
    for j in range(n - 1):
        if v[j] == 0.0 or np.sign(v[j]) == np.sign(v[j + 1]):
            continue
        d = 1 if v[j + 1] > v[j] else -1
        if direction in (0, d):
            out.append(brentq(f, t[j], t[j + 1], xtol=1e-15, rtol=1e-15))
    return np.array(out)


@pytest.mark.parametrize("direction", [-1, 0, 1])
def test_non_terminal_events_per_run(cm, lp, direction):
    """Stance for 0.5 s with lift-off non-terminal: the toe leaves and the ground spring pulls it
    back, so Fy crosses zero 1 to 8 times, differently per run; every crossing of the asked
    direction is recorded, at the reference's crossing."""
    subsets = STANCE[:4]
    P_rows = _rows(cm, lp, "stance", subsets)
    x0 = P.initial_state(lp, "stance", cm.state_names)
    te = P.grid(0.5)
    ev = {"liftoff": {"terminal": False, "direction": direction}}
    b = cm.simulate_batch(x0, te, P_rows, events=ev, rtol=1e-12, atol=1e-13)
    counts = []
    for k, z in enumerate(subsets):
        _same_as_single(cm, b, k, x0, te, P_rows[k], events=ev, rtol=1e-12, atol=1e-13)
        assert b.status[k] == 0 and b.n_out[k] == len(te)
        r = ref.simulate("stance", 3, zero=z, liftoff=False, t_end=0.5)

        def fy(t, r=r):
            q, qd = r.at(t)
            return ref.ground_force(q[0], qd[0], r.p)[1]

        want = _roots(fy, 0.0, 0.5, direction)
        got = b.t_events[k]["liftoff"]
        assert len(got) == len(want), (z, got, want)
        assert np.max(np.abs(got - want)) < 1e-10, z  # measured 9.5e-13 s
        # the recorded states are the states at the events: Fy = 0 there (measured 1.4e-10 N,
        # forces up to 1e4 N)
        for x_ev in b.x_events[k]["liftoff"]:
            q, qd = P.from_state(x_ev, cm.state_names)
            assert abs(ref.ground_force(q, qd, ref.param_vector(3, "stance", zero=z))[1]) < 1.4e-8
        counts.append(len(got))
    expected = {-1: [2, 2, 2, 4], 0: [3, 3, 3, 8], 1: [1, 1, 1, 4]}[direction]
    assert counts == expected


def test_input_table_in_a_batch(cm, lp):
    """The swing replay: one input table for the whole batch, u_scale and masses per row."""
    P_rows = _rows(cm, lp, "swing", SWING, hip="replay")
    x0 = P.initial_state(lp, "swing", cm.state_names)
    te = P.grid(lp.swing_duration)
    u = P.replay_table(lp)
    b = cm.simulate_batch(x0, te, P_rows, u=u, events=False, rtol=1e-12, atol=1e-13)
    assert len(set(P_rows[:, cm.param_index["u_scale"]])) == len(SWING)
    for k, z in enumerate(SWING):
        s = _same_as_single(cm, b, k, x0, te, P_rows[k], u=u, events=False, rtol=1e-12, atol=1e-13)
        assert s.status == 0
        q, _ = ref.simulate("swing", 3, zero=z, hip="replay").at(te)
        qb, _ = P.from_state(b.x[k], cm.state_names)
        assert np.abs(qb[:, 2:] - q[:, 2:]).max() < 2e-6, z  # measured 1.8e-8 rad (the knots)
    # without the table the rows are a different motion (kp = kd = 0: no hip torque at all)
    b0 = cm.simulate_batch(x0, te, P_rows, events=False, rtol=1e-12, atol=1e-13)
    assert np.abs(b0.x[:, -1, cm.state_index["thigh_theta"]]
                  - b.x[:, -1, cm.state_index["thigh_theta"]]).min() > 0.5  # 0.53 rad at least


def test_input_table_with_a_terminal_event_past_its_end(cm, lp):
    """Replay to touchdown: the table ends at 0.63 s, touchdown comes later, with the input held
    at its last value, in the batch as in the reference."""
    P_rows = _rows(cm, lp, "swing", SWING, hip="replay")
    x0 = P.initial_state(lp, "swing", cm.state_names)
    te = P.grid(1.5)
    u = P.replay_table(lp)
    ev = {"touchdown": {"terminal": True, "direction": -1}}
    b = cm.simulate_batch(x0, te, P_rows, u=u, events=ev, rtol=1e-12, atol=1e-13)
    for k, z in enumerate(SWING):
        _same_as_single(cm, b, k, x0, te, P_rows[k], u=u, events=ev, rtol=1e-12, atol=1e-13)
        r = ref.simulate("swing", 3, zero=z, hip="replay", touchdown=True, t_end=1.5)
        assert r.status == "ok" and r.t_touchdown > u[0][-1]  # touchdown after the table's end
        assert b.status[k] == 1
        # measured 6.6e-10 s (the table's knots limit the compiled run to ~1e-8 rad before)
        assert abs(b.t_events[k]["touchdown"][0] - r.t_touchdown) < 7e-8, z
