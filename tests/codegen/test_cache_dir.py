"""The kernel cache directory: created private, insecure ones refused, unusable ones replaced.

References: POSIX permission bits (``stat``) of the directories the code creates or
is given; the messages must name the directory and the fix.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from codegen import CodegenCacheWarning, CodegenError, compile_model
from codegen import cache as kcache

ROOT = Path(__file__).parents[2]


@pytest.fixture
def fresh_root(monkeypatch):
    """setroot(path): point the cache at ``path`` with this process's checks forgotten.

    The integrator module is loaded once per process; it is loaded from the
    session's cache first, so these tests do not move it.
    """
    from codegen import integrators

    integrators.module()
    monkeypatch.setattr(kcache, "_RESOLVED", {})
    monkeypatch.setattr(kcache, "_FALLBACK", [])
    monkeypatch.setattr(kcache, "_MODULES", {})

    def setroot(path):
        monkeypatch.setenv("BONDLEG_CACHE_DIR", str(path))
        kcache._RESOLVED.clear()
        return path

    return setroot


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_missing_directory_is_created_with_mode_0700(tmp_path, fresh_root):
    root = fresh_root(tmp_path / "new" / "cache")
    assert kcache.cache_dir() == root
    assert _mode(root) == 0o700
    for sub in kcache.SUBDIRS:
        assert _mode(root / sub) == 0o700


@pytest.mark.parametrize("mode, who", [(0o770, "group"), (0o707, "others"),
                                       (0o777, "group and others")])
def test_directory_writable_by_others_is_refused(tmp_path, fresh_root, mode, who):
    root = fresh_root(tmp_path / "shared")
    root.mkdir()
    root.chmod(mode)
    with pytest.raises(CodegenError) as err:
        kcache.cache_dir()
    msg = str(err.value)
    assert f"`{root}` is writable by {who} (mode {mode:04o})" in msg
    assert f"chmod 700 {root}" in msg and "BONDLEG_CACHE_DIR" in msg
    # a kernels/ subdirectory opened up is refused the same way
    root.chmod(0o700)
    (root / "kernels").mkdir()
    (root / "kernels").chmod(0o777)
    kcache._RESOLVED.clear()
    with pytest.raises(CodegenError, match=f"`{root / 'kernels'}` is writable by group and"):
        kcache.cache_dir()


def test_directory_of_another_user_is_refused(tmp_path, fresh_root, monkeypatch):
    root = fresh_root(tmp_path / "theirs")
    root.mkdir(mode=0o700)
    owner = os.stat(root).st_uid
    monkeypatch.setattr(kcache.os, "getuid", lambda: owner + 1)
    with pytest.raises(CodegenError) as err:
        kcache.cache_dir()
    msg = str(err.value)
    assert f"`{root}` belongs to user id {owner}, not to you (uid {owner + 1})" in msg
    assert "BONDLEG_CACHE_DIR" in msg and f"remove `{root}`" in msg


def _unusable(tmp_path, kind, monkeypatch):
    if kind == "file":
        path = tmp_path / "cache"
        path.write_text("not a directory")
        return path, "is a file, not a directory"
    if kind == "kernels is a file":
        path = tmp_path / "cache"
        path.mkdir(mode=0o700)
        (path / "kernels").write_text("not a directory")
        return path, f"`{path / 'kernels'}` is a file"
    if kind == "under a file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f" / "cache", "a file stands where one of its parent directories"
    if kind == "not creatable":
        parent = tmp_path / "ro"
        parent.mkdir(mode=0o500)
        if os.geteuid() == 0:  # root ignores the mode bits: make the creation fail as it would
            def deny(*a, **k):
                raise PermissionError(13, "Permission denied")
            monkeypatch.setattr(kcache.os, "makedirs", deny)
        return parent / "cache", "it cannot be created: Permission denied"
    # not writable
    path = tmp_path / "ro"
    path.mkdir(mode=0o500)
    if os.geteuid() == 0:
        real = os.access
        monkeypatch.setattr(kcache.os, "access",
                            lambda p, m: False if str(p) == str(path) else real(p, m))
    return path, "it is not writable"


@pytest.mark.parametrize("kind", ["file", "kernels is a file", "under a file", "not creatable",
                                  "not writable"])
def test_unusable_directory_falls_back_to_a_private_temporary_cache(tmp_path, fresh_root,
                                                                     monkeypatch, kind):
    path, reason = _unusable(tmp_path, kind, monkeypatch)
    fresh_root(path)
    with pytest.warns(CodegenCacheWarning) as rec:
        got = kcache.cache_dir()
    msg = str(rec[0].message)
    assert f"`{path}` cannot be used" in msg and reason in msg, msg
    assert "private temporary cache" in msg and "BONDLEG_CACHE_DIR" in msg
    assert got != path and got.is_dir() and _mode(got) == 0o700
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert kcache.cache_dir() == got  # decided once per process: no second warning


def test_compiled_model_works_in_the_fallback_cache(S, tmp_path, fresh_root):
    path = tmp_path / "cache"
    path.write_text("not a directory")
    fresh_root(path)
    with pytest.warns(CodegenCacheWarning, match="cannot be used"):
        model = compile_model(S.msd())
    assert model.path.parent.parent == kcache._FALLBACK[0]
    m, c, k = model.default_params()
    t = np.linspace(0, 1, 11)
    res = model.simulate([1.0, 0.0], t, rtol=1e-10, atol=1e-12)
    a = c / (2 * m)
    wd = np.sqrt(k / m - a**2)
    x = np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))
    np.testing.assert_allclose(res.x[:, 0], x, rtol=0, atol=1e-8)
    assert path.read_text() == "not a directory"  # left alone


def test_cli_refuses_an_open_cache_with_one_line(tmp_path):
    root = tmp_path / "open"
    root.mkdir()
    root.chmod(0o777)
    env = dict(os.environ, BONDLEG_CACHE_DIR=str(root),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-m", "bondleg.cli", "simulate", "--model", "msd",
                           "--t-end", "0.1", "--out", str(tmp_path / "o.csv")],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bondleg simulate: error: "), proc.stderr
    assert f"`{root}` is writable by group and others" in lines[0]
    assert f"chmod 700 {root}" in lines[0]
    assert not (tmp_path / "o.csv").exists()


class _Payload:
    """Unpickling this runs `touch PWNED` (what an attacker would plant)."""

    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def _planted_cache(tmp_path):
    """A cache with pickles planted where numba and the derived-system cache read them."""
    import pickle

    root = tmp_path / "cache"
    for sub in kcache.SUBDIRS:
        (root / sub).mkdir(parents=True, mode=0o700)
    root.chmod(0o700)
    pyc = root / "kernels" / "__pycache__"
    pyc.mkdir(mode=0o700)
    blob = pickle.dumps(_Payload())
    for name in ("bl_0123.rhs_c-110.py311.nbi", "bl_0123.rhs_c-110.py311.1.nbc"):
        (pyc / name).write_bytes(blob)
        (pyc / name).chmod(0o600)
    return root, pyc


def _cli(root, cwd):
    env = dict(os.environ, BONDLEG_CACHE_DIR=str(root),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "bondleg.cli", "simulate", "--model", "msd",
                           "--t-end", "0.1", "--out", str(cwd / "o.csv")], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("what", ["pycache 0777", "pycache 0770", "nbi 0666", "index 0777",
                                  "symlink"])
def test_planted_pickles_in_an_open_cache_never_run(tmp_path, what):
    """The whole tree is checked before anything in it is read: an open __pycache__, an
    open file, an open index/ or a symbolic link refuses the cache; the planted pickle
    never runs (no PWNED), and the message names the path and the fix."""
    root, pyc = _planted_cache(tmp_path)
    if what.startswith("pycache"):
        bad = pyc
        pyc.chmod(int(what.split()[1], 8))
    elif what == "nbi 0666":
        bad = pyc / "bl_0123.rhs_c-110.py311.nbi"
        bad.chmod(0o666)
    elif what == "index 0777":
        bad = root / "index"
        bad.chmod(0o777)
    else:
        bad = root / "systems" / "ds_link.pkl"
        bad.symlink_to(pyc / "bl_0123.rhs_c-110.py311.nbi")
    r = _cli(root, tmp_path)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bondleg simulate: error: "), r.stderr
    assert f"`{bad}`" in lines[0], lines[0]
    assert "symbolic link" in lines[0] if what == "symlink" else "writable by" in lines[0]
    assert (f"chmod 700 {bad}" if what == "index 0777" else f"chmod -R go-w {root}") in lines[0]
    assert not (tmp_path / "PWNED").exists() and not (tmp_path / "o.csv").exists()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="chown to another user needs root")
def test_a_file_of_another_user_in_the_cache_is_refused(tmp_path):
    import pwd

    root, pyc = _planted_cache(tmp_path)
    nobody = pwd.getpwnam("nobody").pw_uid
    bad = pyc / "bl_0123.rhs_c-110.py311.1.nbc"
    os.chown(bad, nobody, -1)
    r = _cli(root, tmp_path)
    assert r.returncode == 1, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and f"`{bad}`" in line, line
    assert f"belongs to user id {nobody}, not to you" in line and "chown -R" in line
    assert not (tmp_path / "PWNED").exists()


@pytest.mark.parametrize("backend, made_by", [("numba", ".nbi"), ("c", ".so")])
def test_cache_files_stay_private_under_an_open_umask(tmp_path, fresh_root, S, monkeypatch,
                                                      backend, made_by):
    """With umask 002, numba's cache files, Python's __pycache__ and the C kernels' libraries
    would be group-writable and the next process would refuse the cache: they are written
    under umask 077 (numba kernels and the C build both)."""
    monkeypatch.setenv("BONDLEG_KERNELS", backend)
    root = fresh_root(tmp_path / "cache")
    old = os.umask(0o002)
    try:
        model = compile_model(S.msd())
        model.warm()
    finally:
        os.umask(old)
    kcache._RESOLVED.clear()
    assert kcache.cache_dir() == root  # the tree passes the check
    made = list(root.rglob("*"))
    assert any(p.suffix == made_by for p in made), made
    for p in made:
        assert not _mode(p) & 0o022, (p, oct(_mode(p)))
