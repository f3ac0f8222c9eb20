"""Compatibility: the N-link chains moved to :mod:`mechanisms.chain`."""

from __future__ import annotations

from mechanisms.chain import chain_toml, write_chain

__all__ = ["chain_toml", "write_chain"]
