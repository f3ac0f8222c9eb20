"""Fixtures for the reduction tests: shared compiled models (in the session's kernel cache)."""

from __future__ import annotations

import pytest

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
