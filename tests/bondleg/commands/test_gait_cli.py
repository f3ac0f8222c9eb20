"""``bondleg gait`` on a spring-mass runner and a compass walker, against independent references.

The models are the shipped ``slip-runner`` and ``compass-walker``. References (tests/reference, importing nothing
of the project): the fixed-energy apex map of the runner by ``solve_ivp`` with events
(:mod:`tests.reference.slip_runner`), the walker's own Lagrangian and impact law
(:mod:`tests.reference.compass_walker`).
"""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest

from bondleg.cli import main
from bondleg.commands._common import RUN_FLAGS
from tests.reference import compass_walker as cw
from tests.reference import slip_runner as ref

SLIP = "slip-runner"
WALKER = "compass-walker"
DEG = math.pi / 180.0


def _run(capsys, *argv):
    """(exit code, stdout, stderr without the one-time compile notes, which start "bondleg: ";
    a first use of the batch integrator in a fresh cache prints one)."""
    code = main(["gait", *argv])
    out = capsys.readouterr()
    err = "".join(ln for ln in out.err.splitlines(keepends=True) if not ln.startswith("bondleg: "))
    return code, out.out, err


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def slip_reference_68():
    """The reference's fixed points at k = 20 kN/m, alpha = 68 deg (E of the default apex)."""
    return ref.fixed_points(ref.params(20000.0, 68 * DEG))


def test_run_flags_are_simulates_own():
    """gait and simulate share one definition of every run flag (one function adds them)."""
    from bondleg.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if a.dest == "command").choices

    def flags(p):
        return {s: (a.dest, a.default, a.type, a.choices, a.help, a.metavar, a.nargs,
                    type(a).__name__) for a in p._actions for s in a.option_strings}

    sim, gait = flags(subs["simulate"]), flags(subs["gait"])
    shared = RUN_FLAGS + ("--strides", "--section")
    for flag in shared:
        assert flag in sim and gait.get(flag) == sim[flag], flag


def test_slip_fixed_point_and_multiplier_against_scipy(capsys, tmp_path, slip_reference_68):
    """At k = 20 kN/m, alpha = 68 deg: the lower (stable) fixed point of the apex map within
    1e-8 m of the reference and its multiplier within 1e-6 (measured: 2e-11 m, 3e-9)."""
    out = tmp_path / "fp.csv"
    code, text, err = _run(capsys, "--model", SLIP, "--section", "apex", "--hold", "energy",
                           "--set", "k=20000", "--set", f"alpha={68 * DEG!r}", "--out", str(out))
    assert code == 0, err
    (row,) = _rows(out)
    lower = slip_reference_68[0]
    assert row["status"] == "0" and row["stable"] == "1"
    assert abs(float(row["fp.body_y"]) - lower.y) < 1e-8
    assert abs(float(row["fp.body_vx"]) - lower.vx) < 1e-8
    assert float(row["fp.body_vy"]) == 0.0
    assert abs(float(row["max_multiplier"]) - abs(lower.multiplier)) < 1e-6
    assert abs(float(row["multipliers"]) - lower.multiplier) < 1e-6
    assert abs(float(row["period"]) - lower.period) < 1e-8
    assert abs(float(row["advance.body_x"]) - lower.stride_length) < 1e-8
    # the trivial multipliers are named: the section's 0, the cyclic 1, the held 1
    assert "0(body_vy: the section apex)" in row["trivial_multipliers"]
    assert "1(body_x: cyclic)" in row["trivial_multipliers"]
    assert "1(energy: held)" in row["trivial_multipliers"]
    assert "stable" in text and "trivial multipliers" in text


def test_issue_command_band_at_20_kn(capsys, tmp_path):
    """The issue's command: the continuation over alpha = 1.15..1.21 rad at k = 20 kN/m finds
    the stable band within 0.01 deg of the reference's edges 66.30550 and 68.85360 deg (the
    saddle-node and the period doubling, tests/reference/slip_runner.py `stable_band`;
    measured here within 1e-4 deg), and one CSV row per value."""
    out = tmp_path / "gait.csv"
    code, text, err = _run(capsys, "--model", SLIP, "--section", "apex", "--hold", "energy",
                           "--set", "k=20000", "--vary", "alpha=1.15:1.21:13", "--out", str(out))
    assert code == 0, err
    rows = _rows(out)
    assert len(rows) == 13
    assert [round(float(r["alpha"]), 12) for r in rows] == [
        round(v, 12) for v in np.linspace(1.15, 1.21, 13)]
    for col in ("status", "fp.body_x", "fp.body_y", "fp.body_vx", "fp.body_vy", "period",
                "max_multiplier", "stable"):
        assert col in rows[0]
    m = re.search(r"stable for alpha in \[([0-9.eE+-]+), ([0-9.eE+-]+)\]", text)
    assert m, text
    lo, hi = float(m.group(1)) / DEG, float(m.group(2)) / DEG
    assert abs(lo - 66.30550) < 0.01 and abs(hi - 68.85360) < 0.01
    assert "saddle-node" in text and "period-doubling" in text
    # below the band no fixed point (status 1), inside stable, above unstable
    st = [(float(r["alpha"]) / DEG, r["status"], r["stable"]) for r in rows]
    assert all(s != "0" for a, s, _ in st if a < lo)
    assert all(s == "0" and k == "1" for a, s, k in st if lo < a < hi)
    assert all(s == "0" and k == "0" for a, s, k in st if a > hi)


