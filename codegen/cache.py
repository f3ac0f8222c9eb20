"""On-disk caches: generated kernel modules, the integrator module and derived systems.

Layout under the cache directory (``$BONDLEG_CACHE_DIR``, else ``~/.cache/bondleg``)::

    kernels/bl_<key[:32]>.py            a model's generated kernels (numba caches beside
                                        them in __pycache__)
    kernels/bl_<h>.so, bl_<h>.so.sha256 the same kernels built by the C compiler (h: hash of
                                        the C source, the compiler and its flags), and
                                        the checksum of the library
    integrators/bl_integrators_<h>.py   the model-independent integrators (h: hash of
                                        their source and the library versions)
    systems/ds_<sha(key)>.pkl           pickled DerivedSystem, keyed by the caller's hash

A kernel module's key (:func:`codegen.generate.model_key`) covers the system's
``content_hash()``, the parameter defaults, the events with their settings,
the generator version and the numba, sympy, numpy and Python versions, so a
changed model never loads a stale kernel. Each module starts with its key and
the sha256 of its body; a file whose checksum does not match, or that fails to
import, is rebuilt with a :class:`~codegen.errors.CodegenCacheWarning`. numba's
own cache files (``*.nbi``, ``*.nbc``) that fail to load are deleted and
compiled again, with the same warning (:func:`guard_numba`).

Trust. Whoever can write the cache can make this process run code (modules are
imported, numba's ``__pycache__`` files and ``systems/*.pkl`` are pickles,
``index/`` names the kernel a model runs). So the cache is trusted only as a
whole: the directory and every folder and file in it must belong to the user
and must not be writable by group or others, and none may be a symbolic link.
It is created with mode 0700 (files 0600); once per process, before anything
in it is read, the whole tree is checked, and a cache that fails is refused
with a :class:`~codegen.errors.CodegenCacheError` naming the first offending
path and the fix (``chmod -R go-w``, or remove it: it is only a cache). A cache directory that cannot be used (missing and not creatable,
not writable, or a file where it or one of its subdirectories should be) is
replaced, for this process, by a private temporary one, with a warning.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib.util
import os
import pickle
import re
import shutil
import stat
import sys
import tempfile
import warnings
from pathlib import Path

from bondgraph.files import atomic_write

from . import interrupt
from .errors import CodegenCacheError, CodegenCacheWarning, CodegenError

__all__ = ["cache_dir", "get_or_derive", "load_module", "load_existing", "load_source",
           "write_module", "module_path", "guard_numba", "numba_cache_files", "load_binary",
           "store_binary", "STATS", "SUBDIRS", "write_private"]

#: Counters for this process: ``generated`` (modules written), ``loaded`` (modules
#: imported from disk), ``derived`` (derive_fn calls), ``derived_hits``,
#: ``numba_rebuilt`` (numba cache files found unreadable and deleted), ``built``
#: (binaries built, e.g. C kernel libraries), ``binary_hits``.
STATS = {"generated": 0, "loaded": 0, "derived": 0, "derived_hits": 0, "numba_rebuilt": 0,
         "built": 0, "binary_hits": 0}

#: Subdirectories of the cache directory.
SUBDIRS = ("kernels", "integrators", "systems", "index")

_MODULES: dict = {}  # key -> (imported module, body text), for this process
_RESOLVED: dict = {}  # configured root (str) -> the directory in use
_FALLBACK: list = []  # the private temporary cache of this process, if one was needed


# -- the directory -------------------------------------------------------------------------
def _configured_root() -> Path:
    env = os.environ.get("BONDLEG_CACHE_DIR")
    return Path(env).expanduser().absolute() if env else Path.home() / ".cache" / "bondleg"


def _check_secure(path: Path, st) -> None:
    """Refuse a directory another user owns or that group/others may write."""
    if os.name == "nt":  # pragma: no cover - no POSIX owner/mode bits
        return
    uid = os.getuid()
    if st.st_uid != uid:
        raise CodegenCacheError(
            f"the kernel cache directory `{path}` belongs to user id {st.st_uid}, not to you "
            f"(uid {uid}); whoever can write it can run code in your processes. Set "
            "BONDLEG_CACHE_DIR to a directory of your own (for example ~/.cache/bondleg), "
            f"or remove `{path}`")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CodegenCacheError(
            f"the kernel cache directory `{path}` is writable by {_who(st)} (mode "
            f"{stat.S_IMODE(st.st_mode):04o}); whoever can write it can run code in your "
            f"processes. Fix: `chmod 700 {path}`, or set BONDLEG_CACHE_DIR to a private "
            "directory")


def _who(st) -> str:
    return " and ".join(w for w, bit in (("group", stat.S_IWGRP), ("others", stat.S_IWOTH))
                        if st.st_mode & bit)


def _check_tree(root: Path) -> None:
    """Trust the cache only as a whole: every folder and file under `root` is the user's
    and writable by nobody else, and none is a symbolic link.

    Kernel modules are imported, numba's ``__pycache__`` files and ``systems/*.pkl``
    are pickles, ``index/`` says which kernel a model runs: one file that someone
    else can write is enough to run their code here.
    """
    if os.name == "nt":  # pragma: no cover - no POSIX owner/mode bits
        return
    uid = os.getuid()
    fix = (f"Fix: `chmod -R go-w {root}` (and make it yours: `chown -R $(id -u) {root}`), "
           f"or remove `{root}` (it is only a cache), or set BONDLEG_CACHE_DIR to a private "
           "directory")
    stack = [root]
    while stack:
        folder = stack.pop()
        try:
            entries = list(os.scandir(folder))
        except OSError as err:
            raise CodegenCacheError(
                f"the kernel cache `{root}` cannot be checked: `{folder}` cannot be read "
                f"({err.strerror or err}). {fix}") from None
        for e in entries:
            try:
                st = e.stat(follow_symlinks=False)
            except FileNotFoundError:  # removed meanwhile (another process cleaning up)
                continue
            path = Path(e.path)
            if stat.S_ISLNK(st.st_mode):
                raise CodegenCacheError(
                    f"`{path}` in the kernel cache `{root}` is a symbolic link; the cache is "
                    f"trusted only when everything in it is your own file. Remove `{path}`. "
                    f"{fix}")
            if st.st_uid != uid:
                raise CodegenCacheError(
                    f"`{path}` in the kernel cache `{root}` belongs to user id {st.st_uid}, not "
                    f"to you (uid {uid}); whoever can write it can run code in your processes. "
                    f"{fix}")
            if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
                raise CodegenCacheError(
                    f"`{path}` in the kernel cache `{root}` is writable by {_who(st)} (mode "
                    f"{stat.S_IMODE(st.st_mode):04o}); whoever can write it can run code in "
                    f"your processes. {fix}")
            if stat.S_ISDIR(st.st_mode):
                stack.append(path)


def _usable(path: Path) -> str | None:
    """None if ``path`` is a usable cache directory (created with mode 0700 if missing).

    Returns the reason when it cannot be used; raises CodegenError when it is
    insecure (see the module docstring).
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        try:
            os.makedirs(path, mode=0o700, exist_ok=True)
            st = os.stat(path)
        except OSError as err:
            return f"it cannot be created: {err.strerror or err}"
    except NotADirectoryError:
        return "a file stands where one of its parent directories should be"
    except OSError as err:
        return f"it cannot be read: {err.strerror or err}"
    if not stat.S_ISDIR(st.st_mode):
        return f"`{path}` is a file, not a directory"
    _check_secure(path, st)
    if not os.access(path, os.W_OK | os.X_OK):
        return "it is not writable"
    return None


