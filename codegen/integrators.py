"""The model-independent integrators: written into the kernel cache, compiled once, loaded.

The numba source lives in ``codegen/_integrators_core.py``, ``_integrators_steps.py``
and ``_integrators.py`` (:data:`SOURCE_PARTS`); :func:`source` joins them into one
module text (dropping their imports of each other) and :func:`module` copies that text to ``<cache>/integrators/bl_integrators_<h>.py``, where ``h`` hashes
the text, the calling convention and status table it imports (:mod:`codegen._abi`,
:mod:`codegen.status`, whose numbers numba compiles in) and the library versions, and imports it from there: numba's disk
cache then sits beside it, in the user's own cache directory, and the package
directory (site-packages may be read-only) is never written. Every model calls
the same compiled code; a model only adds its kernels (see
:mod:`codegen._integrators` for the calling convention).

Entry points (numba dispatchers of that module)::

    integrate        one run (Dormand-Prince 5(4), Rosenbrock 2(3), Radau IIA 5)
    integrate_batch  rows lo..hi of B runs (the caller runs row ranges on threads)
    rhs_many         xdot at many points
    outputs_many     outputs at many points

:func:`entry` returns an entry point compiled for given arguments. The first
time an entry point is compiled in an installation (no numba cache file yet),
one line on stderr says so and roughly how long it takes; ``bondleg warmup``
(:func:`warmup`) compiles them all ahead of time.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import signal
import sys
import threading
import warnings
from pathlib import Path

from . import cache
from .errors import CodegenCacheWarning

__all__ = ["module", "entry", "is_cached", "source", "ENTRY_POINTS",
           "COMPILE_SECONDS"]

ENTRY_POINTS = ("integrate", "integrate_batch", "rhs_many", "outputs_many")

#: Rough one-time compile cost of each entry point on 2 cores, for the first-run message
#: (measured 2026-12-21, benchmarks/bench_warmup.py: all four 22 s of CPU in this process
#: with the second one (codegen.prebuild), 28 s in one process, 26-34 s wall at a load of 2,
#: 40-70 s at a load of 3-5; integrate_batch, a loop around the driver, 3-6 s alone; the
#: others 1 s).
COMPILE_SECONDS = {"integrate": "20-40 s", "integrate_batch": "3-10 s", "rhs_many": "1-2 s",
                   "outputs_many": "1-2 s"}

#: the files of the integrator source, in the order they are joined
SOURCE_PARTS = ("_integrators_core.py", "_integrators_steps.py", "_integrators.py")
#: modules the integrator source imports constants from (part of its content hash)
_CONSTANT_MODULES = ("_abi.py", "status.py")
_HERE = Path(__file__).parent
_STATE: dict = {}  # "module", "path", "source"
#: name -> dispatcher already compiled (or loaded) in this process
READY: dict = {}


def source() -> str:
    """The text of the integrator module."""
    text = _STATE.get("source")
    if text is None:
        text = "\n\n".join(_joinable((_HERE / name).read_text(encoding="utf-8"))
                             for name in SOURCE_PARTS)
        _STATE["source"] = text
    return text


def _joinable(text: str) -> str:
    """``text`` without its imports from the other parts (they share one module when joined)."""
    parts = {f"codegen.{name[:-3]}" for name in SOURCE_PARTS}
    lines = text.split("\n")
    for node in reversed(ast.parse(text).body):
        if isinstance(node, ast.ImportFrom) and node.module in parts:
            del lines[node.lineno - 1:node.end_lineno]
    return "\n".join(lines)


def _digest() -> str:
    from ._versions import versions

    h = hashlib.sha256(source().encode())
    for name in _CONSTANT_MODULES:
        h.update((_HERE / name).read_bytes())
    # (its own source and constants, not the rest of codegen: an edit elsewhere keeps them)
    h.update(repr(sorted((k, v) for k, v in versions().items() if k != "codegen")).encode())
    return h.hexdigest()[:20]


def module_path() -> Path:
    """Where the integrator module lives in the cache."""
    return cache.cache_dir() / "integrators" / f"bl_integrators_{_digest()}.py"


def module():
    """The imported integrator module (written to the cache first if missing or altered)."""
    mod = _STATE.get("module")
    if mod is not None:
        return mod
    text = source()
    path = module_path()
    try:
        current = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        current = None
    except (OSError, UnicodeDecodeError):
        current = ""
    if current != text:
        if current is not None:
            warnings.warn(f"integrator cache entry {path} differs from the installed source; "
                          "rewriting it", CodegenCacheWarning, stacklevel=2)
            # its numba cache belongs to the altered text
            for f in cache.numba_cache_files(path):
                f.unlink(missing_ok=True)
        cache.write_private(path, text.encode("utf-8"))
    mod = cache.import_file(f"bondleg_integrators_{_digest()}", path)
    _STATE["module"] = mod
    _STATE["path"] = path
    return mod


def _index_file(dispatcher):
    try:
        return Path(dispatcher._cache._cache_file._index_path)
    except AttributeError:  # another numba layout: assume not cached
        return None


def is_cached(name: str) -> bool:
    """Whether numba's disk cache holds entry point ``name`` (its index file exists)."""
    idx = _index_file(getattr(module(), name))
    return idx is not None and idx.exists()


