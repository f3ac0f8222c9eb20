"""Ctrl-C that works at every moment, compiles and compiled runs included.

Why a plain ``KeyboardInterrupt`` is not enough. Python runs a signal handler
only in the main thread, between two bytecodes. During a numba compile
(30-60 s for the integrators) most of those bytecodes belong to the ``__del__``
methods of llvmlite objects and to ctypes callbacks, and an exception raised
there is printed as "Exception ignored in ..." and dropped: the compile, and
the command, went on to the end and exited 0. A compiled run (nopython code,
GIL released) runs no bytecode at all until it returns.

What this module does instead:

- :func:`install` (the command line calls it) puts in a SIGINT handler that
  first sets a flag (:func:`interrupted`) and then raises ``KeyboardInterrupt``.
  The flag survives a dropped exception: :func:`check` raises again, and the
  command line turns a set flag into exit status 130 whatever happened since.
- :func:`call` runs a long piece of work (a compile, a compiled run) in a
  helper thread while the main thread waits in short, interruptible waits,
  checking the flag each time. Ctrl-C then stops the wait within
  :data:`POLL_S`; the helper thread is abandoned (:func:`abandoned`), and the
  command line ends the process with ``os._exit(130)`` so that nothing waits
  for it. numba writes its cache files to a temporary name and renames them, so
  an abandoned compile leaves no half-written cache entry; the kernel modules are
  written the same way (:func:`bondgraph.files.atomic_write`).

Outside the main thread, or without :func:`install`, :func:`call` just calls.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["install", "uninstall", "interrupted", "check", "call", "abandoned", "reset",
           "POLL_S"]

#: How often the main thread looks at the flag while the work runs (s).
POLL_S = 0.05

_STATE = {"flag": False, "installed": None, "abandoned": 0}


def _handler(signum, frame):
    _STATE["flag"] = True
    raise KeyboardInterrupt


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def install() -> None:
    """Install the SIGINT handler (main thread only; idempotent) and clear the flag."""
    _STATE["flag"] = False
    _STATE["abandoned"] = 0
    if not _main_thread() or _STATE["installed"] is not None:
        return
    try:
        old = signal.signal(signal.SIGINT, _handler)
    except (ValueError, OSError):  # not the main interpreter, or no signals here
        return
    _STATE["installed"] = old


def uninstall() -> None:
    """Put the previous SIGINT handler back (after :func:`install`)."""
    old = _STATE["installed"]
    if old is not None and _main_thread():
        try:
            signal.signal(signal.SIGINT, old)
        except (ValueError, OSError):
            pass
    _STATE["installed"] = None


def reset() -> None:
    """Clear the flag (for tests)."""
    _STATE["flag"] = False


def interrupted() -> bool:
    """Whether SIGINT arrived since :func:`install`."""
    return bool(_STATE["flag"])


def check() -> None:
    """Raise ``KeyboardInterrupt`` if SIGINT arrived (even if its first raise was dropped)."""
    if _STATE["flag"]:
        raise KeyboardInterrupt


def abandoned() -> int:
    """How many helper threads were left running by an interrupt (still busy or not)."""
    return _STATE["abandoned"]


def call(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, interruptible by Ctrl-C even while ``fn`` runs compiled code.

    In the main thread with the handler installed, ``fn`` runs in a daemon
    helper thread and the main thread waits for it in steps of :data:`POLL_S`
    seconds. Its result is returned and its exception re-raised (with its
    traceback); a SIGINT raises ``KeyboardInterrupt`` here and leaves the helper
    thread to finish on its own (:func:`abandoned`). Elsewhere: a plain call.
    """
    if _STATE["installed"] is None or not _main_thread():
        return fn(*args, **kwargs)
    check()
    box: dict = {}
    done = threading.Event()  # not Thread.join: an interrupted join marks a live thread stopped

    def work():
        try:
            box["result"] = fn(*args, **kwargs)
        except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
            box["error"] = err
        finally:
            done.set()

    th = threading.Thread(target=work, name="bondleg-work", daemon=True)
    th.start()
    try:
        while not done.wait(POLL_S):
            check()
        check()
    except BaseException:
        if not done.is_set():
            _STATE["abandoned"] += 1
        raise
    if "error" in box:
        err = box.pop("error")
        try:
            raise err
        finally:
            del err
    return box.get("result")
