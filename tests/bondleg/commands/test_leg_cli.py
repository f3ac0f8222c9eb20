"""`bondleg simulate --model linkage-leg ...`: the generic simulate on the leg's phases.

The CSV is the same for every model: t, (phase for a sequence), every state, the named outputs.
"""

import numpy as np
import pytest

from bondleg.cli import main


def _read(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_stance_runs_to_liftoff(tmp_path, capsys):
    out = tmp_path / "stance.csv"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "stance", "--params", "3",
                 "--out", str(out)]) == 0
    header, data = _read(out)
    assert header[0] == "t" and header[-5:] == ["th1", "th2", "toe_x", "toe_y", "loop_gap"]
    col = {h: data[:, i] for i, h in enumerate(header)}
    np.testing.assert_allclose(col["t"], 1e-3 * np.arange(len(data)), atol=1e-12)
    assert 0.14 < col["t"][-1] < 0.18  # ends at lift-off (about 0.156 s)
    assert abs(np.degrees(col["th2"][0]) + 102) < 1e-6
    # the toe's position (kinematics of the named output) moves exactly as the ground spring's
    # integrated displacement: two independent paths through the model (measured 2e-13 m)
    np.testing.assert_allclose(col["toe_y"] - col["toe_y"][0], col["q_ground_y"], atol=1e-11)
    np.testing.assert_allclose(col["toe_x"] - col["toe_x"][0], col["q_ground_x"], atol=1e-11)
    assert np.max(col["loop_gap"]) < 1e-9
    assert "liftoff at 0.1555" in capsys.readouterr().out


def test_swing_with_zeroed_elements_bonds_and_plot(tmp_path):
    out, fig = tmp_path / "swing.csv", tmp_path / "swing.png"
    assert main(["simulate", "--model", "linkage-leg", "--phase", "swing", "--params", "1",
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
    assert header[1] == "phase"
    assert data[0, 1] == 0 and data[-1, 1] == 1
    assert 0.74 < data[-1, 0] < 0.86


@pytest.mark.parametrize("argv,msg", [
    (["--zero", "m7"], "`zero` names 'm7', which is not a removable element"),
    (["--set", "mass=1"], "unknown parameter `mass`"),
    (["--params", "9"], "no parameter set '9'"),
    (["--set", "a2=0.3"], "`a2` does not enter the equations"),
    (["--set", "a8=0.3"], "parallelogram"),
    (["--set", "m1=-1"], "`m1` = -1.0: must be >= 0"),
    (["--phase", "swing", "--option", "hip=open"], "option 'hip' must be one of replay, closed"),
    (["--phase", "stance", "--option", "hip=closed"], "phase 'stance': no option 'hip'"),
    (["--x0", "foot_theta=0.3"], "the four-bar loop"),
])
def test_bad_input_is_a_clear_error(tmp_path, capsys, argv, msg):
    rc = main(["simulate", "--model", "linkage-leg", "--out", str(tmp_path / "x.csv"), *argv])
    assert rc == 2
    err = capsys.readouterr().err
    err = "".join(ln for ln in err.splitlines(True) if not ln.startswith("bondleg: "))
    assert msg in err and err.count("\n") == 1, err
    assert not (tmp_path / "x.csv").exists()


def test_flags_take_effect(tmp_path):
    """--rtol, --method, --x0 and --set change the result (they were ignored for the leg once)."""
    def run(*argv):
        out = tmp_path / "r.csv"
        assert main(["simulate", "--model", "linkage-leg", "--phase", "swing", "--t-end", "0.2",
                     "--out", str(out), *argv]) == 0
        return out.read_bytes()

    base = run()
    assert run("--rtol", "1e-4") != base
    assert run("--method", "rosenbrock23") != base
    assert run("--x0", "thigh_omega=1") != base
    assert run("--set", "m1=0.7") != base
