"""Compiled hybrid runs (modes, guards, resets, strides) against outside references.

References: the closed form of a point mass on a compliant unilateral contact, a
mode-by-mode run done in Python (single-mode compiled runs, resets applied in Python), an
independent scipy implementation of the spring-mass runner (tests/reference/slip_reference.py),
and the closed form of a rod whose end strikes the ground and sticks (angular momentum about
the contact point). Tolerances are stated with the errors measured.
"""

import math

import numpy as np
import pytest

from bondgraph.errors import ModelError
from bondgraph.model import Guard, Hybrid, LinearReset, Mode
from codegen import _abi, compile_model
from codegen.hybrid import compile_hybrid
from codegen.status import Status
from tests.codegen import hybrid_models as H
from tests.codegen import systems as S
from tests.reference import slip_reference as ref


@pytest.fixture(scope="module")
def bouncer():
    system, events, hybrid = H.bouncer()
    cm = compile_model(system, events=events)
    return cm, compile_hybrid(cm, hybrid, system)


@pytest.fixture(scope="module")
def slip():
    system, events, hybrid = H.slip()
    cm = compile_model(system, events=events)
    return cm, compile_hybrid(cm, hybrid, system)


@pytest.fixture(scope="module")
def ball():
    system = S.bouncing_ball()
    cm = compile_model(system, events={"ground": {"expr": "h", "terminal": False,
                                                  "direction": -1},
                                       "apex": {"expr": "v", "terminal": False,
                                                "direction": -1}})
    return system, cm


# ------------------------------------------------------------- compliant unilateral contact
def test_bouncer_against_closed_form(bouncer):
    """Apex heights, contact times and restitution of the Kelvin-Voigt contact.

    Measured at rtol 1e-10, atol 1e-12: apex heights to 5.9e-11 m, contact times to 3.5e-13 s,
    exit speeds to 2.9e-10 m/s (restitution 0.74), release heights to 5.9e-13 m; asserted at
    1e-8 (1e-10 for the release height).
    """
    cm, hy = bouncer
    m, g, k, c = 1.0, 9.81, 1.0e4, 20.0
    want = H.bounce_closed_form(m, g, k, c, 1.0, 3)
    r = hy.simulate([1.0, 0.0], np.linspace(0.0, 2.5, 251), rtol=1e-10, atol=1e-12)
    assert r.status == Status.SUCCESS, r.message
    names = [tr.name for tr in r.transitions]
    assert names[:6] == ["flight->contact", "contact->flight"] * 3
    apex = r.x_sections[:3, 0]
    np.testing.assert_allclose(apex, [w["apex"] for w in want], rtol=0, atol=1e-8)
    for j, w in enumerate(want):
        touch, release = r.transitions[2 * j], r.transitions[2 * j + 1]
        assert release.t - touch.t == pytest.approx(w["contact_time"], abs=1e-8)
        assert -touch.x_before[1] == pytest.approx(w["v_in"], abs=1e-8)
        assert release.x_before[1] == pytest.approx(w["v_out"], abs=1e-8)
        # the contact ends where the force reaches zero, not the penetration: y < 0 there
        assert release.x_before[0] == pytest.approx(w["y_release"], abs=1e-10)
        assert release.x_before[0] < 0
    # every row is in the mode the transition log says
    for row_t, mode in zip(r.t, r.mode):
        inside = [tr for tr in r.transitions if tr.t < row_t]
        expect = inside[-1].target if inside else "flight"
        assert r.mode_names[mode] == expect


