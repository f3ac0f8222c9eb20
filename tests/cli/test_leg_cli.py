"""`bondleg simulate --model linkage-leg ...` writes the documented CSV and plot."""

import numpy as np
import pytest

from bondleg.cli import main


def _read(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_stance_runs_to_liftoff(tmp_path, capsys):
    out = tmp_path / "stance.csv"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "stance", "--case", "3",
                 "--out", str(out)]) == 0
    header, data = _read(out)
    assert header[:5] == ["t", "x", "y", "th1", "th2"]
    np.testing.assert_allclose(data[:, 0], 1e-3 * np.arange(len(data)), atol=1e-12)
    assert 0.14 < data[-1, 0] < 0.18  # ends at lift-off (about 0.156 s)
    assert data[0, 1] == 0 and data[0, 2] == 0  # hip position relative to t = 0
    assert abs(np.degrees(data[0, 4]) + 102) < 1e-6
    assert "lift-off at" in capsys.readouterr().out


def test_swing_with_zeroed_elements_bonds_and_plot(tmp_path):
    out, fig = tmp_path / "swing.csv", tmp_path / "swing.png"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "swing", "--case", "1",
                 "--zero", "m2,m4", "--dt", "0.01", "--out", str(out), "--plot", str(fig),
                 "--bonds"]) == 0
    header, data = _read(out)
    assert len(data) == 64 and abs(data[-1, 0] - 0.63) < 1e-12  # 0.63 s at 10 ms
    assert "P_thigh_J" in header and "P_knee_spring" in header
    assert fig.stat().st_size > 10_000


def test_set_and_t_end(tmp_path):
    out = tmp_path / "s.csv"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "swing", "--set", "m1=0.7",
                 "--t-end", "0.1", "--out", str(out)]) == 0
    _, data = _read(out)
    assert abs(data[-1, 0] - 0.1) < 1e-12


def test_step(tmp_path):
    out = tmp_path / "step.csv"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "step", "--out", str(out)]) == 0
    header, data = _read(out)
    assert header[-1] == "stance"
    assert data[0, -1] == 0 and data[-1, -1] == 1
    assert 0.74 < data[-1, 0] < 0.86


@pytest.mark.parametrize("argv,msg", [
    (["--zero", "m7"], "unknown element(s) ['m7']"),
    (["--set", "mass=1"], "unknown parameter 'mass'"),
    (["--case", "9"], "case"),
])
def test_bad_input_is_a_clear_error(tmp_path, capsys, argv, msg):
    rc = main(["simulate", "--model", "linkage-leg", "--out", str(tmp_path / "x.csv"), *argv])
    assert rc == 1
    assert msg in capsys.readouterr().err
