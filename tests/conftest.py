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