def _python_mode_by_mode(cm, hybrid, x0, te, p0, rtol, atol, reset_fn):
    """The hybrid run as single-mode compiled runs, modes and resets applied in Python."""
    modes = {m.name: m for m in hybrid.modes}
    mode = hybrid.first_mode
    p = np.array(p0, dtype=float)
    x = np.array(x0, dtype=float)
    t0 = te[0]
    rows, log = [], []
    while True:
        md = modes[mode]
        for k, v in md.params.items():
            p[cm.param_index[k]] = v
        guards = {tr.event: tr for tr in hybrid.transitions if tr.source == mode}
        events = {e: {"terminal": False, **dict(o)} for e, o in md.events.items()}
        for e in guards:
            events[e] = {**events.get(e, {}), "terminal": True}
        grid = np.concatenate([[t0], te[te > t0]])
        r = cm.simulate(x, grid, p, events=events, rtol=rtol, atol=atol)
        keep = slice(1 if rows else 0, None)
        rows.append((r.t[keep], r.x[keep]))
        fired = [e for e in guards if len(r.t_events.get(e, ()))]
        if r.status != Status.EVENT or not fired:
            break
        e = min(fired, key=lambda name: r.t_events[name][-1])
        t0 = float(r.t_events[e][-1])
        xe = r.x_events[e][-1].copy()
        tr = guards[e]
        x, p = reset_fn(tr, xe, p)
        log.append((t0, tr.label, xe, x.copy()))
        mode = tr.target
    t = np.concatenate([a for a, _ in rows])
    X = np.concatenate([b for _, b in rows])
    return t, X, log


def test_compiled_equals_mode_by_mode_in_python(ball):
    """The compiled run equals single-mode runs with the resets applied in Python, bit for bit."""
    system, cm = ball
    hybrid = Hybrid("bounce", modes=(Mode("fly", events={"apex": {}}),),
                    transitions=(Guard("fly", "ground", "fly", reset={"v": "-0.7*v"}),),
                    section="apex")
    hy = compile_hybrid(cm, hybrid, system)
    te = np.linspace(0.0, 2.0, 201)
    r = hy.simulate([1.0, 0.0], te, rtol=1e-9, atol=1e-12)

    def reset(tr, xe, p):
        x = xe.copy()
        x[1] = -0.7 * xe[1]
        return x, p

    t, X, log = _python_mode_by_mode(cm, hybrid, [1.0, 0.0], te, cm.default_params(), 1e-9,
                                     1e-12, reset)
    assert len(r.transitions) == len(log) >= 4
    np.testing.assert_array_equal(r.t, t)
    np.testing.assert_array_equal(r.x, X)
    for tr, (tt, name, xb, xa) in zip(r.transitions, log):
        assert (tr.t, tr.name) == (tt, name)
        np.testing.assert_array_equal(tr.x_before, xb)
        np.testing.assert_array_equal(tr.x_after, xa)


def test_bouncer_modes_equal_mode_by_mode(bouncer):
    """Mode parameters (the contact flag) switched in compiled code: the same bits as Python."""
    cm, hy = bouncer
    te = np.linspace(0.0, 1.5, 151)
    r = hy.simulate([1.0, 0.0], te, rtol=1e-8, atol=1e-10)
    t, X, log = _python_mode_by_mode(cm, hy.hybrid, [1.0, 0.0], te, cm.default_params(), 1e-8,
                                     1e-10, lambda tr, xe, p: (xe, p))
    assert len(log) == len(r.transitions) >= 4
    np.testing.assert_array_equal(r.x, X)
    np.testing.assert_array_equal([tr.t for tr in r.transitions], [e[0] for e in log])


# ------------------------------------------------------------------- the spring-mass runner
def test_slip_apex_states_against_scipy(slip):
    """Five apex states against the independent solve_ivp runner (DOP853, 1e-12).

    Measured at rtol 1e-12, atol 1e-12: 4.7e-13 m in height, 8.6e-12 m/s in speed, 3.1e-12 m
    in x, 1.2e-12 s in the apex times; asserted at 1e-8.
    """
    cm, hy = slip
    p = cm.params(alpha=1.19, k=20000.0)
    r = hy.strides([0.0, 1.0, 5.0, 0.0], p, n=5, rtol=1e-12, atol=1e-12)
    assert r.status[0] == Status.STRIDES, r.messages[0]
    x, y, vx, t = 0.0, 1.0, 5.0, 0.0
    for j in range(5):
        dt, x, y, vx = ref.apex_map(x, y, vx, alpha=1.19, k=20000.0)
        t += dt
        got = r.x_sections[0, j]
        np.testing.assert_allclose(got[:3], [x, y, vx], rtol=0, atol=1e-8)
        assert abs(got[3]) < 1e-8
        assert r.t_sections[0, j] == pytest.approx(t, abs=1e-8)


