"""Fixtures for the reduction tests: a session kernel cache and shared compiled models."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("numba")


@pytest.fixture(scope="session", autouse=True)
def kernel_cache_dir(tmp_path_factory):
    """A fresh kernel cache for this session (``BONDLEG_CACHE_DIR``)."""
    path = tmp_path_factory.mktemp("bondleg_reduction_cache")
    old = os.environ.get("BONDLEG_CACHE_DIR")
    os.environ["BONDLEG_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("BONDLEG_CACHE_DIR", None)
    else:
        os.environ["BONDLEG_CACHE_DIR"] = old


_MODELS: dict = {}


@pytest.fixture(scope="session")
def chain_model(kernel_cache_dir):
    """tf_chain() compiled once, with a terminal event when the spring reaches q = 0.2."""
    from bondgraph import derive
    from codegen import EventSpec, compile_model

    from .graphs import tf_chain

    if "chain" not in _MODELS:
        system = derive(tf_chain())
        _MODELS["chain"] = compile_model(
            system, events=[EventSpec("reach", "q_spring - 0.2", terminal=True, direction=1)])
    return _MODELS["chain"]


@pytest.fixture(scope="session")
def pair_system():
    from bondgraph import derive

    from .graphs import coupled_pair

    return derive(coupled_pair())


@pytest.fixture(scope="session")
def pair_model(kernel_cache_dir, pair_system):
    from codegen import compile_model

    if "pair" not in _MODELS:
        _MODELS["pair"] = compile_model(pair_system)
    return _MODELS["pair"]
