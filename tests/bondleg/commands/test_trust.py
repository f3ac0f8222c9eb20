"""Trust: kernels by content, a self-repairing index, self-describing resume parts, atomic
outputs. Each case ends as a clear one-line message with its status, a recomputed part, or an
old file left untouched.

References: closed forms (a mass pushed by a constant force from rest: v(t) = F t / m; the
mass-spring-damper step response of tests/bondleg/commands/test_sweep_cli.py for the sweep tables, which
are compared byte for byte with an undisturbed run).
"""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bondleg.cli import main

ROOT = Path(__file__).parents[3]
EXE = [sys.executable, "-m", "bondleg.cli"]

BUILDER = '''
from bondgraph import BondGraph, I, One, Se
import helper


def build():
    g = BondGraph("pushed")
    g.param("F", helper.TORQUE)
    g.param("m", 1.0)
    g.add(Se("force", "F"), One("v"), I("mass", "m"))
    g.bond("force", "v")
    g.bond("v", "mass")
    return g
'''


def _cli(args, cwd, **env):
    e = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    e.update(env)
    return subprocess.run([*EXE, *args], cwd=cwd, capture_output=True, text=True, env=e,
                          timeout=300)


def _last_row(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows[-1]


def test_a_builder_is_rebuilt_so_its_imports_cannot_go_stale(tmp_path):
    """The builder imports helper.TORQUE; after helper.py changes from 0.1 to 5.0 the result
    changes with it (v(1 s) = F * 1 s / 1 kg), in a new process with the same cache."""
    (tmp_path / "model.py").write_text(BUILDER)
    for force in (0.1, 5.0):
        (tmp_path / "helper.py").write_text(f"TORQUE = {force}\n")
        r = _cli(["simulate", "--model", "model.py:build", "--t-end", "1", "--out", "o.csv"],
                 tmp_path, PYTHONDONTWRITEBYTECODE="1")
        assert r.returncode == 0, r.stderr
        assert float(_last_row(tmp_path / "o.csv")["v_mass"]) == pytest.approx(force, rel=1e-9)


def test_the_same_equations_from_two_builders_share_one_kernel(tmp_path, monkeypatch):
    from bondleg.runtime import load_model
    from codegen import cache

    (tmp_path / "helper.py").write_text("TORQUE = 0.25\n")
    (tmp_path / "a.py").write_text(BUILDER)
    (tmp_path / "b.py").write_text("# another file, the same equations\n" + BUILDER)
    monkeypatch.syspath_prepend(str(tmp_path))
    a = load_model(f"{tmp_path / 'a.py'}:build").compiled()
    n = cache.STATS["generated"]
    b = load_model(f"{tmp_path / 'b.py'}:build").compiled()
    assert a.key == b.key and cache.STATS["generated"] == n  # found by content, not generated


def _index_of(model: str, cache_dir: Path) -> Path:
    """The index entry `bondleg simulate --model <model>` reads (by its source key: other
    tests may have entries of other models of the same name)."""
    from bondleg.runtime import load_model

    f = load_model(model)._index_path()
    assert f.parent == cache_dir / "index" and f.is_file(), f
    return f


def _rewrite(entry: Path, **changes):
    d = json.loads(entry.read_text())
    d.pop("checksum")
    d.update(changes)
    d["checksum"] = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()
    entry.write_text(json.dumps(d))


@pytest.mark.parametrize("damage", ["another model's kernel", "empty kernel", "truncated",
                                    "bad checksum"])
def test_a_damaged_index_entry_is_rebuilt_not_run(tmp_path, kernel_cache_dir, damage, capsys):
    """An index entry pointing at rlc's kernel (with a valid checksum), naming no kernel, cut
    short or edited: msd still runs msd, the entry is rewritten, a warning says so."""
    base = ["simulate", "--model", "msd", "--t-end", "1"]
    assert main(base + ["--out", str(tmp_path / "good.csv")]) == 0
    assert main(["simulate", "--model", "rlc", "--t-end", "1", "--out", str(tmp_path / "r.csv")]) == 0
    entry = _index_of("msd", kernel_cache_dir)
    if damage == "another model's kernel":
        _rewrite(entry, kernel=json.loads(_index_of("rlc", kernel_cache_dir).read_text())["kernel"])
    elif damage == "empty kernel":
        _rewrite(entry, kernel="")
    elif damage == "truncated":
        entry.write_bytes(entry.read_bytes()[:40])
    else:
        entry.write_text(entry.read_text().replace('"model": "msd"', '"model": "msx"'))
    capsys.readouterr()
    assert main(base + ["--out", str(tmp_path / "again.csv")]) == 0
    err = capsys.readouterr().err
    assert "index entry" in err and "rebuilding it" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "good.csv").read_text()
    json.loads(entry.read_text())  # rewritten whole
    capsys.readouterr()
    assert main(base + ["--out", str(tmp_path / "third.csv")]) == 0
    assert capsys.readouterr().err == ""  # repaired: no warning the next time