def test_slip_energy_over_100_strides(slip):
    """The energy at each of 100 apexes stays at its initial value to the tolerance.

    Measured at rtol 1e-10, atol 1e-12: max |E - E0| / E0 = 2.3e-9 after 100 strides (1.1e-10
    after 10: the error of each stride adds up); asserted at 100 rtol = 1e-8.
    """
    cm, hy = slip
    p = cm.params(alpha=1.18)
    r = hy.strides([0.0, 1.0, 5.0, 0.0], p, n=100, rtol=1e-10, atol=1e-12)
    assert r.status[0] == Status.STRIDES, r.messages[0]
    E0 = ref.energy(1.0, 5.0)
    xs = r.x_sections[0]
    E = 80.0 * 9.81 * xs[:, 1] + 0.5 * 80.0 * (xs[:, 2] ** 2 + xs[:, 3] ** 2)
    assert np.max(np.abs(E - E0)) / E0 < 1e-8
    assert np.all(np.diff(r.t_sections[0]) > 0.2)  # one apex per stride


def test_slip_fall_is_an_event_status(slip):
    """A terminal event that guards no transition (the body reaching the ground) ends the run."""
    cm, hy = slip
    r = hy.simulate([0.0, 1.0, 5.0, 0.0], np.linspace(0, 20, 201), cm.params(alpha=1.3),
                    strides=50)
    assert r.status == Status.EVENT and "fall" in r.t_events, r.message
    assert r.x_final[1] == pytest.approx(0.0, abs=1e-9)


def test_strides_batch_equals_single_runs_bit_for_bit(slip):
    cm, hy = slip
    B = 6
    P = np.tile(cm.params(), (B, 1))
    P[:, cm.param_index["alpha"]] = np.linspace(1.16, 1.21, B)
    X0 = np.tile([0.0, 1.0, 5.0, 0.0], (B, 1))
    X0[:, 1] += np.linspace(0, 0.05, B)
    got = hy.strides(X0, P, n=3)
    for b in range(B):
        one = hy.strides(X0[b], P[b], n=3)
        assert one.status[0] == got.status[b]
        np.testing.assert_array_equal(one.x_sections[0], got.x_sections[b])
        np.testing.assert_array_equal(one.x_final[0], got.x_final[b])
        single = hy.simulate(X0[b], [0.0, 200.0], P[b], strides=3)
        assert single.status == got.status[b]
        np.testing.assert_array_equal(single.x_sections, got.x_sections[b, :len(single.t_sections)])
    assert set(got.status.tolist()) <= {int(Status.STRIDES), int(Status.EVENT)}


def test_a_crossing_at_the_start_does_not_count(ball):
    """From rest, v = 0 at t = 0 and falling after: not a crossing. A free fall has no other."""
    system, cm = ball
    r = cm.strides([1.0, 0.0], section="apex", n=1, t_max=2.0)
    assert r.status[0] == Status.STRIDES_INCOMPLETE and r.n_sections[0] == 0
    assert "after 0 of the 1 crossings of 'apex'" in r.messages[0]
    # thrown up, the apex at t = v0 / g is counted
    r = cm.strides([1.0, 3.0], section="apex", n=1, t_max=2.0)
    assert r.status[0] == Status.STRIDES
    assert r.t[0] == pytest.approx(3.0 / 9.81, abs=1e-9)
    assert r.x[0, 0] == pytest.approx(1.0 + 9.0 / (2 * 9.81), abs=1e-9)


