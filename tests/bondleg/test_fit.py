"""Fits: known parameters recovered from synthetic noisy data within their reported standard
errors; the command line, its JSON and its errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bondleg.runtime import load_model


@pytest.fixture(scope="module")
def msd():
    return load_model("msd")


def _data(model, truth, noise, seed):
    r = model.simulate(overrides=truth, x0={"q_spring": 0.1}, t_end=6.0, dt=0.05, rtol=1e-10,
                       atol=1e-12)
    rng = np.random.default_rng(seed)
    cm = model.compiled()
    return {"t": r.t[1:], "q_spring": r.x[1:, cm.state_index["q_spring"]]
            + noise * rng.standard_normal(len(r.t) - 1),
            "v_mass": r.x[1:, cm.state_index["v_mass"]]
            + noise * rng.standard_normal(len(r.t) - 1)}


def test_recovers_known_parameters(msd):
    truth = {"k": 3.0, "b": 0.5, "m": 1.3}
    hits = 0
    for seed in range(3):
        data = _data(msd, truth, 2e-3, seed)
        f = msd.fit(data, ["k", "b=0.01:5", "m=0.1:"], x0={"q_spring": 0.1}, rtol=1e-10,
                    atol=1e-12)
        assert f.success
        for name, v in truth.items():
            z = abs(f.params[name] - v) / f.stderr[name]
            assert z < 4.0, (name, f.params[name], f.stderr[name])
            hits += z < 2.0
        assert 1.0 < f.condition < 1e6
        # the estimated noise level is the one put in
        assert abs(f.rms / 2e-3 - 1) < 0.2
    assert hits >= 7  # of 9 estimates, about 95 % within 2 standard errors


def test_sensitivities_and_differences_agree(msd):
    data = _data(msd, {"k": 3.0, "b": 0.5}, 1e-3, 7)
    a = msd.fit(data, ["k", "b"], x0={"q_spring": 0.1}, rtol=1e-10, atol=1e-12)
    b = msd.fit(data, ["k", "b"], x0={"q_spring": 0.1}, rtol=1e-10, atol=1e-12, jacobian="fd")
    for k in ("k", "b"):
        assert abs(a.params[k] - b.params[k]) < 1e-3 * a.stderr[k] + 1e-9


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bondleg.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def test_cli(tmp_path, msd):
    data = _data(msd, {"k": 3.0, "b": 0.5}, 1e-3, 11)
    csv = tmp_path / "data.csv"
    rows = np.column_stack([data["t"], data["q_spring"]])
    np.savetxt(csv, rows, delimiter=",", header="t,q_spring", comments="")
    out = tmp_path / "fit.json"
    r = _cli("fit", "--model", "msd", "--x0", "q_spring=0.1", "--target", str(csv), "--fit", "k",
             "--fit", "b=0.1:2", "--rtol", "1e-10", "--atol", "1e-12", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert set(d["params"]) == {"k", "b"} and set(d["stderr"]) == {"k", "b"}
    assert d["n_evals"] >= 2 and d["cost"] >= 0
    assert abs(d["params"]["k"] - 3.0) < 4 * d["stderr"]["k"]


def test_cli_errors(tmp_path):
    csv = tmp_path / "bad.csv"
    csv.write_text("t,q_spring\n0.1,0.2\n0.2,zero\n")
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k")
    assert r.returncode == 2 and "line 3, column `q_spring`: 'zero' is not a number" in r.stderr
    csv.write_text("t,q_spring\n0.1,0.2\n")
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "kk")
    assert r.returncode == 2 and "`--fit kk`: not a parameter of model 'msd'" in r.stderr
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k=2:1")
    assert r.returncode == 2 and "the lower bound must be below the upper one" in r.stderr
    csv.write_text("time,x\n0.1,0.2\n")
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k")
    assert r.returncode == 2 and "has no `t` column" in r.stderr


def test_derived_defaults_follow_the_fitted_parameter():
    """Fitting the lower link's mass of the double pendulum moves its inertia J2 = m2 l2^2/12
    with it (as `--set m2=...` does): the fit recovers the mass of data made at m2 = 0.7,
    and its total-derivative Jacobian gives the same optimum as scipy's differences."""
    dp = load_model("double-pendulum")
    x0 = {"link1_theta": 0.4, "link2_theta": -0.3}
    run = dp.simulate(overrides={"m2": 0.7}, x0=x0, t_end=1.0, dt=0.05, rtol=1e-11,
                      atol=1e-12)
    cm = dp.compiled()
    data = {"t": run.t[1:], "link2_theta": run.x[1:, cm.state_index["link2_theta"]]}
    f = dp.fit(data, ["m2=0.1:3"], x0=x0, rtol=1e-11, atol=1e-12)
    assert f.follow == ("J2",)
    # measured: 4e-10 off (the data are exact up to the integrator's error)
    assert abs(f.params["m2"] - 0.7) < 1e-7
    g = dp.fit(data, ["m2=0.1:3"], x0=x0, rtol=1e-11, atol=1e-12, jacobian="fd")
    assert abs(g.params["m2"] - 0.7) < 1e-6
    # held: with J2 given a value, the mass alone moves, and 0.7 no longer fits exactly
    h = dp.fit(data, ["m2=0.1:3"], x0=x0, rtol=1e-11, atol=1e-12,
               overrides={"J2": 0.5 * 0.56**2 / 12})
    assert h.follow == () and h.cost > 1e3 * f.cost


