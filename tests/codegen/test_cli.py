"""``bondleg compile`` and ``bondleg simulate`` against a monkeypatched model registry."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from bondleg.cli import main


@pytest.fixture
def registry(monkeypatch, S):
    """The built-in registry replaced by the hand-written test systems (DerivedSystems)."""
    import bondleg.models as M
    from bondgraph.model import ModelSpec

    models = {"msd": S.msd, "double_pendulum": S.double_pendulum, "two_mass": S.two_mass}
    monkeypatch.setattr(M, "BUILTINS", {k: (lambda k=k, f=f: ModelSpec(k, "test system", f))
                                        for k, f in models.items()})
    return models


def test_simulate_writes_csv_and_plot(registry, compiled, tmp_path, capsys):
    out = tmp_path / "traj.csv"
    fig = tmp_path / "fig.png"
    rc = main(["simulate", "--model", "msd", "--set", "k=9", "--x0", "x=1", "--t-end", "2",
               "--dt", "0.1", "--out", str(out), "--outputs", "--plot", str(fig)])
    assert rc == 0
    header = out.read_text().splitlines()[0]
    assert header == "t,x,v,F_spring,F_inertia,P_damper"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (21, 6)
    model = compiled("msd")
    ref = model.simulate([1.0, 0.0], data[:, 0], p=model.params(k=9), outputs=True)
    np.testing.assert_allclose(data[:, 1:3], ref.x, rtol=1e-15, atol=0)
    assert fig.stat().st_size > 1000


def test_simulate_errors_name_the_problem(registry, tmp_path, capsys):
    rc = main(["simulate", "--model", "msd", "--set", "kk=9", "--t-end", "1",
               "--out", str(tmp_path / "a.csv")])
    assert rc == 2
    assert "`kk`" in capsys.readouterr().err
    rc = main(["simulate", "--model", "msd", "--set", "k", "--t-end", "1",
               "--out", str(tmp_path / "a.csv")])
    assert rc == 2 and "NAME=VALUE" in capsys.readouterr().err


def test_simulate_singular_exits_nonzero(registry, tmp_path, capsys):
    rc = main(["simulate", "--model", "two_mass", "--set", "m2=0", "--x0", "x1=0.1",
               "--t-end", "1", "--out", str(tmp_path / "a.csv")])
    assert rc == 1
    assert "`v2`" in capsys.readouterr().err


def test_compile_emits_c_that_builds(registry, tmp_path, capsys):
    rc = main(["compile", "--model", "double_pendulum", "--emit", "c", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "double_pendulum.h").exists()
    cc = __import__("shutil").which("cc")
    if cc:
        subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(tmp_path / "lib.so"),
                        str(tmp_path / "double_pendulum.c"), "-lm"], check=True)
    rc = main(["compile", "--model", "msd", "--emit", "python", "--out", str(tmp_path)])
    assert rc == 0 and (tmp_path / "msd_kernels.py").read_text().count("def rhs(") == 1