# ----------------------------------------------------------------- Zeno, no way out, checks
def test_zeno_when_a_guard_retriggers_at_once(ball):
    system, cm = ball
    hybrid = Hybrid("stuck", modes=(Mode("fly"),), transitions=(
        Guard("fly", "ground", "fly", reset={"h": "0", "v": "v"}, name="pin"),))
    hy = compile_hybrid(cm, hybrid, system)
    r = hy.simulate([1.0, 0.0], np.linspace(0, 2, 21))
    assert r.status == Status.ZENO
    assert r.message.startswith("Zeno behaviour: transition 'pin' (fly --ground--> fly)")
    assert len(r.transitions) == 11  # the first, then max_zeno = 10 more at the same time
    assert r.t_reached == pytest.approx(math.sqrt(2 / 9.81), abs=1e-9)


def test_no_way_out_status(ball):
    system, cm = ball
    hybrid = Hybrid("down", modes=(Mode("fly"), Mode("rest", final=True)), transitions=(
        Guard("fly", "ground", "rest"),))
    hy = compile_hybrid(cm, hybrid, system)
    r = hy.simulate([1.0, 0.0], np.linspace(0, 1, 11))
    assert r.status == Status.SUCCESS and r.final_mode == 1
    # the same graph with "rest" not final: a dead end the compiled driver reports
    tables = hy.tables(None)
    tables.modes[1, _abi.M_FINAL] = 0
    try:
        r = hy.simulate([1.0, 0.0], np.linspace(0, 1, 11))
    finally:
        tables.modes[1, _abi.M_FINAL] = 1
    assert r.status == Status.NO_WAY_OUT
    assert "mode 'rest'" in r.message and r.t_reached == pytest.approx(math.sqrt(2 / 9.81))


@pytest.mark.parametrize("kw, needle", [
    (dict(modes=(Mode("a"), Mode("b")), transitions=(Guard("a", "e", "b"),)),
     "mode 'b' has no outgoing transition"),
    (dict(modes=(Mode("a"),), transitions=(Guard("a", "e", "c"),)), "target 'c' is not a mode"),
    (dict(modes=(Mode("a"),), transitions=(Guard("a", "e", "a"),), initial_mode="z"),
     "initial mode 'z'"),
    (dict(modes=(Mode("a"),), transitions=(Guard("a", "e", "a"), Guard("a", "e", "a", name="x"))),
     "two transitions leave mode 'a' on event 'e'"),
])
def test_structural_errors(kw, needle):
    with pytest.raises(ModelError, match=needle):
        Hybrid("h", **kw)


def test_name_errors(ball):
    system, cm = ball
    hybrid = Hybrid("h", modes=(Mode("a", params={"mass": 1.0}, events={"boom": {}}),),
                    transitions=(Guard("a", "ground", "a", reset={"height": "0"}),))
    with pytest.raises(ModelError) as err:
        compile_hybrid(cm, hybrid, system)
    msg = str(err.value)
    assert "3 problems" in msg and "'mass'" in msg and "'boom'" in msg and "'height'" in msg


def test_bad_reset_expression_is_a_clear_error(ball):
    system, cm = ball
    hybrid = Hybrid("h", modes=(Mode("a"),),
                    transitions=(Guard("a", "ground", "a", reset={"v": "__import__('os')"}),))
    with pytest.raises(ModelError, match="reset of `v`"):
        compile_hybrid(cm, hybrid, system)


# -------------------------------------------------------------------- linear-solve resets
@pytest.fixture(scope="module")
def rod():
    system, events, hybrid = H.rod()
    cm = compile_model(system, events=events)
    return cm, compile_hybrid(cm, hybrid, system)


