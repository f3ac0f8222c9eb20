"""``bondleg sweep``: grids, samples, subsets; checks per run; bad specs; resume; Parquet.

msd: m v' = F - k q - b v from rest; its final state after 10 s is compared with the closed
form of the step response.
"""

import csv
import math

import numpy as np
import pytest

from bondleg.cli import main


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _q(t, F, m, k, b):
    w = math.sqrt(k / m)
    z = b / (2 * math.sqrt(k * m))
    wd = w * math.sqrt(1 - z * z)
    return F / k * (1 - math.exp(-z * w * t) * (math.cos(wd * t) + z * w / wd * math.sin(wd * t)))


def test_grid_matches_closed_form(tmp_path, capsys):
    out = tmp_path / "g.csv"
    assert main(["sweep", "--model", "msd", "--vary", "k=1:9:5", "--vary", "b=0.2,0.4",
                 "--rtol", "1e-10", "--atol", "1e-12", "--out", str(out), "--quiet"]) == 0
    rows = _read(out)
    assert len(rows) == 10 and {r["status"] for r in rows} == {"0"}
    err = max(abs(float(r["final.q_spring"]) - _q(10.0, 1.0, 1.0, float(r["k"]), float(r["b"])))
              for r in rows)
    assert err < 5e-9  # measured 5.0e-11
    # the values used are recorded: p.k equals the grid value, p.m the default
    assert all(float(r["p.k"]) == float(r["k"]) and float(r["p.m"]) == 1.0 for r in rows)
    assert "10 runs" in capsys.readouterr().out
    # Parquet beside the CSV, the same table
    import pyarrow.parquet as pq

    t = pq.read_table(out.with_suffix(".parquet")).to_pydict()
    assert t["cost"] == [float(r["cost"]) for r in rows]


def test_sample_with_invalid_points_recorded(tmp_path):
    out = tmp_path / "s.csv"
    # m in [-1, 2]: negative masses fail the model's bounds: recorded, not simulated
    assert main(["sweep", "--model", "msd", "--sample", "lhs:40", "--range", "m=-1:2",
                 "--range", "k=2:6", "--out", str(out), "--quiet"]) == 0
    rows = _read(out)
    bad = [r for r in rows if float(r["m"]) < 0]
    # an invalid parameter point is status -7 (Status.INVALID_PARAMETERS), not the -6 of a
    # closed chain at a singular configuration
    assert bad and all(r["status"] == "-7" and "`m`" in r["message"] and "must be >= 0"
                       in r["message"] for r in bad)
    good = [r for r in rows if float(r["m"]) > 0.05]
    assert all(r["status"] == "0" for r in good)
    # a Latin hypercube: one point in each of the 40 strata of every range
    ks = np.array([float(r["k"]) for r in rows])
    assert sorted(np.floor((ks - 2) / 4 * 40).astype(int)) == list(range(40))


def test_sobol_sample_and_subsets(tmp_path):
    out = tmp_path / "sub.csv"
    assert main(["sweep", "--model", "linkage-leg", "--phase", "stance", "--subsets", "m4,I3,I4",
                 "--levels", "0-1", "--sample", "sobol:2", "--range", "k_ground=8000:12000",
                 "--test", "thigh_theta", "--rtol", "1e-8", "--atol", "1e-10", "--out",
                 str(out), "--quiet", "--no-parquet"]) == 0
    rows = _read(out)
    assert len(rows) == 2 * 4
    assert [r["removed"] for r in rows[:4]] == ["", "m4", "I3", "I4"]
    assert all(float(r["p.m4"]) == 0.0 for r in rows if r["removed"] == "m4")
    # lift-off ends each stance: the event time is the end time
    assert all(r["status"] == "1" and r["event.liftoff"] == r["t_end"] for r in rows)
    assert not out.with_suffix(".parquet").exists()