def _fallback(root: Path, reason: str) -> Path:
    if not _FALLBACK:
        tmp = Path(tempfile.mkdtemp(prefix="bondleg-cache-"))  # mode 0700
        for sub in SUBDIRS:
            (tmp / sub).mkdir(mode=0o700)
        _FALLBACK.append(tmp)
        atexit.register(shutil.rmtree, tmp, True)
    tmp = _FALLBACK[0]
    warnings.warn(
        f"the kernel cache directory `{root}` cannot be used ({reason}); using a private "
        f"temporary cache `{tmp}` for this process, so compiled kernels are not kept. Fix: "
        "set BONDLEG_CACHE_DIR to a writable directory of your own, or repair that path",
        CodegenCacheWarning, stacklevel=4)
    return tmp


def _resolve(root: Path) -> Path:
    reason = _usable(root)
    if reason is None:
        for sub in SUBDIRS:
            reason = _usable(root / sub)
            if reason is not None:
                break
    if reason is not None:
        return _fallback(root, reason)
    _check_tree(root)
    return root


def cache_dir() -> Path:
    """The cache directory in use: ``$BONDLEG_CACHE_DIR``, else ``~/.cache/bondleg``.

    Checked once per process and configured path (see the module docstring):
    a missing directory is created with mode 0700; an unusable one is replaced
    by a private temporary directory, with a :class:`CodegenCacheWarning`.

    Raises
    ------
    CodegenError
        If the directory, or any folder or file in it, belongs to another user, is
        writable by group or others, or is a symbolic link (:func:`_check_tree`).
    """
    root = _configured_root()
    key = str(root)
    got = _RESOLVED.get(key)
    if got is None:
        got = _resolve(root)
        _RESOLVED[key] = got
    return got


