"""On-disk caches: generated kernel modules and derived systems.

Layout under the cache directory (``$BONDLEG_CACHE_DIR``, else ``~/.cache/bondleg``)::

    kernels/bl_<key[:32]>.py      generated module (numba caches next to it in __pycache__)
    systems/ds_<sha(key)>.pkl     pickled DerivedSystem, keyed by the caller's graph hash

A kernel module's key (:func:`codegen.generate.model_key`) covers the system's
``content_hash()``, the events, the generator version and the numba, sympy,
numpy and Python versions, so a changed model never loads a stale kernel. Each
module starts with its key and the sha256 of its body; a file whose checksum
does not match, or that fails to import, is rebuilt with a
:class:`~codegen.errors.CodegenCacheWarning`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import sys
import tempfile
import warnings
from pathlib import Path

from .errors import CodegenCacheWarning, CodegenError

__all__ = ["cache_dir", "get_or_derive", "load_module", "write_module", "module_path",
           "STATS"]

#: Counters for this process: ``generated`` (modules written), ``loaded`` (modules
#: imported from disk), ``derived`` (derive_fn calls), ``derived_hits``.
STATS = {"generated": 0, "loaded": 0, "derived": 0, "derived_hits": 0}

_MODULES: dict = {}  # key -> (imported module, body text), for this process


def cache_dir() -> Path:
    """The cache root: ``$BONDLEG_CACHE_DIR`` if set, else ``~/.cache/bondleg``."""
    env = os.environ.get("BONDLEG_CACHE_DIR")
    root = Path(env) if env else Path.home() / ".cache" / "bondleg"
    return root


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def module_path(key: str) -> Path:
    """Path of the generated module with cache key ``key``."""
    return cache_dir() / "kernels" / f"bl_{key[:32]}.py"


def _wrap(key: str, body: str) -> str:
    digest = hashlib.sha256(body.encode()).hexdigest()
    return f"# bondleg-key: {key}\n# bondleg-sha256: {digest}\n{body}"


def _unwrap(text: str, key: str):
    """The body of a cached module, or None when the header or checksum is wrong."""
    lines = text.split("\n", 2)
    if len(lines) < 3:
        return None
    if lines[0] != f"# bondleg-key: {key}" or not lines[1].startswith("# bondleg-sha256: "):
        return None
    body = lines[2]
    if hashlib.sha256(body.encode()).hexdigest() != lines[1].split(": ", 1)[1]:
        return None
    return body


def write_module(key: str, body: str) -> Path:
    """Write a generated module body under its key (atomically); returns its path."""
    path = module_path(key)
    _atomic_write(path, _wrap(key, body).encode())
    STATS["generated"] += 1
    return path


def _import(key: str, path: Path):
    name = f"bondleg_kernels_{key[:32]}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod


def load_module(key: str, generate):
    """The module for ``key``: from this process, from disk, or ``generate()`` -> body.

    Parameters
    ----------
    key : str
    generate : callable () -> str
        Produces the module body; called only on a miss or a corrupt entry.

    Returns
    -------
    module, bool, str
        The imported module, whether it came from the cache (no generation),
        and the module body text.
    """
    if key in _MODULES:
        mod, body = _MODULES[key]
        return mod, True, body
    path = module_path(key)
    if path.exists():
        try:
            body = _unwrap(path.read_text(), key)
        except (OSError, UnicodeDecodeError):
            body = None
        if body is None:
            warnings.warn(f"kernel cache entry {path} is corrupt (bad header or checksum); "
                          "rebuilding it", CodegenCacheWarning, stacklevel=3)
        else:
            try:
                mod = _import(key, path)
            except Exception as err:  # noqa: BLE001 - any import failure means rebuild
                warnings.warn(f"kernel cache entry {path} failed to import ({err!r}); "
                              "rebuilding it", CodegenCacheWarning, stacklevel=3)
            else:
                STATS["loaded"] += 1
                _MODULES[key] = (mod, body)
                return mod, True, body
    body = generate()
    path = write_module(key, body)
    try:
        mod = _import(key, path)
    except Exception as err:
        raise CodegenError(
            f"the generated kernel module {path} does not import ({err}); this is a bug in "
            "codegen, please report it with the model") from err
    _MODULES[key] = (mod, body)
    return mod, False, body


def load_source(key: str, body: str):
    """Import a module from its source body (pickle restore), writing it to the cache if needed."""
    if key in _MODULES:
        return _MODULES[key][0]
    path = module_path(key)
    ok = False
    if path.exists():
        try:
            ok = _unwrap(path.read_text(), key) == body
        except (OSError, UnicodeDecodeError):
            ok = False
    if not ok:
        _atomic_write(path, _wrap(key, body).encode())
    mod = _import(key, path)
    _MODULES[key] = (mod, body)
    return mod


def _system_path(key: str) -> Path:
    from .generate import _versions

    h = hashlib.sha256(repr((key, sorted(_versions().items()))).encode()).hexdigest()
    return cache_dir() / "systems" / f"ds_{h[:32]}.pkl"


def get_or_derive(key: str, derive_fn):
    """A derived system from the cache, or ``derive_fn()`` (then cached).

    Parameters
    ----------
    key : str
        The caller's hash of everything the derivation depends on (e.g. the
        frozen graph's structure and element laws). Library versions are added.
    derive_fn : callable () -> DerivedSystem
        Called only on a miss (or a corrupt entry, with a warning).

    Returns
    -------
    DerivedSystem

    Examples
    --------
    >>> sys_ = get_or_derive("rlc-v1", lambda: build_rlc())  # doctest: +SKIP
    """
    if not isinstance(key, str) or not key:
        raise CodegenError(f"`key` must be a non-empty string; got {key!r}")
    path = _system_path(key)
    if path.exists():
        try:
            with open(path, "rb") as fh:
                system = pickle.load(fh)
        except Exception as err:  # noqa: BLE001 - unreadable pickle: rebuild
            warnings.warn(f"derived-system cache entry {path} is unreadable ({err!r}); "
                          "deriving again", CodegenCacheWarning, stacklevel=2)
        else:
            STATS["derived_hits"] += 1
            return system
    system = derive_fn()
    STATS["derived"] += 1
    _atomic_write(path, pickle.dumps(system, protocol=pickle.HIGHEST_PROTOCOL))
    return system
