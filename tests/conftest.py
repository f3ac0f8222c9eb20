"""Shared fixtures: a seeded random generator; the one kernel cache of the test session.

Every test session gets one fresh, private kernel cache (a new temporary
directory, mode 0700), set once in ``BONDLEG_CACHE_DIR`` before any test
module is imported and removed when the session ends. So no test reads a
kernel compiled by an earlier run (a stale-cache bug cannot hide in the
tests), nothing is written into the checkout, and subprocesses started by
tests see the same cache. The integrators are compiled once per session.
Tests of caching itself use their own directories (``monkeypatch.setenv``).
"""

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

_SESSION_CACHE: list = []


def pytest_configure(config):
    path = Path(tempfile.mkdtemp(prefix="bondleg-test-cache-"))
    _SESSION_CACHE.append((path, os.environ.get("BONDLEG_CACHE_DIR")))
    os.environ["BONDLEG_CACHE_DIR"] = str(path)


def pytest_unconfigure(config):
    while _SESSION_CACHE:
        path, old = _SESSION_CACHE.pop()
        shutil.rmtree(path, ignore_errors=True)
        if old is None:
            os.environ.pop("BONDLEG_CACHE_DIR", None)
        else:
            os.environ["BONDLEG_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def kernel_cache_dir():
    """The session's kernel cache directory (``BONDLEG_CACHE_DIR``)."""
    return _SESSION_CACHE[-1][0]


@pytest.fixture
def rng():
    return np.random.default_rng(20140101)


# ----------------------------------------------------------------------------- progress
# `make test` runs pytest -q, which prints only dots: one line per test file with its time as
# it finishes, and a line for any test still running after 45 s, so no minute passes in silence.
_HEARTBEAT_S = 45.0


class _Progress:
    def __init__(self, config):
        import threading

        self.config = config
        self.file, self.t_file, self.n = None, 0.0, 0
        self.test, self.t_test, self.said = None, 0.0, 0.0
        self.lock = threading.Lock()
        threading.Thread(target=self._beat, daemon=True, name="pytest-heartbeat").start()

    def _line(self, text):
        tr = self.config.pluginmanager.get_plugin("terminalreporter")
        if tr is not None:
            tw = tr._tw
            if getattr(tw, "width_of_current_line", 0):
                tw.line()
            tw.line(text)

    def _beat(self):
        import sys
        import time

        while True:
            time.sleep(5.0)
            with self.lock:
                test, t0, said = self.test, self.t_test, self.said
            now = time.monotonic()
            if test and now - t0 > _HEARTBEAT_S and now - said > _HEARTBEAT_S:
                with self.lock:
                    self.said = now
                print(f"\n[still running {test}: {now - t0:.0f} s]", file=sys.__stderr__,
                      flush=True)

    def _file_done(self):
        import time

        if self.file is not None:
            self._line(f"[{self.file}: {self.n} tests, {time.monotonic() - self.t_file:.1f} s]")

    def pytest_runtest_logstart(self, nodeid, location):
        import time

        f = nodeid.split("::")[0]
        now = time.monotonic()
        if f != self.file:
            self._file_done()
            self.file, self.t_file, self.n = f, now, 0
        with self.lock:
            self.test, self.t_test, self.said = nodeid, now, now
        self.n += 1

    def pytest_runtest_logfinish(self, nodeid, location):
        with self.lock:
            self.test = None

    def pytest_sessionfinish(self, session):
        self._file_done()
        self.file = None


def pytest_sessionstart(session):
    config = session.config
    if config.getoption("verbose", 0) < 1 and \
            config.pluginmanager.get_plugin("terminalreporter") is not None:
        config.pluginmanager.register(_Progress(config), "bondleg-progress")