@contextlib.contextmanager
def private_umask():
    """umask 077 while the cache is written by others' code (numba's cache files, Python's
    ``__pycache__``): with a umask of 002 they would come out group-writable, and the
    next process would refuse the cache (:func:`_check_tree`)."""
    if os.name == "nt":  # pragma: no cover
        yield
        return
    old = os.umask(0o077)
    try:
        yield
    finally:
        os.umask(old)


def _mkdir_private(path: Path) -> None:
    """Create ``path`` (and missing parents) if needed; new leaf directories get mode 0700."""
    if not path.is_dir():
        os.makedirs(path, mode=0o700, exist_ok=True)


def write_private(path: Path, data: bytes) -> None:
    """Write a cache file atomically (:func:`bondgraph.files.atomic_write`), mode 0600."""
    _mkdir_private(path.parent)
    atomic_write(path, data, perm=0o600)


# -- numba's cache files -------------------------------------------------------------------
def numba_cache_files(module_file: Path, py_func=None) -> list:
    """numba's cache files (``*.nbi`` index, ``*.nbc`` data) of the module ``module_file``.

    They are in ``__pycache__`` beside the module, or where numba's cache
    locator puts those of ``py_func`` (a function of that module; e.g. under
    ``NUMBA_CACHE_DIR``).
    """
    module_file = Path(module_file)
    dirs = {module_file.parent / "__pycache__"}
    if py_func is not None:
        from ._jit import cache_path_of

        where = cache_path_of(py_func)
        if where:
            dirs.add(Path(where))
    out = []
    for d in dirs:
        if d.is_dir():
            out.extend(f for f in d.glob(f"{module_file.stem}.*")
                       if f.suffix in (".nbi", ".nbc"))
    return sorted(out)


def _from_numba_cache(err: BaseException) -> bool:
    """Whether ``err`` was raised while numba read its cache (index or data files)."""
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        tb = err.__traceback__
        while tb is not None:
            name = tb.tb_frame.f_globals.get("__name__", "")
            if name in ("numba.core.caching", "numba.core.serialize"):
                return True
            tb = tb.tb_next
        err = err.__context__
    return False


def guard_numba(build, module_file: Path, what: str, py_func=None):
    """``build()``, rebuilding numba's cache of ``module_file`` once if it cannot be read.

    A truncated or garbled ``*.nbi``/``*.nbc`` file makes numba raise (e.g.
    ``UnpicklingError``) on every load. Such an error, raised from numba's
    cache reader, deletes that module's numba cache files with a
    :class:`CodegenCacheWarning` and calls ``build()`` again, which compiles
    afresh. Other errors propagate.
    """
    def private_build():
        with private_umask():  # numba writes its cache files
            return build()

    try:
        # Ctrl-C stops the wait at once (see codegen.interrupt)
        return interrupt.call(private_build)
    except Exception as err:  # noqa: BLE001 - filtered by where it was raised
        if not _from_numba_cache(err):
            raise
        files = numba_cache_files(module_file, py_func)
        warnings.warn(
            f"numba's cache of {what} ({', '.join(f.name for f in files) or 'no files'} in "
            f"`{Path(module_file).parent}`) cannot be read ({type(err).__name__}: {err}); "
            "deleting it and compiling again", CodegenCacheWarning, stacklevel=3)
        for f in files:
            try:
                f.unlink()
            except FileNotFoundError:
                pass
        STATS["numba_rebuilt"] += 1
        return interrupt.call(private_build)


# -- kernel modules --------------------------------------------------------------------------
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
    write_private(path, _wrap(key, body).encode())
    STATS["generated"] += 1
    return path


