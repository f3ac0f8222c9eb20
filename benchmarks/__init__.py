"""Benchmarks of bondleg (not tests): ``python -m benchmarks.run``."""
