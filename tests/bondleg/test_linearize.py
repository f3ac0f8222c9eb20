"""Linearisation: the double pendulum's small oscillations against their closed form, the
Linkage Leg against differences, JSON and text, StateSpace objects, the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bondleg.runtime import load_model
from tests.reference.double_pendulum_modes import double_pendulum_frequencies


@pytest.fixture(scope="module")
def dp():
    return load_model("double-pendulum")


def test_double_pendulum_frequencies(dp):
    lin = dp.linearize(equilibrium=True)
    v = lin.values
    w1, w2 = double_pendulum_frequencies(v["m1"], v["m2"], v["l1"], v["l2"], v["J1"], v["J2"],
                                         v["g"])
    np.testing.assert_allclose(lin.x0[2:], [-np.pi / 2, -np.pi / 2], atol=1e-12)
    wn, zeta = lin.oscillations()
    # measured: 1e-15 relative (3.8071860 and 10.080858 rad/s)
    np.testing.assert_allclose(wn, [w1, w2], rtol=1e-12)
    np.testing.assert_allclose(zeta, 0.0, atol=1e-12)
    # heavier lower link, through --set: the closed form moves with it
    lin2 = dp.linearize(equilibrium=True, overrides={"m2": 2.0})
    w1b, w2b = double_pendulum_frequencies(v["m1"], 2.0, v["l1"], v["l2"], v["J1"],
                                           2.0 * v["l2"] ** 2 / 12, v["g"])
    np.testing.assert_allclose(lin2.oscillations()[0], [w1b, w2b], rtol=1e-12)


def test_outputs_and_state_space(dp):
    lin = dp.linearize(equilibrium=True)
    assert lin.outputs == ("th1", "th2")
    np.testing.assert_array_equal(lin.C, [[0, 0, 1, 0], [0, 0, -1, 1]])
    assert lin.B.shape == (4, 0) and lin.D.shape == (2, 0)
    ss = lin.to_scipy()
    np.testing.assert_array_equal(ss.A, lin.A)
    assert ss.B.shape == (4, 1) and not ss.B.any()  # scipy needs one input: a zero column
    d = lin.to_dict()
    assert [len(r) for r in d["A"]] == [4] * 4 and len(d["eigenvalues"]) == 4
    assert "w_n rad/s" in lin.to_text()


def test_control_state_space(dp):
    control = pytest.importorskip("control")
    sys_ = dp.linearize(equilibrium=True).to_control()
    assert isinstance(sys_, control.StateSpace)
    assert sys_.nstates == 4


def test_leg_against_differences():
    """A and B of the Linkage Leg (stance, case 3) against central differences of the rhs."""
    leg = load_model("linkage-leg")
    lin = leg.linearize("stance", 3)
    cm = leg.compiled()
    run = leg.prepare("stance", 3)
    p = run["p"]
    x = lin.x0
    n = len(x)
    ref = np.zeros((n, n))
    for j in range(n):
        h = 1e-5 * max(1.0, abs(x[j]))
        e = np.zeros(n)
        e[j] = h
        ref[:, j] = (cm.rhs(0.0, x + e, p, lin.u0) - cm.rhs(0.0, x - e, p, lin.u0)) / (2 * h)
    # measured: 4e-9 of the largest entry (the differences' truncation error)
    np.testing.assert_allclose(lin.A, ref, rtol=1e-6, atol=1e-7 * np.abs(ref).max())
    Bref = (cm.rhs(0.0, x, p, lin.u0 + 1e-3) - cm.rhs(0.0, x, p, lin.u0 - 1e-3)) / 2e-3
    np.testing.assert_allclose(lin.B[:, 0], Bref, rtol=1e-9, atol=1e-9)


def test_trajectory(dp):
    tl = dp.linearize(trajectory=True, t_end=0.5, dt=0.1)
    assert tl.A.shape == (6, 4, 4) and tl.C.shape == (6, 2, 4)
    point = dp.linearize(x0=dict(zip(tl.states, tl.x[3])))
    np.testing.assert_allclose(tl.A[3], point.A, rtol=1e-13, atol=1e-13)
    assert json.loads(tl.to_json())["trajectory"] is True


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "bondleg.cli", *args], capture_output=True,
                          text=True, timeout=600)


def test_cli_json(tmp_path):
    out = tmp_path / "lin.json"
    r = _cli("linearize", "--model", "double-pendulum", "--equilibrium", "--format", "json",
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    for k in ("states", "inputs", "outputs", "x0", "A", "B", "C", "D", "eigenvalues"):
        assert k in d
    # no "-0.0" in the file (exact zeros of the double pendulum's kinematic rows)
    assert "-0.0," not in out.read_text() and "-0.0]" not in out.read_text()
    w = sorted(abs(complex(a, b)) for a, b in d["eigenvalues"])
    np.testing.assert_allclose(w[::2], double_pendulum_frequencies(
        0.5, 0.5, 0.45, 0.56, 0.5 * 0.45**2 / 12, 0.5 * 0.56**2 / 12, 9.81), rtol=1e-12)


def test_cli_errors():
    r = _cli("linearize", "--model", "double-pendulum", "--u", "torque=1")
    assert r.returncode == 2 and "is not an input of the model; inputs: (none)" in r.stderr
    r = _cli("linearize", "--model", "double-pendulum", "--outputs", "th9")
    assert r.returncode == 2 and "unknown output 'th9'" in r.stderr
    # a pendulum driven by a constant torque larger than gravity can hold: no equilibrium
    r = _cli("linearize", "--model", "msd", "--set", "k=0", "--set", "F=1", "--equilibrium")
    assert r.returncode == 1 and "Newton found no equilibrium" in r.stderr
