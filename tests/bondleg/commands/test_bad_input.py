"""Bad input, as a user would give it: every case gets exit status 2 (or 1 for a failed run)
and ONE line on stderr that names the problem, never a traceback and never a silent result.

Each case runs `bondleg` in a subprocess (what a user sees), with a private kernel cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from leg_models.parameters import case_path

EXE = [sys.executable, "-m", "bondleg.cli"]


def _run(args, cwd, env_extra=None):
    env = dict(os.environ)
    env.update(env_extra or {})
    return subprocess.run([*EXE, *args], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=300)


def _case_file(tmp: Path, edit) -> str:
    data = json.loads(case_path(3).read_text())
    out = edit(data)
    p = tmp / "case.json"
    if isinstance(out, (bytes, str)):
        p.write_bytes(out if isinstance(out, bytes) else out.encode())
    else:
        p.write_text(json.dumps(data))
    return str(p)


def _set(path, value):
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


SIM = ["simulate", "--model", "linkage-leg", "--out", "o.csv"]

CASES = [
    # (argv, expected exit, text in the one-line message)
    (SIM + ["--set", "m1=-1"], 2, "`m1` = -1.0: must be >= 0"),
    (SIM + ["--set", "a1=-0.45"], 2, "`a1` = -0.45: must be > 0"),
    (SIM + ["--set", "a8=0.3"], 2, "parallelogram"),
    (SIM + ["--set", "a2=0.3"], 2, "`a2` does not enter the equations"),
    (SIM + ["--set", "t=1"], 2, "unknown parameter `t`"),
    (SIM + ["--x0", "nope=1"], 2, "unknown state `nope`"),
    (SIM + ["--zero", "m9"], 2, "not a removable element"),
    (SIM + ["--phase", "fly"], 2, "has no phase 'fly'"),
    (SIM + ["--phase", "swng"], 2, "has no phase 'swng' (did you mean 'swing'?)"),
    (SIM + ["--t-end", "inf"], 2, "`--t-end inf`: must be a positive finite number"),
    (SIM + ["--t-end", "nan"], 2, "`--t-end nan`"),
    (SIM + ["--t-end", "-1"], 2, "`--t-end -1.0`"),
    (SIM + ["--rtol", "nan"], 2, "`--rtol nan`"),
    # a negative number with an exponent is a value, not an unknown flag
    (SIM + ["--rtol", "-1e-6"], 2, "`--rtol -1e-06`: must be a positive finite number"),
    (SIM + ["--atol", "-1"], 2, "`--atol -1.0`"),
    (SIM + ["--t-end", "1e6"], 2, "the limit is"),
    (["simulate", "--model", "pendulum", "--t-end", "1", "--dt", "1e-9", "--out", "o.csv"], 2,
     "GiB"),
    (["simulate", "--model", "linkage-leg", "--out", "missing/o.csv"], 2,
     "the directory 'missing' does not exist"),
    (["simulate", "--model", "linkage-leg", "--plot", "o.xyz"], 2, "unknown file type '.xyz'"),
    (["simulate", "--model", "linkage-leg", "--plot", "o.png", "--dpi", "-5"], 2, "`--dpi -5.0`"),
    (["simulate", "--model", "linkage-leg"], 2, "give `--out FILE.csv`, `--plot FILE.png`, `--plot-energy FILE.png`, or several"),
    (["simulate", "--model", "msd", "--zero", "m", "--out", "o.csv"], 2,
     "declares no removable elements"),
    (["simulate", "--model", "msd", "--phase", "stance", "--out", "o.csv"], 2, "no phase 'stance'"),
    (["simulate", "--model", "nothing", "--out", "o.csv"], 2, "no built-in model 'nothing'"),
    (["simulate", "--model", "x.py:build", "--out", "o.csv"], 2, "no such file x.py"),
    (["simulate", "--model", "x.py", "--out", "o.csv"], 2, "as `x.py:FUNCTION`"),
    (SIM + ["--rtol", "2"], 2, "`--rtol 2.0`: must be below 1"),
    (["simulate", "--model", "pendulum", "--t-ned", "5", "--out", "o.csv"], 2,
     "unrecognized arguments: --t-ned 5 (--t-ned: did you mean --t-end?)"),
    (["animate", "--model", "pendulum", "--t-end", "1", "--at", "5", "--out", "o.png"], 2,
     "`--at 5`: the run covers t = 0 to 1 s"),
    (["draw", "--model", "msd", "--out", "g.png", "--dpi", "-5"], 2, "`--dpi -5.0`"),
    (["study", "--cases", "", "--out", "s"], 2, "the case list is empty"),
    (["study", "--cases", "7", "--out", "s"], 2, "no parameter set '7'"),
    (["study", "--phases", "fly", "--out", "s"], 2, "'fly' is not a phase"),
]


@pytest.mark.parametrize("argv, code, text", CASES, ids=[" ".join(c[0][2:])[:60] for c in CASES])
def test_bad_command_line(argv, code, text, tmp_path):
    r = _run(argv, tmp_path)
    assert r.returncode == code, (r.returncode, r.stderr)
    # progress notes ("bondleg: compiling ..." on a first use over 2 s) are not the error
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("bondleg: ")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"bondleg {argv[0]}: error: ") and text in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o.csv").exists()


def test_study_out_is_a_file(tmp_path):
    (tmp_path / "s").write_text("a file")
    r = _run(["study", "--cases", "3", "--out", "s"], tmp_path)
    assert r.returncode == 2 and "is a file, not a directory" in r.stderr


BAD_FILES = [
    (lambda d: b"\xff\xfe{", "not UTF-8 text"),
    (lambda d: '{"a": ' + "[" * 100000 + "]" * 100000 + "}", "nested too deeply"),
    (lambda d: '{"masses": {"m1_kg": ' + "9" * 400 + "}}", "has 400 digits"),
    (lambda d: '{"masses": {"m1_kg": ' + "9" * 5000 + "}}", "digits"),
    (lambda d: '{"masses": {"m1_kg": NaN}}', "NaN is not a number"),
    (lambda d: "[1, 2]", "top level must be a JSON object"),
    (_set(("masses", "m1_kg"), -1.0), "`masses.m1_kg`: must not be negative"),
    (_set(("masses", "m1_kg"), "heavy"), "`masses.m1_kg`: expected a number"),
    (_set(("geometry", "a8_m"), 0.3), "parallelogram"),
    (_set(("swing", "duration_s"), 1e9), "the limit is"),
    (_set(("swing", "hip_torque_law"), {"kp_per_s2": 49.0, "th_td_deg": -45.0}),
     "`swing.hip_torque_law.kp_per_s2` is given without `kd_per_s`"),
]


@pytest.mark.parametrize("edit, text", BAD_FILES, ids=[t for _, t in BAD_FILES])
def test_bad_parameter_file(edit, text, tmp_path):
    path = _case_file(tmp_path, edit)
    r = _run(["simulate", "--model", "linkage-leg", "--phase", "swing", "--params", path,
              "--out", "o.csv"], tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("bondleg: ")]
    assert len(lines) == 1 and text in lines[0], r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow  # 46 s on a quiet 2-core machine (many subprocesses): `make test-slow`
def test_many_unknown_fields_give_a_short_warning(tmp_path):
    def edit(d):
        d["swing"].update({f"extra_{i}": i for i in range(20000)})
    path = _case_file(tmp_path, edit)
    r = _run(["simulate", "--model", "linkage-leg", "--phase", "swing", "--params", path,
              "--t-end", "0.01", "--out", "o.csv"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(r.stderr) < 2000 and "and 19990 more unknown fields" in r.stderr


def test_file_parameters_take_effect(tmp_path):
    """A parameter file's stance.t_max_s is read (it was ignored once)."""
    path = _case_file(tmp_path, _set(("stance", "t_max_s"), 0.05))
    r = _run(["simulate", "--model", "linkage-leg", "--params", path, "--out", "o.csv"], tmp_path)
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "o.csv").read_text().strip().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.05)