@pytest.mark.parametrize("args, message", [
    (["--vary", "kk=1:2:3"], "no parameter `kk`"),
    (["--vary", "k=1:1:3"], "empty"),
    (["--sample", "lhs:4", "--range", "k=3:2"], "empty"),
    (["--sample", "sobol:1000", "--range", "k=1:2"], "powers of 2"),
    (["--range", "k=1:2"], "is for `--sample`"),
    (["--sample", "lhs:4"], "needs at least one `--range"),
    (["--vary", "k=1:2:3", "--set", "k=3"], "both"),
    (["--subsets", "m"], "not a removable element"),
    (["--vary", "k=1:2:100000", "--vary", "b=1:2:100000"], "memory"),
    ([], "nothing to sweep"),
    (["--vary", "k=1:2:3", "--test", "nope"], "no state or output 'nope'"),
])
def test_bad_specs_fail_before_running(tmp_path, capsys, args, message):
    out = tmp_path / "x.csv"
    assert main(["sweep", "--model", "msd", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "\n" not in err.strip()
    assert not out.exists()


def test_resume_and_changed_input(tmp_path, capsys):
    out = tmp_path / "r.csv"
    base = ["sweep", "--model", "msd", "--vary", "k=1:9:30", "--out", str(out), "--quiet",
            "--chunk-size", "7", "--no-parquet"]
    assert main(base) == 0
    first = out.read_text()
    capsys.readouterr()
    assert main(base) == 0
    assert "30 resumed" in capsys.readouterr().out
    assert out.read_text() == first
    # one part lost: only its rows run again, the table is the same
    parts = sorted((tmp_path / "r.csv.parts").glob("rows_*.npz"))
    parts[1].unlink()
    assert main(base) == 0
    assert "23 resumed" in capsys.readouterr().out and out.read_text() == first
    # a changed value (the fixed damping) changes the resume key: nothing is reused
    assert main(base + ["--set", "b=0.5"]) == 0
    assert "resumed" not in capsys.readouterr().out


def test_same_table_on_worker_processes(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["sweep", "--model", "msd", "--vary", "k=1:9:25", "--vary", "m=0.5,1", "--quiet",
              "--no-parquet"]
    assert main(common + ["--out", str(a)]) == 0
    assert main(common + ["--out", str(b), "--workers", "2", "--backend", "processes",
                          "--chunk-size", "6"]) == 0
    assert a.read_text() == b.read_text()


def test_same_table_on_a_dask_scheduler(tmp_path):
    """--scheduler ADDRESS: workers rebuild the model from its name around the compiled model."""
    from reduction.executors import DaskExecutor

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["sweep", "--model", "msd", "--sample", "lhs:64", "--range", "k=1:9", "--range",
              "m=-0.5:2", "--quiet", "--no-parquet"]
    assert main(common + ["--out", str(a)]) == 0
    with DaskExecutor(workers=2) as cluster:
        address = cluster._cluster.scheduler_address
        assert main(common + ["--out", str(b), "--scheduler", address, "--chunk-size", "5"]) == 0
    assert a.read_text() == b.read_text()
    rows = _read(b)
    assert any(r["status"] == "-7" for r in rows) and any(r["status"] == "0" for r in rows)


def test_mechanism_model_file_sweeps_against_the_lagrangian(tmp_path):
    """A mechanism's model file sweeps (its initial state assembled per run, its parameter set
    sent to worker processes by reference): the four-bar's final crank angle after 1 s for
    three values of g, against the minimal-coordinate Lagrangian of tests/mechanisms, and the
    same table on two worker processes."""
    from leg_models.examples import example_path
    from tests.mechanisms.reference import PHID, OneDofLagrangian, fourbar_bodies

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["sweep", "--model", str(example_path("fourbar")), "--t-end", "1", "--vary",
              "g=5:10:3", "--rtol", "1e-11", "--atol", "1e-12", "--quiet", "--no-parquet"]
    assert main(common + ["--out", str(a)]) == 0
    assert main(common + ["--out", str(b), "--workers", "2", "--backend", "processes",
                          "--chunk-size", "1"]) == 0
    assert a.read_text() == b.read_text()
    rows = _read(a)
    assert [float(r["g"]) for r in rows] == [5.0, 7.5, 10.0]
    bodies, _ = fourbar_bodies((0, 0), (0.30, 0.0), 0.10, 0.35, 0.25, 0.5, 1.0, 0.8)
    for r in rows:
        assert r["status"] == "0", r["message"]
        z = OneDofLagrangian(bodies, float(r["g"]), 2.0 - 0.5 * PHID).solve([0.0, 0.0],
                                                                           np.array([0.0, 1.0]))
        assert abs(float(r["final.crank_theta"]) - z[-1, 0]) < 1e-10  # measured 1.7e-13-2.1e-13
