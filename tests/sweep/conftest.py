"""Fixtures for the sweep tests: the reduction tests' compiled models (one session cache)."""

from __future__ import annotations

from tests.reduction.conftest import chain_model, pair_model, pair_system  # noqa: F401
