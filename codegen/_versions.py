"""Versions that every cache key covers (no sympy or numba import).

:data:`GENERATOR_VERSION` changes whenever generated kernel text changes;
:func:`versions` adds the Python, numba, sympy and numpy versions.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata

__all__ = ["GENERATOR_VERSION", "versions"]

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


def versions() -> dict:
    """``{"generator", "python", "numba", "sympy", "numpy"}`` -> version strings."""
    return {"generator": GENERATOR_VERSION, "python": platform.python_version(),
            **dict(_library_versions())}
