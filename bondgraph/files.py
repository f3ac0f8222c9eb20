"""Files in and out: every file bondleg writes is atomic, every file it reads is bounded.

Writing. A file is written to a temporary file in the target's own folder
(``.<name>.<random>.tmp``), flushed, optionally fsync'd, and renamed over the
target only when everything was written. A failure on the way (a full disk, a
failed run, Ctrl-C) leaves the old file as it was and no temporary file behind::

    atomic_write(path, "text")                    # str or bytes
    with atomic_output(path, "w") as fh: ...      # a file object to stream into
    with atomic_path(path) as tmp: lib.save(tmp)  # a path for libraries that open it

New files get the mode ``open()`` would give them (0666 less the umask), or
``mode`` (the kernel cache uses 0600).

Reading. :func:`read_input` reads a file a user names (a parameter file, a model
file, an equations file) only if it is a regular file of at most
:data:`MAX_INPUT_BYTES` (16 MiB): ``/dev/zero``, a FIFO or a huge file is a
clear :class:`~bondgraph.errors.ModelError` instead of a hang or a MemoryError.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import stat
import tempfile
from pathlib import Path

from .errors import ModelError

__all__ = ["atomic_write", "atomic_output", "atomic_path", "read_input", "loads_json",
           "MAX_INPUT_BYTES"]

#: Largest input file read (bytes).
MAX_INPUT_BYTES = 16 * 2**20


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp(path: Path, mode: int | None):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file 0600; an ordinary output gets the mode open() would give it
        os.fchmod(fd, (0o666 & ~_umask()) if mode is None else mode)
    except OSError:
        pass
    return fd, tmp


def _discard(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def _sync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path, mode: str = "w", *, fsync: bool = False, perm: int | None = None,
                  encoding: str = "utf-8", newline: str | None = None):
    """A file object for `path` that replaces it only when the ``with`` block succeeds.

    Parameters
    ----------
    path : path-like
    mode : {"w", "wb"}
    fsync : bool
        fsync the file (and its folder) before and after the rename, so that a
        crash leaves either the old file or the whole new one.
    perm : int, optional
        File mode of the new file (default: 0666 less the umask).
    encoding, newline
        For text mode, as :func:`open`.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    fd, tmp = _temp(path, perm)
    try:
        kw = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        _discard(tmp)
        raise
    if fsync:
        _sync_dir(path.parent)


@contextlib.contextmanager
def atomic_path(path, *, perm: int | None = None):
    """A temporary path beside `path`, renamed over it when the ``with`` block succeeds.

    For libraries that open the file themselves (``savefig``, ``pyarrow``): give
    them the yielded path, and their format explicitly (the temporary name ends
    in ``.tmp``).
    """
    path = Path(path)
    fd, tmp = _temp(path, perm)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        _discard(tmp)
        raise


def atomic_write(path, data, *, fsync: bool = False, perm: int | None = None,
                 encoding: str = "utf-8") -> Path:
    """Write `data` (str or bytes) to `path` atomically (see the module docstring); returns it."""
    binary = isinstance(data, (bytes, bytearray, memoryview))
    with atomic_output(path, "wb" if binary else "w", fsync=fsync, perm=perm,
                       encoding=encoding) as fh:
        fh.write(data)
    return Path(path)


def read_input(path, what: str, *, binary: bool = False, limit: int = MAX_INPUT_BYTES):
    """The content of an input file: a regular file of at most `limit` bytes.

    Parameters
    ----------
    path : path-like
    what : str
        What the file is, for messages (``"parameter file"``).
    binary : bool
        Return bytes (default: text decoded as UTF-8).

    Raises
    ------
    ModelError
        The file is missing, not a regular file (a device, a FIFO, a directory),
        larger than `limit`, unreadable, or (text) not UTF-8.
    """
    shown = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ModelError(f"{what} {shown!r}: no such file") from None
    except IsADirectoryError:
        raise ModelError(f"{what} {shown!r}: is a directory, not a file") from None
    except OSError as err:
        raise ModelError(f"{what} {shown!r}: cannot be read ({err.strerror or err})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ModelError(f"{what} {shown!r}: is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise ModelError(f"{what} {shown!r}: is not a regular file (a device, pipe or "
                             "socket); give a file")
        if st.st_size > limit:
            raise ModelError(f"{what} {shown!r}: is {st.st_size / 2**20:.1f} MiB; the limit is "
                             f"{limit / 2**20:g} MiB")
        chunks, size = [], 0
        while True:
            b = os.read(fd, 1 << 20)
            if not b:
                break
            size += len(b)
            if size > limit:  # it grew while read
                raise ModelError(f"{what} {shown!r}: is larger than the limit of "
                                 f"{limit / 2**20:g} MiB")
            chunks.append(b)
    except OSError as err:
        raise ModelError(f"{what} {shown!r}: cannot be read ({err.strerror or err})") from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    if binary:
        return raw
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"{what} {shown!r}: not UTF-8 text (byte {err.start})") from None


def loads_json(text: str, what: str, *, parse_int=None):
    """Parse JSON strictly: a key given twice in one object and the non-numbers ``NaN``,
    ``Infinity`` and ``-Infinity`` are refused, naming the key and its line.

    Raises
    ------
    ModelError
        Also for invalid JSON (with its line and column) and nesting too deep.
    """
    def pairs(items):
        seen = {}
        for k, v in items:
            if k in seen:
                raise _Duplicate(k)
            seen[k] = v
        return seen

    def constant(name):
        m = re.search(r"(?<![\w\"])" + re.escape(name) + r"(?![\w\"])", text)
        at = f" (line {text.count(chr(10), 0, m.start()) + 1})" if m else ""
        raise ValueError(f"{name} is not a number{at}; give a finite number")

    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant,
                          **({"parse_int": parse_int} if parse_int else {}))
    except _Duplicate as dup:
        line = _line_of_second(text, dup.key)
        at = f" (line {line})" if line else ""
        raise ModelError(f"{what}: the key {dup.key!r} is given twice in one object{at}; give "
                         "each key once") from None
    except json.JSONDecodeError as err:
        raise ModelError(f"{what}: not valid JSON at line {err.lineno} column {err.colno}: "
                         f"{err.msg}") from None
    except RecursionError:
        raise ModelError(f"{what}: nested too deeply") from None
    except ValueError as err:
        raise ModelError(f"{what}: {err}") from None


class _Duplicate(ValueError):
    def __init__(self, key):
        super().__init__(key)
        self.key = key


def _line_of_second(text: str, key: str) -> int | None:
    """The line of the second `key` when the text has it as a key exactly twice."""

    hits = [m.start() for m in re.finditer(re.escape(json.dumps(key)) + r"\s*:", text)]
    return text.count("\n", 0, hits[1]) + 1 if len(hits) == 2 else None
