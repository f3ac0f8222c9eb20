"""The integrators compiled on two processes: ``bondleg warmup`` (and an installation's first
run) in about half the time on 2 cores.

numba compiles one function at a time, under one lock, and each compiled function's code
is optimised and turned into machine code again in every caller that links it: the
integrators' call tree (``integrate`` and ``integrate_batch`` -> ``drive`` -> the step
functions) cost 33 s of CPU on one core (measured 2026-12-21). Two of its parts do not
depend on what this process compiles meanwhile, and a second Python process
(:func:`worker`, started by :class:`Session`) compiles them:

1. ``radau_step`` (Radau IIA's step, its Newton iteration, the complex LU: 7 s), while this
   process compiles the other steps and the event location, until the typing of ``drive``
   reaches the call of ``radau_step``;
2. ``integrate_batch`` (3.5 s; it links ``drive``), started as soon as ``drive`` is
   compiled, while this process compiles ``integrate`` (which links ``drive`` too).

The second process writes numba's cache into a private folder of its own inside the
integrator cache (``NUMBA_CACHE_DIR``); when one of its functions is done, its files are
renamed into the integrators' cache folder (data first, index last), from where this
process's numba loads them instead of compiling: the same compiled code, bit for bit the
same results. The handover is a hook on the numba dispatcher's ``compile`` (installed only
for the session), so everything else compiles the ordinary way; if the second process
fails, or its signature of a function differs from the one asked for, this process
compiles that function itself (slower, never wrong). Ctrl-C, or the end of this process,
ends the second one (it dies with its parent) and removes its folder.

``BONDLEG_COMPILE_JOBS=1`` (or a single CPU) compiles everything in this process.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

__all__ = ["Session", "parallel", "worker", "SIGNATURES", "FIRST", "AFTER_DRIVE"]

#: the argument types of what the second process compiles (:func:`codegen._jit.signature`):
#: the types ``drive`` calls ``radau_step`` with, and those of a batch call
SIGNATURES = {
    "radau_step": "I1 f f f f f F1 F1 F1 F2 I1 F1 i F2 F3 C2 C1 I1 I1 F1 F1 I1",
    "locate_root": "I1 i f f F1 F1 F1 F1 F1 F1 F1 F1 i f f f f F1 F1 F2 I1 F1 F1 F1",
    "integrate_batch": "I1 F2 F2 F1 F1 F2 F1 F1 I1 I3 I2 F2 I2 F3 F3 I2 F3 F3 F3 I2 F2 F2 i i",
}
#: compiled by the second process from its start, in this order (the order in which the
#: typing of ``drive`` here asks for them): job -> the functions whose cache files it hands
#: over (``event_at`` is compiled as part of ``locate_root``)
FIRST = {"radau_step": ("radau_step",), "locate_root": ("locate_root", "event_at")}
#: compiled by the second process once ``drive`` is in the cache
AFTER_DRIVE = {"integrate_batch": ("integrate_batch",)}
#: the longest this process waits for one function of the second process (s)
WAIT_S = 900.0
_PREFIX = "prebuild-"


def jobs() -> int:
    """How many processes compile the integrators: ``BONDLEG_COMPILE_JOBS``, else 2 when the
    machine has 2 CPUs or more."""
    raw = os.environ.get("BONDLEG_COMPILE_JOBS", "").strip()
    if raw.isdigit() and int(raw) >= 1:
        return min(int(raw), 2)
    return 2 if (os.cpu_count() or 1) >= 2 else 1


@contextlib.contextmanager
def parallel(entries, log=None):
    """While the block compiles the integrator entry points `entries` (by calling them), a
    second process compiles the parts listed in :data:`FIRST` and :data:`AFTER_DRIVE`.

    Nothing happens (the block compiles everything) when ``integrate`` is cached already,
    is not among `entries`, or :func:`jobs` is 1.

    Parameters
    ----------
    entries : iterable of str
        Entry points the block will compile.
    log : callable (str) -> None, optional
        Progress lines.

    Yields
    ------
    Session or None
    """
    from . import integrators

    entries = tuple(entries)
    if jobs() < 2 or "integrate" not in entries or integrators.is_cached("integrate"):
        yield None
        return
    session = Session(with_batch="integrate_batch" in entries
                      and not integrators.is_cached("integrate_batch"), log=log)
    try:
        session.start()
        yield session
    except BaseException:
        session.close(kill=True)  # Ctrl-C: no waiting
        raise
    session.close()


class Session:
    """The second process and the hooks that hand its functions over (see the module text).

    Parameters
    ----------
    with_batch : bool
        Whether the second process also compiles ``integrate_batch`` once ``drive`` is done.
    log : callable (str) -> None, optional
    """

    def __init__(self, with_batch: bool = True, log=None):
        self.with_batch = with_batch
        self.log = log
        self.proc = None
        self.folder = None
        self.worker_cache = None
        self.results: dict = {}  # name -> message of the second process
        self.ready = threading.Condition()
        self.hooked: list = []
        self.stderr: list = []
        self.t0 = time.perf_counter()

    # ------------------------------------------------------------------ start, stop
    def start(self) -> None:
        from . import integrators

        mod = integrators.module()
        path = integrators._STATE["path"]
        _remove_stale(path.parent)
        self.folder = path.parent / f"{_PREFIX}{os.getpid()}"
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder.mkdir(mode=0o700)
        first = [job for job, names in FIRST.items()
                 if not all(_cached(getattr(mod, n)) for n in names)]
        env = dict(os.environ)
        env["NUMBA_CACHE_DIR"] = str(self.folder)
        root = str(Path(__file__).resolve().parent.parent)  # this code, whatever the cwd
        env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "codegen.prebuild", mod.__name__, str(path), str(os.getpid()),
             ",".join(first)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            cwd=self.folder, env=env, text=True)
        threading.Thread(target=self._read, daemon=True, name="bondleg-prebuild-out").start()
        threading.Thread(target=self._drain, daemon=True, name="bondleg-prebuild-err").start()
        for job in first:
            for name in FIRST[job]:
                self._hook(getattr(mod, name), before=job)
        if self.with_batch and not _cached(mod.integrate_batch):
            for job, names in AFTER_DRIVE.items():
                self._hook(mod.drive, after=job)
                for name in names:
                    self._hook(getattr(mod, name), before=job)
        self._say(f"second process started for {', '.join(first) or 'nothing yet'}"
                  + (", then integrate_batch" if self.with_batch else ""))

    def close(self, kill: bool = False) -> None:
        """Remove the hooks, end the second process (at once with `kill`), remove its folder."""
        for disp in self.hooked:
            disp.__dict__.pop("compile", None)
        self.hooked.clear()
        proc = self.proc
        if proc is not None:
            if kill:
                proc.kill()
            with contextlib.suppress(OSError):
                proc.stdin.close()  # the second process ends when its input does
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            self.proc = None
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)

    # ------------------------------------------------------------------ the two pipes
    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            with self.ready:
                if "cache" in msg:
                    self.worker_cache = Path(msg["cache"])
                elif "name" in msg:
                    self.results[msg["name"]] = msg
                self.ready.notify_all()
        with self.ready:
            self.results["__end__"] = {}
            self.ready.notify_all()

    def _drain(self) -> None:
        for line in self.proc.stderr:
            self.stderr = (self.stderr + [line.rstrip()])[-20:]

    def _say(self, line: str) -> None:
        if self.log is not None:
            self.log(f"[{time.perf_counter() - self.t0:5.1f} s, cpu {time.process_time():5.1f}] {line}")

    # ------------------------------------------------------------------ hand-over
    def _hook(self, disp, before=None, after=None) -> None:
        orig = disp.compile  # the bound method of the class

        def compile(sig):
            if before is not None:
                self._take(disp, before)
            out = orig(sig)
            if after is not None and disp.__dict__.pop("compile", None) is not None:  # once
                self._order(after, disp)
            return out

        disp.__dict__["compile"] = compile
        self.hooked.append(disp)

    def _wait(self, name: str):
        deadline = time.monotonic() + WAIT_S
        with self.ready:
            while name not in self.results and "__end__" not in self.results:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.ready.wait(min(left, 1.0))
            return self.results.get(name)

    def _take(self, disp, job: str) -> None:
        """Move the second process's cache files of ``disp`` (made by `job`) into place, before
        ``disp`` compiles (it then loads them)."""
        disp.__dict__.pop("compile", None)  # once
        if _cached(disp):
            return
        name = disp.py_func.__name__
        t0 = time.perf_counter()
        msg = self._wait(job)
        waited = time.perf_counter() - t0
        files = (msg or {}).get("files", {}).get(name)
        if not files:
            why = (msg or {}).get("error") or "; ".join(self.stderr[-3:]) or "it ended early"
            self._say(f"{name}: the second process did not compile it ({why}); compiling it here")
            return
        index, _ = _cache_files(disp)
        try:
            for f in sorted(files, key=lambda f: f.endswith(".nbi")):  # the index last
                os.replace(f, index.parent / Path(f).name)
        except OSError as err:
            self._say(f"{name}: cannot move its cache files ({err}); compiling it here")
            return
        if name != job:
            self._say(f"{name}: compiled by the second process with {job}")
            return
        self._say(f"{name}: compiled by the second process in {msg['seconds']:.1f} s "
                  f"({msg['cpu']:.1f} s CPU)"
                  + (f" (waited {waited:.1f} s for it)" if waited >= 0.1 else ""))

    def _order(self, name: str, dep) -> None:
        """``dep`` (drive) is compiled and cached: give the second process its files, then
        ask for `name`."""
        if self.proc is None or self.proc.poll() is not None:
            return
        with self.ready:
            while self.worker_cache is None and "__end__" not in self.results:
                self.ready.wait(1.0)
        if self.worker_cache is None:
            return
        index, data = _cache_files(dep)
        try:
            self.worker_cache.mkdir(parents=True, exist_ok=True)
            for f in [*data, index]:  # the index last
                dst = self.worker_cache / f.name
                tmp = dst.with_name(dst.name + ".part")
                try:
                    os.link(f, tmp)
                except OSError:
                    shutil.copy2(f, tmp)
                os.replace(tmp, dst)
            self.proc.stdin.write(json.dumps({"compile": name}) + "\n")
            self.proc.stdin.flush()
        except OSError as err:
            self._say(f"{name}: cannot hand it to the second process ({err}); compiling it here")
            return
        self._say(f"{dep.py_func.__name__.lstrip('_')} compiled; {name} started in the second "
                  "process")


def _cache_files(disp):
    from ._jit import cache_files_of

    return cache_files_of(disp)


def _cached(disp) -> bool:
    index, _ = _cache_files(disp)
    return index is not None and index.exists()


def _remove_stale(folder: Path) -> None:
    """Remove the private folders of second processes whose parent is gone (a killed run)."""
    for d in folder.glob(f"{_PREFIX}*"):
        pid = d.name[len(_PREFIX):]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except OSError:  # alive, someone else's
            pass


# ---------------------------------------------------------------------- the second process
def _die_with_parent(parent: int) -> None:
    """End this process when `parent` ends (Linux: at once; elsewhere: within 0.5 s)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C in a terminal: end at once
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def worker(argv) -> int:
    """The second process: compile the functions named in ``argv[3]`` (comma separated), then
    those asked for on stdin (one JSON object per line, ``{"compile": name}``), reporting
    each on stdout (``{"name", "files", "seconds"}`` or ``{"name", "error"}``).

    ``argv``: the integrator module's import name, its file, the parent's process id, the
    first functions. numba's cache goes to ``NUMBA_CACHE_DIR`` (the parent's private folder).
    """
    name, path, parent, first = argv
    _die_with_parent(int(parent))
    os.umask(0o077)  # the cache is private (codegen.cache._check_tree)
    from . import cache
    from ._jit import cache_files_of, signature
    from .integrators import compiling

    mod = cache.import_file(name, Path(path))

    def say(msg):
        sys.stdout.write(json.dumps(msg) + "\n")
        sys.stdout.flush()

    index, _ = cache_files_of(mod.drive)
    say({"cache": str(index.parent)})

    jobs = {**FIRST, **AFTER_DRIVE}

    def build(job):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            with compiling(mod):
                getattr(mod, job).compile(signature(SIGNATURES[job]))
            files = {}
            for fname in jobs[job]:
                index, data = cache_files_of(getattr(mod, fname))
                files[fname] = [str(f) for f in [*data, index]]
            say({"name": job, "files": files, "seconds": time.perf_counter() - t0,
                 "cpu": time.process_time() - c0})
        except Exception as err:  # noqa: BLE001 - reported; the parent compiles it instead
            say({"name": job, "error": f"{type(err).__name__}: {err}"})

    for fname in filter(None, first.split(",")):
        build(fname)
    for line in sys.stdin:
        try:
            fname = json.loads(line)["compile"]
        except (ValueError, KeyError, TypeError):
            continue
        build(fname)
    return 0


if __name__ == "__main__":
    sys.exit(worker(sys.argv[1:]))