def test_target_errors(tmp_path, msd):
    def err(text, *fit, **kw):
        csv = tmp_path / "t.csv"
        csv.write_text(text)
        with pytest.raises(Exception) as e:
            msd.fit(str(csv), list(fit) or ["k"], **kw)
        return str(e.value)

    assert "column 'x' is not a state or output of model 'msd'" in err(
        "t,q_spring,x\n0.1,0.2,1\n")
    assert "(did you mean q_spring," in err("t,q_sprin\n0.1,0.2\n")
    assert "line 4: t = 0.2 is not after the previous row's t = 0.3" in err(
        "t,q_spring\n0.1,0.2\n0.3,1\n0.2,2\n")
    assert "line 2: t = -0.1 is negative" in err("t,q_spring\n-0.1,0.2\n")
    assert "line 3, column `q_spring`: 'nan' is not finite" in err(
        "t,q_spring\n0.1,0.2\n0.3,nan\n")
    assert "line 3: 1 fields; the header has 2" in err("t,q_spring\n0.1,0.2\n0.3\n")
    assert "the fit starts from k = 4, outside the bounds" in err(
        "t,q_spring\n0.1,0.2\n", "k=5:9")
    assert "`--columns v_mass`: the target has no column 'v_mass'" in err(
        "t,q_spring\n0.1,0.2\n", columns=["v_mass"])


def test_cli_target_errors(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("t,q_spring,x\n0.1,0.2,1\n")
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k")
    assert r.returncode == 2 and "error: the target's column 'x'" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("bondleg fit: error: "), r.stderr
    csv.write_text("t,q_spring\n0.1,0.2\n0.1,0.3\n")
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k=a:1")
    assert r.returncode == 2 and "`--fit k=a:1` (lower bound): 'a' is not a number" in r.stderr
    r = _cli("fit", "--model", "msd", "--target", str(csv), "--fit", "k")
    assert r.returncode == 2 and "line 3: t = 0.1 is not after" in r.stderr


def test_hybrid_phases_and_sequences_are_refused(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("t,th1\n0.1,0.2\n")
    with pytest.raises(Exception, match="phase 'step' of 'linkage-leg' is a phase sequence; a "
                       "fit runs one smooth phase at a time: give --phase stance or swing"):
        load_model("linkage-leg").fit(str(csv), ["kp"], "step")
    with pytest.raises(Exception, match="phase 'step' of 'linkage-leg' is a phase sequence; "
                       "sensitivities follow one smooth phase"):
        load_model("linkage-leg").sensitivities("step", wrt=["kp"])
