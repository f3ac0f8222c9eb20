"""The `slip-runner` model file against the independent scipy reference (tests/reference).

The model is a mechanism (a floating point mass) with a massless spring leg part, run by the
compiled hybrid engine; the return map is `gaits`' with a stride function built from
``CompiledHybrid.strides`` (tests/mechanisms/strides.py), on the section the file declares
(apex: body_vy = 0, body_x ignored, a held energy eliminating body_vx).

Measured at rtol = atol = 1e-12 (dopri5): at alpha = 68 deg the fixed point agrees with the
reference's brentq root to 7e-13 m, the multiplier to 3.6e-9 and the period to 3e-12 s; the
continuation over alpha = 1.15..1.21 rad puts the saddle-node at 66.305498 deg and the period
doubling at 68.853604 deg (the reference's 66.30550 and 68.85360); over 100 strides the energy
drifts by 1.8e-9 of E. Asserted: the issue's 1e-8 m, 1e-6 and 0.01 deg; 1e-8 of E.
"""

import math

import numpy as np
import pytest

from bondleg.runtime import load_model
from gaits import continuation, find_fixed_point
from tests.mechanisms.strides import HybridStride, OutputFn, map_for
from tests.reference import slip_runner as ref

ALPHA = math.radians(68.0)


@pytest.fixture(scope="module")
def model():
    return load_model("slip-runner")


def test_declared_names(model):
    spec = model.spec
    assert spec.default_phase == "run"
    cm = model.compiled()
    assert set(cm.state_names) == {"body_x", "body_y", "body_vx", "body_vy"}
    assert {"m", "l0", "k", "alpha", "g"} <= set(cm.param_names)
    assert "energy" in cm.output_names
    sec = spec.sections["apex"]
    assert (sec.phase, sec.event, sec.fixed, sec.ignore, sec.holds) == (
        "run", "apex", {"body_vy": 0.0}, ("body_x",), {"energy": "body_vx"})
    values = model.values("run")
    assert values == {} or all(k in cm.param_names for k in values)
    p = dict(zip(cm.param_names, cm.params(**values)))
    assert (p["m"], p["l0"], p["k"], p["g"]) == (80.0, 1.0, 20000.0, 9.81)
    assert p["alpha"] == pytest.approx(ALPHA, abs=1e-15)
    x0 = dict(zip(cm.state_names, model.initial_state("run")))
    assert x0 == {"body_x": 0.0, "body_y": 1.0, "body_vx": 5.0, "body_vy": 0.0}


def test_apex_fixed_point_and_multiplier_against_the_reference(model):
    rm = map_for(model, "apex")
    assert rm.reduced_names == ("body_y",)
    fp = find_fixed_point(rm)
    assert fp.ok and fp.stable, fp
    p = ref.params(20000.0, ALPHA)
    want = ref.fixed_points(p)[0]
    assert abs(fp.value("body_y") - want.y) < 1e-8
    assert abs(fp.value("body_vx") - want.vx) < 1e-8
    assert abs(fp.multipliers[0].real - want.multiplier) < 1e-6
    assert abs(fp.period - want.period) < 1e-8
    assert abs(fp.advance["body_x"] - want.stride_length) < 1e-8


def test_unheld_map_names_the_energy_multiplier(model):
    rm = map_for(model, "apex", hold=False)
    assert set(rm.reduced_names) == {"body_y", "body_vx"}
    fp = find_fixed_point(rm)
    assert fp.ok, fp
    assert abs(fp.floquet.trivial["energy"] - 1.0) < 1e-6, fp.floquet
    # Newton walks along the family of fixed points (one per energy): the other multiplier is
    # the fixed-energy map's slope at the energy of the point it found
    p = ref.params(20000.0, ALPHA)
    y = fp.value("body_y")
    E = ref.energy([0.0, y, fp.value("body_vx"), 0.0], p)
    assert abs(ref.apex_map(y, p, E)[0] - y) < 1e-8
    assert abs(fp.max_multiplier - abs(ref.slope(y, p, E))) < 1e-6


