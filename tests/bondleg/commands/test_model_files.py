"""Users' own models from the command line: a TOML model file, a Python builder, an equations file.

The four-bar written by a user (as the README shows it) runs with no hand assembly; its
trajectory equals the shipped example's and closes its loop; bad states are refused naming the
loop; every command takes the file.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bondleg.cli import main

FOURBAR = """\
name = "my-fourbar"
description = "crank-rocker four-bar"
ground = { A = [0, 0], D = [0.30, 0] }
joints = [
  { a = "ground.A", b = "crank.A" },
  { a = "crank.B", b = "coupler.B" },
  { a = "coupler.C", b = "rocker.C" },
  { a = "rocker.D", b = "ground.D" },
]
torques = [{ name = "motor", joint = "A", torque = "2.0 - 0.5*crank_omega" }]

[bodies]
crank   = { mass = 0.5, inertia = "slender", points = { A = [0, 0], B = [0.10, 0] } }
coupler = { mass = 1.0, inertia = "slender", points = { B = [0, 0], C = [0.35, 0] } }
rocker  = { mass = 0.8, inertia = "slender", points = { D = [0, 0], C = [0.25, 0] } }

[initial.default]
crank_theta = 0.0
crank_omega = 0.0
assembly = { C = "elbow-up" }
"""


def _csv(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


@pytest.fixture
def fourbar_file(tmp_path):
    p = tmp_path / "fourbar.toml"
    p.write_text(FOURBAR)
    return p


def test_users_fourbar_file_runs_as_the_example(fourbar_file, tmp_path):
    assert len(FOURBAR.strip().splitlines()) <= 25
    out = tmp_path / "f.csv"
    assert main(["simulate", "--model", str(fourbar_file), "--t-end", "2", "--out", str(out)]) == 0
    mine = _csv(out)
    assert {"crank_theta", "rocker_theta", "loop_D_x", "loop_D_y"} <= set(mine)
    assert main(["simulate", "--model", "fourbar", "--t-end", "2", "--out",
                 str(tmp_path / "e.csv")]) == 0
    ref = _csv(tmp_path / "e.csv")
    # the same mechanism: identical numbers (measured: 0)
    np.testing.assert_array_equal(mine["crank_theta"], ref["crank_theta"])
    # the loop stays closed (measured 2e-11 m at the default tolerances with the drift hold)
    assert np.max(np.abs(mine["loop_D_x"])) < 1e-8 and np.max(np.abs(mine["loop_D_y"])) < 1e-8
    # the crank turns (the motor drives it through more than a revolution in 2 s)
    assert mine["crank_theta"][-1] > 2 * np.pi


def test_given_coordinates_are_assembled_and_open_loops_refused(fourbar_file, tmp_path, capsys):
    out = tmp_path / "a.csv"
    assert main(["simulate", "--model", str(fourbar_file), "--t-end", "0.1", "--x0",
                 "crank_theta=1.0", "--out", str(out)]) == 0
    d = _csv(out)
    assert d["crank_theta"][0] == 1.0 and abs(d["loop_D_x"][0]) < 1e-12
    assert main(["simulate", "--model", str(fourbar_file), "--t-end", "0.1", "--x0",
                 "crank_theta=1.0", "--x0", "rocker_theta=0.1", "--x0", "coupler_theta=0.2",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "`D`" in err and "do not close" in err  # names the loop that cannot be closed


def test_every_command_takes_a_model_file(fourbar_file, tmp_path, capsys):
    assert main(["equations", "--model", str(fourbar_file), "--format", "json"]) == 0
    eq = json.loads(capsys.readouterr().out)
    assert eq["states"][:2] == ["crank_omega", "crank_theta"]
    assert main(["draw", "--model", str(fourbar_file), "--out", str(tmp_path / "g.png")]) == 0
    assert main(["compile", "--model", str(fourbar_file), "--emit", "c", "--out",
                 str(tmp_path / "c")]) == 0
    assert (tmp_path / "c" / "my_fourbar.c").exists()
    assert main(["models", "--model", str(fourbar_file)]) == 0
    assert "removable elements (--zero): crank_m, crank_J" in capsys.readouterr().out


def test_zeroed_body_mass(fourbar_file, tmp_path):
    out = tmp_path / "z.csv"
    assert main(["simulate", "--model", str(fourbar_file), "--t-end", "0.5", "--zero",
                 "coupler_m,coupler_J", "--out", str(out)]) == 0
    base = tmp_path / "b.csv"
    assert main(["simulate", "--model", str(fourbar_file), "--t-end", "0.5", "--out",
                 str(base)]) == 0
    assert not np.allclose(_csv(out)["crank_theta"], _csv(base)["crank_theta"])


def test_python_builder(tmp_path):
    (tmp_path / "fourbar.toml").write_text(FOURBAR)
    (tmp_path / "build.py").write_text(
        "from pathlib import Path\n"
        "from mechanisms.model_file import read_model_file\n"
        "def make():\n"
        "    return read_model_file(Path(__file__).with_name('fourbar.toml'))\n")
    out = tmp_path / "p.csv"
    assert main(["simulate", "--model", f"{tmp_path / 'build.py'}:make", "--t-end", "0.2",
                 "--out", str(out)]) == 0
    assert "loop_D_x" in _csv(out)


def test_equations_file_round_trip(tmp_path, capsys):
    """`bondleg equations --format json` is a model another tool can hand back."""
    assert main(["equations", "--model", "msd", "--format", "json"]) == 0
    path = tmp_path / "msd.json"
    path.write_text(capsys.readouterr().out)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", "--model", "msd", "--t-end", "3", "--x0", "q_spring=0.1",
                 "--out", str(a)]) == 0
    assert main(["simulate", "--model", str(path), "--t-end", "3", "--x0", "q_spring=0.1",
                 "--out", str(b)]) == 0
    np.testing.assert_allclose(_csv(a)["q_spring"], _csv(b)["q_spring"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("text, message", [
    (FOURBAR.replace('b = "coupler.B"', 'b = "couplr.B"'), "couplr"),
    (FOURBAR.replace("mass = 0.5", "mass = -0.5"), "mass"),
    (FOURBAR.replace('torque = "2.0 - 0.5*crank_omega"',
                     "torque = \"__import__('os').system('touch PWNED')\""), "torque"),
    (FOURBAR + "\nunknown_table = 1\n", "unknown_table"),
    (FOURBAR.replace("[bodies]", "[bodies"), "TOML syntax error"),
])
def test_bad_model_files(text, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["simulate", "--model", str(p), "--t-end", "0.1", "--out", "o.csv"]) == 2
    err = capsys.readouterr().err
    # progress notes ("bondleg: compiling ...", when a compile takes over 2 s) are not the error
    err = "".join(ln for ln in err.splitlines(True) if not ln.startswith("bondleg: "))
    assert message in err and str(p) in err and err.count("\n") == 1, err
    assert not (tmp_path / "PWNED").exists() and not (tmp_path / "o.csv").exists()