def import_file(name: str, path: Path):
    """Import the file ``path`` as module ``name`` (registered in ``sys.modules``)."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        with private_umask():  # its __pycache__ is part of the cache
            spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod


def _import(key: str, path: Path):
    return import_file(f"bondleg_kernels_{key[:32]}", path)


def _read_cached(key: str, path: Path):
    """(module, body) of a valid cache entry, or None (with a warning if it is corrupt)."""
    try:
        body = _unwrap(path.read_text(), key)
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError):
        body = None
    if body is None:
        warnings.warn(f"kernel cache entry {path} is corrupt (bad header or checksum); "
                      "rebuilding it", CodegenCacheWarning, stacklevel=4)
        return None
    try:
        mod = _import(key, path)
    except Exception as err:  # noqa: BLE001 - any import failure means rebuild
        warnings.warn(f"kernel cache entry {path} failed to import ({err!r}); "
                      "rebuilding it", CodegenCacheWarning, stacklevel=4)
        return None
    STATS["loaded"] += 1
    return mod, body


def load_existing(key: str):
    """``(module, body)`` for ``key`` from this process or the disk cache, else None.

    Never generates code (and imports no sympy): a missing or corrupt entry
    gives None (a corrupt one with a warning).
    """
    if key in _MODULES:
        return _MODULES[key]
    got = _read_cached(key, module_path(key))
    if got is not None:
        _MODULES[key] = got
    return got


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
    got = load_existing(key)
    if got is not None:
        return got[0], True, got[1]
    body = generate()
    path = write_module(key, body)
    try:
        mod = _import(key, path)
    except Exception as err:
        path.unlink(missing_ok=True)  # no entry that fails to import stays in the cache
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
        write_private(path, _wrap(key, body).encode())
    mod = _import(key, path)
    _MODULES[key] = (mod, body)
    return mod


# -- built binaries (C kernel libraries) ---------------------------------------------------
_BINARY_NAME = re.compile(r"bl_[0-9a-f]{32}\.(so|dylib|dll)")


#: the cache folders binaries live in: a model's kernels, or the model-independent
#: integrators (the C driver of codegen._cdrive)
_BINARY_FOLDERS = ("kernels", "integrators")


def _binary_path(name: str, folder: str = "kernels") -> Path:
    if not _BINARY_NAME.fullmatch(name):
        raise CodegenError(f"a cached binary is named bl_<32 hex digits>.so; got {name!r}")
    if folder not in _BINARY_FOLDERS:
        raise CodegenError(f"a cached binary lives in {' or '.join(_BINARY_FOLDERS)}; got "
                           f"{folder!r}")
    return cache_dir() / folder / name


def load_binary(name: str, folder: str = "kernels") -> Path | None:
    """The path of the cached binary `name` if it is there and intact, else None.

    `name` is ``bl_<content hash>.so``: the caller's hash of everything the file is
    built from. Beside it, ``<name>.sha256`` holds the checksum of its bytes; a file
    whose checksum does not match is removed with a :class:`CodegenCacheWarning`
    (the caller builds it again). `folder`: ``kernels`` or ``integrators``.
    """
    path = _binary_path(name, folder)
    try:
        data = path.read_bytes()
        want = path.with_name(name + ".sha256").read_text().strip()
    except FileNotFoundError:
        return None
    except OSError:
        want, data = "", b""
    if hashlib.sha256(data).hexdigest() != want:
        warnings.warn(f"kernel cache entry {path} is corrupt (bad checksum); rebuilding it",
                      CodegenCacheWarning, stacklevel=3)
        for f in (path, path.with_name(name + ".sha256")):
            try:
                f.unlink()
            except FileNotFoundError:
                pass
        return None
    STATS["binary_hits"] += 1
    return path


def store_binary(name: str, build, folder: str = "kernels") -> Path:
    """Build the binary `name` into the cache folder `folder`: ``build(tmp_path)`` writes
    it, then its checksum is recorded and it is moved into place (atomically); returns its
    path."""
    path = _binary_path(name, folder)
    _mkdir_private(path.parent)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=name, suffix=".tmp")
    os.close(fd)
    try:
        build(Path(tmp))
        digest = hashlib.sha256(Path(tmp).read_bytes()).hexdigest()
        write_private(path.with_name(name + ".sha256"), digest.encode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    STATS["built"] += 1
    return path


# -- derived systems -------------------------------------------------------------------------
def _system_path(key: str) -> Path:
    from ._versions import versions

    h = hashlib.sha256(repr((key, sorted(versions().items()))).encode()).hexdigest()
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
    from ._sympickle import dumps  # loading rebuilds the expressions without evaluating them

    write_private(path, dumps(system))
    return system