def test_compass_walker_period_one_gait(capsys, tmp_path):
    """The walker's period-one gait: the fixed point, the period and the multipliers of the
    reference's own Lagrangian and impact law (root finding and Richardson slopes), within
    1e-8 and 1e-6 (measured: 1.4e-9, 3e-8)."""
    out = tmp_path / "walk.csv"
    code, text, err = _run(capsys, "--model", WALKER, "--section", "heel-strike", "--out",
                           str(out))
    assert code == 0, err
    (row,) = _rows(out)
    gfp = cw.fixed_point(cw.params())
    assert row["status"] == "0" and row["stable"] == "1"
    assert abs(float(row["period"]) - gfp.period) < 1e-8
    got = np.array([complex(m.replace("j", "j")) for m in row["multipliers"].split(";")])
    assert np.max(np.abs(np.sort_complex(got) - np.sort_complex(gfp.multipliers))) < 1e-6
    assert abs(float(row["max_multiplier"]) - np.max(np.abs(gfp.multipliers))) < 1e-6
    if all(f"fp.{s}" in row for s in cw.STATE_NAMES):  # the reference's names
        x = np.array([float(row[f"fp.{s}"]) for s in cw.STATE_NAMES])
        assert np.max(np.abs(x - gfp.state)) < 1e-8
    assert "the section" in row["trivial_multipliers"]


def _compare(ra, rb, tol):
    """Two CSV rows of the same gait agree: status, stability, numbers to `tol`."""
    assert ra.keys() == rb.keys()
    for k in ra:
        if k.startswith("fp.") or k in ("period", "max_multiplier") or k.startswith("advance."):
            assert abs(float(ra[k]) - float(rb[k])) <= tol, (k, ra[k], rb[k])
        elif k == "multipliers":
            a = np.sort_complex([complex(m) for m in ra[k].split(";")])
            b = np.sort_complex([complex(m) for m in rb[k].split(";")])
            assert np.max(np.abs(a - b)) <= tol, (a, b)
        elif k != "trivial_multipliers":
            assert ra[k] == rb[k], k


@pytest.mark.parametrize("argv, declared, tol", [
    # the runner: the same map either way (body_vy fixed, body_x cyclic, energy by body_vx)
    (["--model", SLIP, "--section", "apex", "--hold", "energy"], "section apex (declared)", 0.0),
    # the walker: the declared relation heel_strike_gap = 0 or the plane found from the probe
    # strides eliminate swing_theta (measured: 1e-12 apart)
    (["--model", WALKER, "--section", "heel-strike"], "section heel-strike (declared)", 1e-9),
])
def test_declared_and_detected_sections_give_the_same_gait(capsys, tmp_path, argv, declared,
                                                           tol):
    """The model's [sections] declaration (used by default) and the choices found from the
    strides (--detect) give the same fixed point, period and multipliers; only the detected
    run notes what it found."""
    a, b = tmp_path / "declared.csv", tmp_path / "detected.csv"
    code, text, err = _run(capsys, *argv, "--out", str(a))
    assert code == 0, err
    assert declared in text and "note" not in text
    code, text2, err = _run(capsys, *argv, "--detect", "--out", str(b))
    assert code == 0, err
    assert "(declared)" not in text2 and "note:" in text2
    (ra,), (rb,) = _rows(a), _rows(b)
    assert ra["status"] == "0" and ra["stable"] == "1"
    _compare(ra, rb, tol)
    # the flags give the same choices as the declaration
    c = tmp_path / "flags.csv"
    if "apex" in argv:
        code, text3, err = _run(capsys, *argv[:-1], "energy:body_vx", "--ignore", "body_x",
                                "--detect", "--out", str(c))
        assert code == 0 and "note" not in text3, err
        _compare(ra, _rows(c)[0], 0.0)