def _interrupt_when(argv, cwd, marker, env_extra=None, wait=0.5):
    """Start bondleg, send SIGINT `wait` s after `marker` appears on its stderr.

    Returns (exit status, stderr, seconds from the signal to the exit).
    """
    import queue
    import signal
    import threading
    import time

    env = dict(os.environ)
    env.update(env_extra or {})
    proc = subprocess.Popen([*EXE, *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    lines: queue.Queue = queue.Queue()
    chunks = []

    def read():  # stderr in pieces (a progress bar writes \r, not \n)
        while True:
            b = proc.stderr.read1(4096)
            if not b:
                lines.put(None)
                return
            chunks.append(b)
            lines.put(b"".join(chunks))

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + 280
    seen = b""
    while marker.encode() not in seen:
        try:
            got = lines.get(timeout=max(deadline - time.monotonic(), 0.1))
        except queue.Empty:
            proc.kill()
            raise AssertionError(f"no {marker!r} on stderr in time: {seen[-500:]!r}") from None
        if got is None:
            proc.wait()
            raise AssertionError(f"ended (status {proc.returncode}) before {marker!r}: "
                                 f"{b''.join(chunks)[-800:]!r}")
        seen = got
    time.sleep(wait)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    took = time.monotonic() - t0
    proc.stdout.read()
    time.sleep(0.1)
    return proc.returncode, b"".join(chunks).decode(errors="replace"), took


def test_ctrl_c_is_a_clean_stop(tmp_path):
    """SIGINT (1) while numba compiles the integrators for the first time (a fresh cache, on
    purpose): status 130 at once (the compile used to run on to the end and exit 0), one line,
    no half-written cache entry, no output; (2) while a sweep runs (after its first chunk):
    status 130, one line, no table."""
    cache = tmp_path / "cache"
    rc, err, took = _interrupt_when(
        # (Rosenbrock: a plain Dormand-Prince run would take the C driver and compile nothing)
        ["simulate", "--model", "msd", "--t-end", "1", "--method", "rosenbrock23", "--out",
         "o.csv"], tmp_path, "compiling the integrators", {"BONDLEG_CACHE_DIR": str(cache)})
    assert rc == 130, err
    assert err.strip().splitlines()[-1] == "bondleg simulate: interrupted", err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert took < 10, took  # not the 30-60 s the compile takes
    assert not (tmp_path / "o.csv").exists()
    left = [p.name for p in cache.rglob("*") if "tmp" in p.name]
    assert not left, left
    # numba wrote no index of the integrators: the next run compiles them whole
    assert not list((cache / "integrators").rglob("*.nbi")), list(cache.rglob("*.nb?"))

    argv = ["sweep", "--model", "msd", "--vary", "k=1:9:200000", "--t-end", "10",
            "--chunk-size", "500", "--out", "t.csv", "--no-parquet"]
    rc, err, took = _interrupt_when(argv, tmp_path, "sweep msd:", wait=0.3)
    assert rc == 130, err
    assert err.strip().splitlines()[-1] == "bondleg sweep: interrupted", err[-500:]
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert took < 10, took
    assert not (tmp_path / "t.csv").exists()


def test_injected_model_text_never_runs(tmp_path):
    """A Python builder is user code by design; a parameter file or expression never runs code."""
    path = _case_file(tmp_path, _set(("masses", "m1_kg"), "__import__('os').system('touch PWNED')"))
    r = _run(["simulate", "--model", "linkage-leg", "--params", path, "--out", "o.csv"], tmp_path)
    assert r.returncode == 2 and not (tmp_path / "PWNED").exists()
    r = _run(["simulate", "--model", "linkage-leg", "--set",
              "m1=__import__('os').system('touch PWNED')", "--out", "o.csv"], tmp_path)
    assert r.returncode == 2 and not (tmp_path / "PWNED").exists()


def test_a_multi_line_error_reads_as_one_line():
    from bondleg.cli import _one_line

    assert _one_line(ValueError("case.json: 2 problems:\n  - `m1_kg` must be >= 0\n  - b")) == (
        "case.json: 2 problems: - `m1_kg` must be >= 0; - b")
    assert _one_line(ValueError("first\nsecond")) == "first; second"
    assert _one_line(ValueError("")) == "ValueError"
