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
