"""The standalone C simulator (`bondleg compile --emit c --with-integrator`).

References: the CSV of `bondleg simulate` (the numba Dormand-Prince the C solver ports),
the closed form of a forced undamped oscillator, and `CompiledModel.simulate` with a
piecewise-linear input table.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bondleg.cli import main
from codegen import CodegenError, export_c
from tests.codegen.test_fmu import forced_oscillator


@pytest.fixture(scope="module")
def dp_sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("dp_sim")
    assert main(["compile", "--model", "double-pendulum", "--emit", "c", "--with-integrator",
                 "--out", str(out)]) == 0
    return out / "double_pendulum_sim"


def run(exe, *args):
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)


def read_csv(path):
    lines = path.read_text().splitlines()
    return lines[0], np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


ARGS = [["--t-end", 3, "--dt", 0.01, "--x0", "link1_theta=0.9", "--x0", "link2_theta=-0.4"],
        ["--t-end", 2, "--set", "m1=0.7", "--set", "l2=0.4", "--x0", "link1_omega=2",
         "--outputs", "--rtol", "1e-9", "--atol", "1e-11"],
        ["--t-end", 1.5, "--dt", 0.003, "--set", "m1=0", "--x0", "link2_theta=1"]]


@pytest.mark.parametrize("args", ARGS)
def test_csv_equals_bondleg_simulate(dp_sim, tmp_path, args, capsys):
    c_csv, py_csv = tmp_path / "c.csv", tmp_path / "py.csv"
    proc = run(dp_sim, *args, "--out", c_csv)
    assert proc.returncode == 0, proc.stderr
    assert main(["simulate", "--model", "double-pendulum", *map(str, args), "--out",
                 str(py_csv)]) == 0
    summary = capsys.readouterr().out
    h_c, c = read_csv(c_csv)
    h_py, py = read_csv(py_csv)
    assert h_c == h_py and c.shape == py.shape
    # measured: byte-identical files (the same operations in the same order)
    assert np.abs(c - py).max() <= 1e-9
    # the same step and evaluation counts
    assert proc.stdout.split("rows ->")[1].split("(")[1] == summary.split("rows ->")[1].split("(")[1]


def test_options_file_and_help(dp_sim, tmp_path):
    opts = tmp_path / "run.txt"
    opts.write_text("# a run\nt-end 3\ndt 0.01\nx0 link1_theta=0.9  # first link\n"
                    "x0 link2_theta=-0.4\n\nout " + str(tmp_path / "f.csv") + "\n")
    assert run(dp_sim, "--file", opts).returncode == 0
    assert run(dp_sim, *ARGS[0], "--out", tmp_path / "a.csv").returncode == 0
    assert (tmp_path / "f.csv").read_text() == (tmp_path / "a.csv").read_text()
    h = run(dp_sim, "--help")
    assert h.returncode == 0 and "--t-end" in h.stdout and "4 states" in h.stdout


@pytest.mark.parametrize("args, words", [
    (["--t-end", 1, "--set", "mass=2"], "unknown parameter `mass`; parameters of double-pendulum: "
                                        "l1, l2, m1, m2, J1, J2, g"),
    (["--t-end", 1, "--x0", "theta=2"], "unknown state `theta`"),
    (["--t-end", 1, "--set", "m1=abc"], "`abc` is not a finite number"),
    (["--t-end", 1, "--set", "m1=nan"], "`nan` is not a finite number"),
    (["--set", "m1=1"], "`--t-end` is required"),
    (["--t-end", -1], "`--t-end` must be positive"),
    (["--t-end", 1, "--dt", 0], "`--dt` must be positive"),
    (["--t-end", 1, "--bogus"], "unknown option `--bogus`"),
    (["--t-end", 1, "--event", "liftoff=on"], "unknown event `liftoff`"),
    (["--t-end", 1, "--method", "rosenbrock23"], "only dopri5"),
    (["--t-end", 1e6, "--dt", 1e-6], "the limit is 1e8"),
    (["--t-end", 1, "--file", "/nonexistent/opts"], "cannot read `--file /nonexistent/opts`"),
])
def test_bad_input_gets_a_clear_error(dp_sim, tmp_path, args, words):
    out = tmp_path / "x.csv"
    proc = run(dp_sim, *args, "--out", out)
    assert proc.returncode == 2
    assert words in proc.stderr and proc.stderr.count("\n") <= 2
    assert not out.exists()


def test_singular_run_writes_rows_and_fails_with_the_reason(dp_sim, tmp_path):
    proc = run(dp_sim, "--t-end", 1, "--set", "m1=0", "--set", "m2=0", "--set", "J1=0",
               "--set", "J2=0", "--out", tmp_path / "s.csv")
    assert proc.returncode == 1
    assert "Singular mass matrix: the pivot of the row of state `link1_omega`" in proc.stderr
    assert (tmp_path / "s.csv").read_text().startswith("t,link1_omega")


@pytest.fixture(scope="module")
def osc(tmp_path_factory):
    system = forced_oscillator()
    out = tmp_path_factory.mktemp("osc_sim")
    files = export_c(system, out, with_integrator=True, build=True)
    return system, files["executable"]


def test_constant_and_tabled_inputs(osc, tmp_path):
    system, exe = osc
    proc = run(exe, "--t-end", 5, "--dt", 0.05, "--u", "F=3", "--rtol", 1e-12, "--atol", 1e-12,
               "--out", tmp_path / "c.csv")
    assert proc.returncode == 0, proc.stderr
    _, c = read_csv(tmp_path / "c.csv")
    iq = 1 + system.state_names.index("q_spring")
    t, q = c[:, 0], c[:, iq]
    # measured 2.6e-12 against x = F/k (1 - cos(sqrt(k/m) t)) at rtol = atol = 1e-12
    np.testing.assert_allclose(q, 3.0 / 8.0 * (1 - np.cos(2.0 * t)), rtol=0, atol=1e-11)
    tab = np.array([[0.0, 0.0], [1.0, 2.0], [2.5, -1.0], [4.0, -1.0]])
    (tmp_path / "u.txt").write_text(
        "# t F\n" + "\n".join(f"{float(a)!r}, {float(b)!r}" for a, b in tab))
    proc = run(exe, "--t-end", 5, "--dt", 0.01, "--u-table", tmp_path / "u.txt", "--rtol",
               1e-12, "--atol", 1e-12, "--out", tmp_path / "tab.csv")
    assert proc.returncode == 0, proc.stderr
    _, c = read_csv(tmp_path / "tab.csv")
    # reference: 2 v' = F(t) - 8 q, q' = v, F piecewise linear (held after the table),
    # integrated segment by segment so that no step crosses a kink
    iv = 1 + system.state_names.index("v_mass")
    edges = [0.0, 1.0, 2.5, 4.0, 5.0]
    y = np.zeros(2)
    ref = np.zeros((len(c), 2))
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (c[:, 0] >= a) & (c[:, 0] <= b)
        seg = solve_ivp(lambda tt, z: [(np.interp(tt, tab[:, 0], tab[:, 1]) - 8.0 * z[1]) / 2.0,
                                       z[0]], (a, b), y, t_eval=c[sel, 0], rtol=1e-13,
                        atol=1e-14, method="DOP853", dense_output=True)
        ref[sel] = seg.y.T
        y = seg.sol(b)
    # measured 3.8e-11
    assert np.abs(c[:, [iv, iq]] - ref).max() < 1e-9
    (tmp_path / "bad.txt").write_text("0 1\n1 2 3\n")
    proc = run(exe, "--t-end", 1, "--u-table", tmp_path / "bad.txt", "--out", tmp_path / "b.csv")
    assert proc.returncode == 2 and "line 2 has 3 columns; expected 2" in proc.stderr


def test_no_compiler_or_unwritable_directory_before_writing(tmp_path, capsys):
    system = forced_oscillator()
    out = tmp_path / "never"
    with pytest.raises(CodegenError, match="no C compiler"):
        export_c(system, out, with_integrator=True, build=True, cc="/nonexistent/cc")
    assert not out.exists()
    afile = tmp_path / "file"
    afile.write_text("")
    assert main(["compile", "--model", "msd", "--emit", "c", "--with-integrator", "--out",
                 str(afile / "x")]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert main(["compile", "--model", "msd", "--emit", "c", "--cc", "gcc", "--out",
                 str(out)]) == 2
    assert "`--cc` is used only by" in capsys.readouterr().err
    assert not out.exists()