def test_unheld_runner_names_its_conserved_energy(capsys, tmp_path):
    """Without --hold the declared `conserved = ["energy"]` names the energy's multiplier 1
    (measured 1 - 1e-6 from finite differences) among the trivial ones."""
    out = tmp_path / "unheld.csv"
    code, text, err = _run(capsys, "--model", SLIP, "--out", str(out))
    assert code == 0, err
    (row,) = _rows(out)
    assert "1(energy: conserved)" in row["trivial_multipliers"]
    mus = dict(reversed(m.rstrip(")").split("(")) if "(" in m else ("", m)
               for m in row["multipliers"].split(";"))
    assert abs(float(mus["energy"]) - 1.0) < 1e-5  # named by the map's conserved quantity
    assert float(row["max_multiplier"]) == pytest.approx(abs(float(mus[""])), abs=0)


@pytest.mark.parametrize("argv, expect", [
    (["--section", "nope"], "`--section nope`: not an event"),
    (["--ignore", "body_z"], "`--ignore body_z`: `body_z` is not a state"),
    (["--hold", "power"], "`--hold power`: not an output"),
    (["--hold", "energy:body_q"], "is not a state"),
    (["--hold", "energy:body_x", "--ignore", "body_x"], "body_x is already ignored"),
    (["--hold", "energy:"], "expected OUTPUT or OUTPUT:STATE"),
    (["--vary", "alpha=1.1"], "expected NAME=START:STOP:N"),
    (["--vary", "alpha=1.1:1.2:x"], "N must be a whole number"),
    (["--vary", "beta=1:2:3"], "`--vary beta=...`: not a parameter"),
    (["--vary", "k=1:2:2", "--vary", "k=1:2:2"], "twice"),
    (["--dt", "0.01"], "`--dt` sets an output grid"),
    (["--workers", "2"], "`--workers` runs the cells of a stability map"),
    (["--phase", "nope"], "has no phase 'nope'"),
    (["--x0", "body_y=0.5"], "the stride from the initial state"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, expect):
    code, text, err = _run(capsys, "--model", SLIP, *argv)
    assert code == 2, (argv, err)
    assert expect in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_failed_first_stride_names_the_events_it_met(capsys):
    """A walker on a 0.5 rad uphill slope falls from its default state: the refusal says the
    stride ended at the terminal `fall` event, and when (the same time a plain run reports)."""
    code, text, err = _run(capsys, "--model", "compass-walker", "--section", "heel-strike",
                           "--set", "gamma=-0.5")
    assert code == 2 and err.count("\n") == 1, err
    hit = re.search(r"fall at ([0-9.]+) s", err)
    assert hit and "give an initial state on a gait" in err, err
    from bondleg.runtime import load_model

    run = load_model("compass-walker").simulate(overrides={"gamma": -0.5}, t_end=3.0)
    assert float(hit.group(1)) == pytest.approx(float(run.t_events["fall"][0]), rel=1e-5)


def test_a_phase_that_is_not_hybrid_and_an_output_not_conserved(capsys):
    code, _t, err = _run(capsys, "--model", "msd")
    assert code == 2 and "has no hybrid phase" in err
    code, _t, err = _run(capsys, "--model", "slip")
    assert code == 2 and "has no hybrid phase" in err
    # the walker loses energy at every heel strike: holding it is refused
    code, _t, err = _run(capsys, "--model", WALKER, "--hold", "energy")
    assert code == 2 and "does not conserve energy" in err, err


def test_no_fixed_point_is_exit_1(capsys, tmp_path):
    """Below the band (alpha < 66.3 deg at k = 20 kN/m) Newton finds nothing: exit 1, and the
    CSV still says why for every point."""
    out = tmp_path / "none.csv"
    code, text, err = _run(capsys, "--model", SLIP, "--hold", "energy", "--vary",
                           "alpha=1.12:1.14:2", "--out", str(out))
    assert code == 1
    assert "no fixed point converged" in err
    rows = _rows(out)
    assert [r["status"] for r in rows] != ["0", "0"] and all(r["message"] for r in rows)


def test_model_gait_api_and_pickled_map():
    """Model.gait gives the CLI's fixed point; the return map pickles (for worker processes)
    and the unpickled one evaluates the same strides bit for bit."""
    import pickle

    from bondleg.gait import setup_gait
    from bondleg.runtime import load_model

    model = load_model(SLIP)
    res = model.gait(hold=[("energy", None)], overrides={"alpha": 68 * DEG})
    fp = res.points[0]
    assert fp.ok and fp.stable
    setup = setup_gait(model, hold=[("energy", None)], overrides={"alpha": 68 * DEG})
    rmap = pickle.loads(pickle.dumps(setup.rmap))
    z = np.array([[fp.value("body_y")], [0.95]])
    a = setup.rmap.evaluate(z)
    b = rmap.evaluate(z)
    assert np.array_equal(a.z_next, b.z_next) and np.array_equal(a.period, b.period)
