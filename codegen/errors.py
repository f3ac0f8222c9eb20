"""Errors raised by code generation and by compiled models.

Every message names the object (parameter, state, argument, cache file), what
was found, and what to do about it. Jitted kernels never raise: they return an
integer status which :mod:`codegen.model` maps to a message (see
:data:`codegen.model.MESSAGES`).
"""

from __future__ import annotations

from bondgraph.errors import BondGraphError

__all__ = ["CodegenError", "CodegenCacheError", "CodegenCacheWarning"]


class CodegenError(BondGraphError):
    """A system cannot be compiled, or a compiled model was called wrongly."""


class CodegenCacheError(CodegenError):
    """The kernel cache cannot be used safely (owned by someone else, writable by others)."""


class CodegenCacheWarning(UserWarning):
    """A cache entry was unreadable or corrupt and has been rebuilt."""
