"""A sweep's finished chunks on disk (``<out>.parts/``), each one self-describing.

Layout::

    <out>.parts/key.txt            the sweep's resume key (bondleg.sweep._resume_key)
    <out>.parts/lock               held (flock) by the sweep writing into this folder
    <out>.parts/rows_<a>_<b>.npz   the metrics of runs a .. b-1

Each part holds, besides the metric arrays, its own row range (``rows``), the
sweep key (``key``) and a sha256 checksum over every array (``checksum``); it
is written to a temporary file, fsync'd and renamed
(:func:`bondgraph.files.atomic_output`). A part whose name, row range, key,
lengths or checksum do not agree, or that cannot be read at all (empty,
truncated, not a zip file), is set aside and its runs are computed again; one
warning line says how many and which. A part is read with
``allow_pickle=False``: nothing in it can run code.

Two sweeps writing to the same ``--out`` at once would remove each other's
parts: the second one is refused with a clear message while the first holds
the lock.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import warnings
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["parts_dir", "load_parts", "store_part", "lock", "PartsWarning"]

_HELD: dict = {}  # parts folder -> (fd, count) held by this process


class PartsWarning(UserWarning):
    """Stored parts of a sweep were unreadable or did not belong where they were."""


def parts_dir(out) -> Path:
    """The folder of finished chunks of the table `out`."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@contextlib.contextmanager
def lock(out):
    """Hold ``<out>.parts/lock`` (re-entrant in this process); refuse a second sweep."""
    pdir = parts_dir(out)
    key = str(pdir.absolute())
    held = _HELD.get(key)
    if held is not None:
        _HELD[key] = (held[0], held[1] + 1)
        try:
            yield
        finally:
            fd, n = _HELD[key]
            _HELD[key] = (fd, n - 1)
        return
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no flock (Windows): no protection
        yield
        return
    try:
        pdir.mkdir(parents=True, exist_ok=True)
        fd = os.open(pdir / "lock", os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as err:
        raise ModelError(f"`--out {out}`: cannot create `{pdir}` for the finished chunks "
                         f"({err.strerror or err})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ModelError(f"`--out {out}`: another sweep is writing to this table right now (it "
                         f"holds `{pdir / 'lock'}`); wait for it to finish, or give another "
                         "`--out`") from None
    _HELD[key] = (fd, 1)
    try:
        yield
    finally:
        fd, n = _HELD.pop(key)
        if n > 1:  # pragma: no cover - unbalanced nesting
            _HELD[key] = (fd, n - 1)
        else:
            os.close(fd)  # releases the lock


def _read_part(f: Path, key: str, n_runs: int):
    """``((a, b), metrics)`` of a valid part, else the reason it is not."""
    try:
        a, b = (int(x) for x in f.stem.split("_")[1:3])
    except ValueError:
        return "its name is not rows_<a>_<b>.npz"
    if not 0 <= a < b <= n_runs:
        return f"rows {a}..{b} are outside this sweep's {n_runs} runs"
    try:
        with np.load(f, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as err:  # noqa: BLE001 - empty, truncated, not a zip: any of numpy's errors
        return f"unreadable ({type(err).__name__})"
    for need in ("key", "rows", "checksum", "status", "messages", "methods", "n_simulations"):
        if need not in data:
            return f"no `{need}` in it"
    if str(data["key"]) != key:
        return "it belongs to another sweep"
    rows = data["rows"]
    if rows.shape != (2,) or (int(rows[0]), int(rows[1])) != (a, b):
        return f"it holds rows {rows.tolist()}, not {a}..{b} (moved or renamed)"
    stored = str(data.pop("checksum"))
    if _checksum(data) != stored:
        return "its checksum does not match (damaged)"
    m = {k: v for k, v in data.items() if k not in ("key", "rows", "messages", "methods")}
    m["messages"] = [str(s) for s in data["messages"]]
    m["methods"] = [str(s) for s in data["methods"]]
    m["n_simulations"] = int(m["n_simulations"])
    if len(m["status"]) != b - a or len(m["messages"]) != b - a:
        return f"it has {len(m['status'])} rows for the range {a}..{b}"
    return (a, b), m


def load_parts(pdir: Path, key: str, n_runs: int) -> dict:
    """Stored chunks of this key: ``{(a, b): metrics}``.

    A folder of another key (another sweep's) is removed. Parts that fail any
    check are deleted, their runs computed again, with one :class:`PartsWarning`.
    """
    found: dict = {}
    if not pdir.is_dir():
        return found
    try:
        same = (pdir / "key.txt").read_text().strip() == key
    except (OSError, UnicodeDecodeError):
        same = False
    if not same:
        for f in pdir.iterdir():
            if f.name == "lock":
                continue
            if f.is_dir():
                shutil.rmtree(f, ignore_errors=True)
            else:
                f.unlink(missing_ok=True)
        return found
    bad = []
    for f in sorted(pdir.glob("rows_*.npz")):
        got = _read_part(f, key, n_runs)
        if isinstance(got, str):
            bad.append(f"{f.name}: {got}")
            f.unlink(missing_ok=True)
            continue
        (a, b), m = got
        if any(a < b2 and a2 < b for a2, b2 in found):  # overlaps another part: keep neither
            bad.append(f"{f.name}: overlaps another part")
            continue
        found[(a, b)] = m
    for f in pdir.glob(".rows_*.tmp"):  # a write that never finished
        f.unlink(missing_ok=True)
    if bad:
        shown = "; ".join(bad[:3]) + (f"; and {len(bad) - 3} more" if len(bad) > 3 else "")
        warnings.warn(f"{len(bad)} stored part{'s' if len(bad) > 1 else ''} in `{pdir}` "
                      f"computed again ({shown})", PartsWarning, stacklevel=3)
    return found


def store_part(pdir: Path, key: str, a: int, b: int, m: dict) -> None:
    """Write the metrics of runs a .. b-1 as ``rows_<a>_<b>.npz`` (atomic, fsync'd)."""
    from bondgraph.files import atomic_output

    arrays = {k: v for k, v in m.items() if isinstance(v, np.ndarray)}
    arrays["messages"] = np.array(m["messages"], dtype=str)
    arrays["methods"] = np.array(m["methods"], dtype=str)
    arrays["n_simulations"] = np.array(m["n_simulations"])
    arrays["key"] = np.array(key)
    arrays["rows"] = np.array([a, b], dtype=np.int64)
    arrays["checksum"] = np.array(_checksum(arrays))
    with atomic_output(pdir / f"rows_{a}_{b}.npz", "wb", fsync=True) as fh:
        np.savez(fh, **arrays)
