"""Versions that every cache key covers (no sympy or numba import).

:data:`GENERATOR_VERSION` changes whenever generated kernel text changes;
:func:`versions` adds the Python, numba, sympy and numpy versions.
"""

from __future__ import annotations

import functools
import hashlib
import platform
from importlib import metadata
from pathlib import Path

__all__ = ["GENERATOR_VERSION", "versions", "codegen_digest"]

#: Bump when generated code changes; part of every cache key.
GENERATOR_VERSION = "3.1"


@functools.lru_cache(maxsize=1)
def _library_versions() -> tuple:
    out = []
    for pkg in ("numba", "sympy", "numpy"):
        try:
            out.append((pkg, metadata.version(pkg)))
        except metadata.PackageNotFoundError:  # pragma: no cover
            out.append((pkg, "none"))
    return tuple(out)


@functools.lru_cache(maxsize=1)
def codegen_digest() -> str:
    """sha256 (20 hex digits) of the text of codegen's Python files (once per process)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


def versions() -> dict:
    """``{"generator", "codegen", "python", "numba", "sympy", "numpy"}`` -> version strings
    (``codegen``: :func:`codegen_digest`)."""
    return {"generator": GENERATOR_VERSION, "codegen": codegen_digest(),
            "python": platform.python_version(), **dict(_library_versions())}