SWEEP = ["sweep", "--model", "msd", "--vary", "k=1:9:30", "--quiet", "--chunk-size", "7",
         "--no-parquet"]


@pytest.mark.parametrize("damage", ["misplaced", "truncated", "empty", "corrupt", "foreign"])
def test_a_bad_resume_part_is_computed_again(tmp_path, capsys, damage):
    """rows_21_28 copied over rows_7_14 (their k columns differ), a part cut in half, emptied,
    a byte flipped, or a part of another sweep: the rows are computed again, one warning, and
    the table is byte for byte the undisturbed one."""
    out = tmp_path / "r.csv"
    assert main(SWEEP + ["--out", str(out)]) == 0
    first = out.read_text()
    parts = tmp_path / "r.csv.parts"
    victim = parts / "rows_7_14.npz"
    if damage == "misplaced":
        victim.write_bytes((parts / "rows_21_28.npz").read_bytes())
    elif damage == "truncated":
        victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    elif damage == "empty":
        victim.write_bytes(b"")
    elif damage == "corrupt":
        data = bytearray(victim.read_bytes())
        data[len(data) // 2] ^= 0xFF
        victim.write_bytes(bytes(data))
    else:
        other = tmp_path / "o.csv"
        assert main(SWEEP[:4] + ["k=2:9:30"] + SWEEP[5:] + ["--out", str(other)]) == 0
        victim.write_bytes((tmp_path / "o.csv.parts" / "rows_7_14.npz").read_bytes())
    capsys.readouterr()
    assert main(SWEEP + ["--out", str(out)]) == 0
    cap = capsys.readouterr()
    warn = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert len(warn) == 1 and "computed again" in warn[0] and "rows_7_14.npz" in warn[0], cap.err
    assert "23 resumed" in cap.out
    assert out.read_text() == first
    assert not list(parts.glob(".*tmp"))


def test_two_sweeps_on_one_out_the_second_is_refused(tmp_path, capsys):
    from bondleg.sweep_parts import lock

    out = tmp_path / "r.csv"
    with lock(out):  # what a first sweep holds while it runs (another process in real life)
        r = _cli(SWEEP + ["--out", str(out)], tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "another sweep is writing to this table" in line, line
    assert "No such file" not in line and not out.exists()


def _old(path: Path) -> str:
    path.write_text("old,file\n1,2\n")
    return path.read_text()


def test_a_failed_run_leaves_the_old_file(tmp_path, capsys):
    """m = 0 makes msd's mass matrix singular: exit 1, the old CSV untouched, nothing else."""
    out = tmp_path / "good.csv"
    before = _old(out)
    rc = main(["simulate", "--model", "msd", "--set", "m=0", "--t-end", "1", "--out", str(out)])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Singular mass matrix" in err and "left as it was" in err, err
    assert out.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.csv"]


class _FullDisk:
    """A file object that takes `room` bytes, then fails as a full disk does."""

    def __init__(self, fh, room):
        self.fh, self.room = fh, room

    def write(self, data):
        self.room -= len(data)
        if self.room < 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self.fh.write(data)

    def __getattr__(self, name):
        return getattr(self.fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self.fh.__exit__(*exc)


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_a_full_disk_leaves_the_old_file(tmp_path, capsys, monkeypatch, command):
    import bondgraph.files as files

    real = files.os.fdopen
    monkeypatch.setattr(files.os, "fdopen", lambda fd, *a, **k: _FullDisk(real(fd, *a, **k),
                                                                           2000))
    out = tmp_path / "good.csv"
    before = _old(out)
    if command == "simulate":
        argv = ["simulate", "--model", "msd", "--t-end", "1", "--out", str(out)]
    else:
        argv = SWEEP + ["--out", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "No space left on device" in err, err
    assert out.read_text() == before
    left = [p.name for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    assert not left, left


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 256 kB tmpfs (root only): a real full disk."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")  # the monkeypatched full disk runs anyway
    d = tmp_path / "full"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


def test_a_real_full_disk_leaves_the_old_file(tiny_tmpfs, capsys):
    out = tiny_tmpfs / "good.csv"
    before = _old(out)
    rc = main(["simulate", "--model", "msd", "--t-end", "10", "--dt", "1e-4", "--out", str(out)])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "No space left on device" in err, err
    assert out.read_text() == before
    assert sorted(p.name for p in tiny_tmpfs.iterdir()) == ["good.csv"]
