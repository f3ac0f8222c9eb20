"""Shared fixtures: a seeded random generator; the kernel cache of the test session.

Compiled kernels are content-hashed, so the test session may share a cache
directory across runs: ``BONDLEG_CACHE_DIR`` if set, else ``.bondleg_cache/`` in
the checkout (tests that check caching itself use their own temporary directory).
"""

import os
from pathlib import Path

import numpy as np
import pytest


def pytest_configure(config):
    os.environ.setdefault("BONDLEG_CACHE_DIR", str(Path(__file__).parents[1] / ".bondleg_cache"))


@pytest.fixture
def rng():
    return np.random.default_rng(20140101)