def test_energy_is_conserved_over_100_strides(model):
    cm, hy = model.compiled(), model.hybrid("run")
    p = cm.params(**model.values("run"))
    x0 = model.initial_state("run")
    s = hy.strides(x0, p, n=100, t_max=100.0, rtol=1e-12, atol=1e-12)
    assert s.status[0] == 2, s.messages[0]
    E = OutputFn(cm, "energy")(s.x_sections[0], p[None])
    E0 = 80.0 * 9.81 * 1.0 + 0.5 * 80.0 * 25.0
    assert np.max(np.abs(E - E0)) < 1e-8 * E0  # measured 1.8e-9 of E0 (3.2e-6 J)
    assert np.all(np.abs(s.x_sections[0][:, cm.state_names.index("body_vy")]) < 1e-9)


def test_stride_function_equals_the_reference_strides(model):
    cm, hy = model.compiled(), model.hybrid("run")
    p = cm.params(**model.values("run", overrides={"alpha": 1.2}))
    names = cm.state_names
    X = np.zeros((3, 4))
    for row, (y, vx) in enumerate([(1.0, 5.0), (1.1, 4.5), (0.98, 6.0)]):
        X[row, names.index("body_y")], X[row, names.index("body_vx")] = y, vx
    Xn, T, st = HybridStride(hy)(X, np.repeat(p[None], 3, axis=0))
    assert np.all(st == 0)
    order = [names.index(n) for n in ref.STATE_NAMES]
    for row in range(3):
        r = ref.stride(X[row, order], ref.params(20000.0, 1.2))
        assert r.status == 0
        np.testing.assert_allclose(Xn[row, order], r.state, rtol=0, atol=1e-9)
        assert abs(T[row] - r.period) < 1e-10


def test_stable_band_edges_at_20_kn_per_m(model):
    rm = map_for(model, "apex")
    cont = continuation(rm, "alpha", np.linspace(1.15, 1.21, 13))
    kinds = {e.kind: e.value for e in cont.events}
    assert "saddle-node" in kinds and "period-doubling" in kinds, cont.events
    # the reference's edges (docs/gaits.md): 66.30550 and 68.85360 deg, by brentq
    assert abs(math.degrees(kinds["saddle-node"]) - 66.30550) < 0.01
    assert abs(math.degrees(kinds["period-doubling"]) - 68.85360) < 0.01


def test_compiled_run_equals_the_mode_by_mode_run(model):
    """The shipped runner's compiled hybrid run (modes, guards and the touchdown reset in
    compiled code) equals the same run done mode by mode: each mode a plain compiled run
    (``CompiledModel.simulate``, its guards as terminal events) and the reset, the foot
    anchor at ``body + l0 (cos alpha, -sin alpha)``, applied in Python between them.
    Same tolerances (1e-10 / 1e-12); measured: bit for bit equal (states and the 7 transition
    times over one second, three and a half strides); asserted to 1e-12."""
    from tests.codegen.test_hybrid import _python_mode_by_mode

    cm, hy = model.compiled(), model.hybrid("run")
    p = cm.params(**model.values("run"))
    x0 = model.initial_state("run")
    te = np.linspace(0.0, 1.0, 101)
    r = hy.simulate(x0, te, p, rtol=1e-10, atol=1e-12)
    i = {n: k for k, n in enumerate(cm.state_names)}
    l0, alpha = p[cm.param_index["l0"]], p[cm.param_index["alpha"]]

    def reset(tr, xe, q):
        q = q.copy()
        if tr.name == "touchdown":
            q[cm.param_index["leg_foot_x"]] = xe[i["body_x"]] + l0 * math.cos(alpha)
            q[cm.param_index["leg_foot_y"]] = xe[i["body_y"]] - l0 * math.sin(alpha)
        return xe.copy(), q

    t, X, log = _python_mode_by_mode(cm, hy.hybrid, x0, te, p, 1e-10, 1e-12, reset)
    names = [tr.name for tr in r.transitions]
    assert names == [e[1] for e in log] and names[:4] == ["touchdown", "liftoff"] * 2
    np.testing.assert_allclose([tr.t for tr in r.transitions], [e[0] for e in log],
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.t, t)
    np.testing.assert_allclose(r.x, X, rtol=0, atol=1e-12)
