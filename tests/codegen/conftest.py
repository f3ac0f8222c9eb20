"""Fixtures for the codegen tests.

The kernel cache is the session's (``kernel_cache_dir``, tests/conftest.py), and
compiled models are shared per session, so each model is generated and jitted
once per run.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

_HERE = Path(__file__).parent
ROOT = _HERE.parents[1]


def _load_systems():
    name = "codegen_test_systems"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, _HERE / "systems.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


systems_module = _load_systems()


@pytest.fixture(scope="session")
def S():
    """The hand-written systems module (tests/codegen/systems.py)."""
    return systems_module


_MODELS = {}


@pytest.fixture(scope="session")
def compiled(kernel_cache_dir):
    """compiled(name, events=None) -> CompiledModel, shared across the session."""
    from codegen import compile_model

    def get(name, events=None):
        key = (name, repr(events))
        if key not in _MODELS:
            _MODELS[key] = compile_model(systems_module.ALL[name](), events=events)
        return _MODELS[key]

    return get


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20240611)


def subprocess_env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


@pytest.fixture(scope="session")
def run_python(kernel_cache_dir):
    """run_python(code, env=None, stderr=False) -> stdout of ``python -c code`` in a fresh process.

    The process sees the session's cache unless ``env`` overrides variables;
    ``stderr=True`` returns ``(stdout, stderr)``.
    """
    import subprocess

    def run(code, check=True, env=None, stderr=False):
        full = subprocess_env()
        full.update(env or {})
        proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=full,
                              capture_output=True, text=True)
        if check and proc.returncode != 0:
            raise AssertionError(f"subprocess failed ({proc.returncode}):\n{proc.stderr}")
        return (proc.stdout, proc.stderr) if stderr else proc.stdout

    return run
