"""The integrators compiled on two processes (codegen/prebuild.py).

``bondleg warmup`` from an empty cache hands the functions of the second process over
through numba's cache (none compiled twice), leaves no private folder behind, and the
integrators it built solve the mass-spring-damper to its closed form and give the same
bits as those of this test session; Ctrl-C during it stops both processes at once.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

HANDED = ("radau_step", "locate_root", "rhs_many", "outputs_many", "integrate_batch")

PROBE = textwrap.dedent("""
    import json
    import numpy as np
    from codegen import compile_model, integrators
    from tests.codegen import systems as S
    m = compile_model(S.msd())
    te = np.linspace(0.0, 3.0, 31)
    out = {}
    for method in ("dopri5", "rosenbrock23", "radau5"):
        r = m.simulate([1.0, 0.0], te, method=method, rtol=1e-10, atol=1e-12)
        out[method] = r.x[:, 0].tolist()
    P = np.tile(m.default_params(), (3, 1))
    P[:, 2] = [2.0, 4.0, 6.0]
    out["batch"] = m.simulate_batch([1.0, 0.0], te, P, method="radau5").x[:, :, 0].tolist()
    out["rhs"] = m.rhs(0.3, [0.5, -0.2]).tolist()
    out["misses"] = {n: sum(getattr(integrators.module(), n).stats.cache_misses.values())
                     for n in integrators.ENTRY_POINTS}
    print(json.dumps(out))
""")


def _msd_closed_form(t, k=4.0, m=1.0, c=0.4, x0=1.0):
    a = c / (2 * m)
    wd = np.sqrt(k / m - a * a)
    return x0 * np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))


def _env(cache, **extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env.update(BONDLEG_CACHE_DIR=str(cache), BONDLEG_COMPILE_JOBS="2", **extra)
    return env


def test_signature_codes():
    from numba import types

    from codegen._jit import signature

    f1 = types.Array(types.float64, 1, "C")
    assert signature("I1 f i F2 C1 R1") == (
        types.Array(types.int64, 1, "C"), types.float64, types.int64,
        types.Array(types.float64, 2, "C"), types.Array(types.complex128, 1, "C"),
        types.Array(types.float64, 1, "C", readonly=True))
    assert signature("F1")[0] == f1 and signature("F1")[0].mutable


@pytest.mark.slow
def test_warmup_on_two_processes_hands_everything_over(tmp_path, compiled):
    """(measured: 20-25 s on 2 quiet cores, 60 s under a load of 5)"""
    cache = tmp_path / "cache"
    proc = subprocess.run([sys.executable, "-m", "bondleg.cli", "warmup", "--no-models"],
                          cwd=ROOT, env=_env(cache), capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr
    assert "second process (pid" in err, err
    for name in HANDED:
        assert f"{name}: compiled by the second process" in err, (name, err)
    assert "in this process instead" not in err, err
    assert not list((cache / "integrators").glob("prebuild-*")), "private folder left"
    assert not [p for p in cache.rglob("*") if "tmp" in p.name or p.suffix == ".part"]

    # a new process loads everything (no compile), and the integrators are right
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=_env(cache),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got.pop("misses") == {
        "integrate": 0, "integrate_batch": 0, "rhs_many": 0, "outputs_many": 0}
    te = np.linspace(0.0, 3.0, 31)
    for method in ("dopri5", "rosenbrock23", "radau5"):
        # rtol 1e-10: measured errors 1e-10 (dopri5, radau5) and 3e-6 (rosenbrock23, 2nd order)
        tol = 1e-5 if method == "rosenbrock23" else 1e-8
        np.testing.assert_allclose(got[method], _msd_closed_form(te), atol=tol)
    # the same bits as the integrators of this session (compiled in whatever way)
    m = compiled("msd")
    for method in ("dopri5", "rosenbrock23", "radau5"):
        r = m.simulate([1.0, 0.0], te, method=method, rtol=1e-10, atol=1e-12)
        assert np.array_equal(np.asarray(got[method]), r.x[:, 0]), method
    P = np.tile(m.default_params(), (3, 1))
    P[:, 2] = [2.0, 4.0, 6.0]
    b = m.simulate_batch([1.0, 0.0], te, P, method="radau5")
    assert np.array_equal(np.asarray(got["batch"]), b.x[:, :, 0])
    assert got["rhs"] == m.rhs(0.3, [0.5, -0.2]).tolist()


def test_ctrl_c_during_a_warmup_on_two_processes(tmp_path):
    """SIGINT to `bondleg warmup` (a fresh cache) while both processes compile: status 130
    within seconds, the second process gone with it, no private folder, no temporary file."""
    cache = tmp_path / "cache"
    proc = subprocess.Popen([sys.executable, "-m", "bondleg.cli", "warmup", "--no-models"],
                            cwd=ROOT, env=_env(cache), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    pid = None
    deadline = time.monotonic() + 120
    seen = []
    while pid is None:
        line = proc.stderr.readline()
        if not line or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no second process reported: {''.join(seen)}")
        seen.append(line)
        if "second process (pid " in line:
            pid = int(line.split("second process (pid ")[1].split(")")[0])
    time.sleep(1.5)  # both compile now
    assert _alive(pid)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    took = time.monotonic() - t0
    rest = proc.stderr.read()
    assert rc == 130, "".join(seen) + rest
    assert rest.strip().splitlines()[-1] == "bondleg warmup: interrupted", rest
    assert "Traceback" not in rest, rest
    assert took < 10, took
    for _ in range(30):  # it dies with its parent (at once on Linux)
        if not _alive(pid):
            break
        time.sleep(0.1)
    assert not _alive(pid), f"second process {pid} still running"
    assert not list((cache / "integrators").glob("prebuild-*"))
    assert not [p for p in cache.rglob("*") if "tmp" in p.name]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (already ended, not yet reaped by its parent's parent) counts as gone
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True
