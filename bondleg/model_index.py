"""The model index of the kernel cache: which kernel a model runs, without sympy.

``<cache>/index/model_<source key>.json`` maps a model's source key (its name or
file content, and the source of the packages that build it: see
:meth:`bondleg.runtime.Model.source_key`) to the key of its compiled kernels, so
that a cached built-in model or model file loads without deriving anything.

An entry is JSON with the full source key, the kernel key, the compiled system's
name and its state, parameter, output and event names, and a sha256 over all of
them (``checksum``). Before a kernel named by an entry runs, the entry's checksum
and source key are checked, and the loaded kernel's own embedded key (the header
of its module, checked by :func:`codegen.load_cached`), name and names are
compared with the entry's. Any mismatch, a malformed or truncated entry, or a
kernel that is gone, removes the entry (with a warning when it was damaged): the
model is derived and compiled again and a fresh entry written. The index never
points a model at another model's kernel, and never fails a run for good.

Python builders (``module.py:function``) have no entry: they run on every load,
and their kernels are found by the content of their equations.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from codegen.errors import CodegenCacheWarning, CodegenError

__all__ = ["read", "write", "FORMAT"]

FORMAT = 2


def _checksum(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _kernel_names(cm) -> dict:
    return {"states": list(cm.state_names), "params": list(cm.param_names),
            "outputs": list(cm.output_names), "events": list(cm.event_names)}


def write(idx: Path, source_key: str, cm, model: str) -> None:
    """Write the entry of a compiled model (atomically; an unwritable index is skipped)."""
    from codegen.cache import write_private

    body = {"format": FORMAT, "source_key": source_key, "kernel": cm.key, "model": model,
            "system": cm.name, "names": _kernel_names(cm)}
    body["checksum"] = _checksum(body)
    try:
        write_private(idx, json.dumps(body, sort_keys=True).encode())
    except OSError:
        pass  # an unwritable index only costs a derivation next time


def _check(idx: Path, source_key: str):
    """``(compiled model, None)`` or ``(None, the problem)``."""
    from codegen import load_cached

    try:
        entry = json.loads(idx.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, None
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None, "unreadable"
    if not isinstance(entry, dict):
        return None, "not a JSON object"
    body = {k: v for k, v in entry.items() if k != "checksum"}
    if entry.get("checksum") != _checksum(body) or body.get("format") != FORMAT:
        return None, "its checksum does not match"
    if body.get("source_key") != source_key:
        return None, "it belongs to another model"
    try:
        cm = load_cached(body.get("kernel"))
    except CodegenError:
        return None, f"its kernel key {body.get('kernel')!r} is malformed"
    if cm is None:
        return None, None  # the kernel was removed from the cache: compiled again, no warning
    if cm.key != body["kernel"] or cm.name != body.get("system") or \
            _kernel_names(cm) != body.get("names"):
        return None, (f"it names the kernel of {cm.name!r}, whose key or names differ from the "
                      "entry's")
    return cm, None


def read(idx: Path, source_key: str, model: str):
    """The compiled model the entry `idx` names, or None (the entry is then removed)."""
    cm, problem = _check(idx, source_key)
    if cm is not None:
        return cm
    if problem is not None:
        warnings.warn(f"kernel cache index entry `{idx}` of model {model!r} is not valid "
                      f"({problem}); rebuilding it", CodegenCacheWarning, stacklevel=3)
    try:
        idx.unlink()
    except OSError:
        pass
    return None
