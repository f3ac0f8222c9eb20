"""Shared fixtures: the shipped example model files, loaded once per session."""

import pytest

from leg_models.examples import example_path
from mechanisms.model_file import load_model


@pytest.fixture(scope="session")
def examples():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = load_model(example_path(name))
        return cache[name]

    return get