def _say_compiling(name: str, path: Path) -> None:
    what = {"integrate": "the integrators (Dormand-Prince 5(4), Rosenbrock 2(3), Radau IIA 5)",
            "integrate_batch": "the batch integrator",
            "rhs_many": "the rhs evaluator", "outputs_many": "the outputs evaluator"}[name]
    if _STATE.get("quiet"):
        return
    print(f"bondleg: compiling {what} once for this installation, about "
          f"{COMPILE_SECONDS[name]} on 2 cores (cached in {path.parent}; `bondleg warmup` "
          "does this ahead of time)", file=sys.stderr, flush=True)


def entry(name: str, args: tuple):
    """Entry point ``name`` compiled (or loaded from numba's cache) for ``args``.

    Parameters
    ----------
    name : str
        One of :data:`ENTRY_POINTS`.
    args : tuple
        Arguments of a call, used for their numba types only.

    Returns
    -------
    numba dispatcher
    """
    disp = READY.get(name)
    if disp is not None:
        return disp
    import numba

    mod = module()
    disp = getattr(mod, name)
    sig = tuple(numba.typeof(a) for a in args)
    if not is_cached(name):
        _say_compiling(name, _STATE["path"])

    from . import prebuild

    # integrate / integrate_batch: a second process compiles parts of them meanwhile
    with prebuild.parallel((name,), mod, _STATE["path"]), _ctrl_c_kept() as interrupted:
        def build():
            try:
                with prebuild.compiling(mod):
                    return disp.compile(sig)
            finally:
                if interrupted:  # before guard_numba mistakes the aftermath for a bad cache
                    raise KeyboardInterrupt

        cache.guard_numba(build, _STATE["path"], f"the integrator `{name}`", disp.py_func)
    READY[name] = disp
    return disp


@contextlib.contextmanager
def _ctrl_c_kept():
    """A Ctrl-C during numba's compilation is kept and raised again when the compiler returns.

    llvmlite calls back into Python through ctypes while it compiles; a KeyboardInterrupt
    raised inside such a callback is printed and dropped by ctypes ("Exception ignored on
    calling ctypes callback function"), and numba then fails with a RuntimeError from its
    cache code, which looked like an unreadable cache (its files were deleted and everything
    compiled again, and the interrupt was lost). Yields a list that is non-empty once SIGINT
    arrived. Only in the main thread, and only over Python's own default handler.
    """
    hit: list = []
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield hit
        return

    def handler(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield hit
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if hit:
        raise KeyboardInterrupt