def test_rod_impact_against_closed_form(rod):
    """The end of a falling, spinning rod strikes and sticks: velocities after the impact.

    Measured: 8.9e-16 against the angular-momentum closed form; asserted at 1e-12.
    """
    cm, hy = rod
    x0 = [0.0, 1.0, 0.5, 0.3, -1.0, 0.8]
    r = hy.simulate(x0, np.linspace(0, 1.0, 11), rtol=1e-10, atol=1e-12)
    assert r.status == Status.SUCCESS, r.message
    (tr,) = r.transitions
    x, y, th, vx, vy, w = tr.x_before
    assert y - 0.5 * math.sin(th) == pytest.approx(0.0, abs=1e-12)
    vxp, vyp, wp, _Lx, Ly = H.rod_closed_form(2.0, 1.0, th, vx, vy, w)
    np.testing.assert_allclose(tr.x_after[3:], [vxp, vyp, wp], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.x_after[:3], tr.x_before[:3])  # positions do not jump
    assert Ly > 0
    # the end's velocity is zero after the impact (J v+ = 0)
    end_v = (vxp + 0.5 * math.sin(th) * wp, vyp - 0.5 * math.cos(th) * wp)
    assert np.allclose(end_v, 0.0, atol=1e-12)
    # kinetic energy is lost, never gained
    def ke(v):
        return 0.5 * 2.0 * (v[0] ** 2 + v[1] ** 2) + 0.5 * (2.0 / 12) * v[2] ** 2
    assert ke(tr.x_after[3:]) < ke(tr.x_before[3:])


def test_rod_impulse_that_pulls_is_a_status(rod):
    """The end strikes slowly while the centre rises: sticking would need a pulling impulse.

    With th = 0.3, vy = 2 m/s up and w = 4.73 rad/s, the end moves down at 0.26 m/s, but the
    closed form's vertical impulse is negative: the contact cannot hold.
    """
    cm, hy = rod
    x0 = [0.0, 0.5 * math.sin(0.3) + 1e-3, 0.3, 0.0, 2.0, 4.73]
    r = hy.simulate(x0, np.linspace(0, 0.2, 11), rtol=1e-10, atol=1e-12)
    assert r.status == Status.IMPULSE_SIGN, r.message
    assert "`Ly` < 0" in r.message and "'impact'" in r.message
    x, y, th, vx, vy, w = r.x_final
    assert y - 0.5 * math.sin(th) == pytest.approx(0.0, abs=1e-12)
    assert H.rod_closed_form(2.0, 1.0, th, vx, vy, w)[4] < 0


def test_singular_impact_matrix_is_a_status(ball):
    system, cm = ball
    hybrid = Hybrid("h", modes=(Mode("a"), Mode("b", final=True)), transitions=(
        Guard("a", "ground", "b", solve=LinearReset(unknowns=("v",), A=(("m - m",),),
                                                    b=("v",))),))
    hy = compile_hybrid(cm, hybrid, system)
    r = hy.simulate([1.0, 0.0], np.linspace(0, 1, 11))
    assert r.status == Status.SINGULAR_IMPACT
    assert "transition 'a->b'" in r.message


def test_compiled_hybrid_pickles_to_a_fresh_process(slip, tmp_path):
    """A worker process restores it from its sources (no sympy, no system): the same bits."""
    import json
    import pickle
    import subprocess
    import sys

    cm, hy = slip
    blob = tmp_path / "hy.pkl"
    blob.write_bytes(pickle.dumps(hy))
    here = hy.strides([0.0, 1.0, 5.0, 0.0], cm.params(alpha=1.18), n=2)
    code = ("import json, pickle, sys; hy = pickle.load(open(sys.argv[1], 'rb')); "
            "r = hy.strides([0.0, 1.0, 5.0, 0.0], hy.model.params(alpha=1.18), n=2); "
            "print(json.dumps(r.x[0].tolist())); print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, str(blob)], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    assert json.loads(out[0]) == here.x[0].tolist()
    assert out[1] == "False"
