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

``BONDLEG_COMPILE_JOBS=1`` compiles everything in this process, ``=2`` always uses the second
one; by default it is used when a CPU is free (:func:`jobs`).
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

__all__ = ["Session", "parallel", "compiling", "worker", "jobs", "SIGNATURES", "FIRST",
           "AFTER_DRIVE", "ALWAYS", "OPTIMISED_WHOLE", "VECTORIZED", "HISTORY"]

#: the argument types of what the second process compiles (:func:`codegen._jit.signature`):
#: the types ``drive`` calls ``radau_step`` with, and those of a batch call
SIGNATURES = {
    "radau_step": "I1 f f f f f F1 F1 F1 F2 I1 F1 i F2 F3 C2 C1 I1 I1 F1 F1 I1",
    "locate_root": "I1 i f f F1 F1 F1 F1 F1 i f f f f F1 F1 F2 I1 F1 F1 F1",
    "integrate_batch": "I1 F2 F2 F1 F1 F2 F1 F1 I1 I3 I2 F2 I2 F3 F3 I2 F3 F3 F3 I2 F2 F2 i i",
    # CompiledModel.rhs / outputs at one point (t a read-only broadcast)
    "rhs_many": "I1 R1 F2 F1 F2 F1 F2 I1",
    "outputs_many": "I1 R1 F2 F1 F2 F1 F2 I1",
}
#: compiled by the second process from its start, in this order (the order in which the
#: typing of ``drive`` here asks for them): job -> the functions whose cache files it hands
#: over (``event_at`` is compiled as part of ``locate_root``)
FIRST = {"radau_step": ("radau_step",), "locate_root": ("locate_root", "event_at"),
         "rhs_many": ("rhs_many",), "outputs_many": ("outputs_many",)}
#: compiled by the second process once ``drive`` is in the cache
AFTER_DRIVE = {"integrate_batch": ("integrate_batch",)}
#: the compiled functions of the integrator module whose library gets numba's whole-module
#: optimisation: the driver, where the step functions and helpers are linked and inlined,
#: and the entry points called from Python. The others skip it (:func:`compiling`): the
#: helpers' own machine code never runs (only their code linked into ``drive`` does, and
#: drive's whole-module pass optimises it there), and ``integrate_batch`` allocates once per
#: call and then only calls ``drive``, whose code is optimised already. (``integrate``
#: without it cost 0.3 us more per call, on its allocations.)
OPTIMISED_WHOLE = ("drive", "integrate", "rhs_many", "outputs_many", "rhs_loop")
#: helpers optimised whole with LLVM's loop vectorizer on (:func:`codegen._jit.vectorized`):
#: Dormand-Prince's output rows of a step, whose vectorised code is linked into ``drive``
VECTORIZED = ("dp_dense_rows",)
#: jobs of :data:`FIRST` run whenever drive is compiled (the others: when their entry point is)
ALWAYS = ("radau_step", "locate_root")
#: the longest this process waits for one function of the second process (s)
WAIT_S = 900.0
_PREFIX = "prebuild-"


def jobs() -> int:
    """How many processes compile the integrators: ``BONDLEG_COMPILE_JOBS`` (1 or 2), else 2
    when the machine has 2 CPUs or more and about a CPU to spare (1-minute load average below
    the number of CPUs minus 0.5), else 1.

    The second process costs 5-6 s of CPU more in all (its start, its own copies of shared
    helpers, loading what it hands over). On a busy machine Linux shares the CPUs between
    sessions, not processes: the two processes then split one session's share. Measured on
    2 CPUs, ``bondleg warmup --no-models``: at a load average of 0.8-1.1, 21.5 s on two
    processes and 27.4 s in one; at 2.1-2.4, 30.0 s and 28.1 s (medians); at 3-5, 38-69 s
    and 32-56 s.
    """
    raw = os.environ.get("BONDLEG_COMPILE_JOBS", "").strip()
    if raw.isdigit() and int(raw) >= 1:
        return min(int(raw), 2)
    cpus = os.cpu_count() or 1
    return 2 if cpus >= 2 and _load() < cpus - 0.5 else 1


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except (OSError, AttributeError):  # not measurable here
        return 0.0


@contextlib.contextmanager
def compiling(mod):
    """The settings the integrators compile under (in :func:`codegen.integrators.entry` and in
    the second process): LLVM's loop vectorizer off (:func:`codegen._jit.no_loop_vectorize`), and
    numba's whole-module pass only for :data:`OPTIMISED_WHOLE`
    (:func:`codegen._jit.light_final_module`; measured: 33 s of CPU for the serial compile
    of everything before, 3-4 s less after)."""
    from ._jit import light_final_module, no_loop_vectorize, vectorized

    light = tuple(k for k, v in vars(mod).items()
                  if hasattr(v, "py_func") and k not in OPTIMISED_WHOLE + VECTORIZED)
    with no_loop_vectorize(), light_final_module(mod.__name__, light), \
            vectorized(mod.__name__, VECTORIZED):
        yield



_ACTIVE: list = []  # the session in progress (one per process)
#: per finished session of this process: function -> "second process", "cached already" or
#: "compiled here: <why>"
HISTORY: list = []


@contextlib.contextmanager
def parallel(entries, mod, path, log=None):
    """While the block compiles the integrator entry points `entries` (by calling them), a
    second process compiles the parts listed in :data:`FIRST` and :data:`AFTER_DRIVE`.

    Nothing happens (the block compiles everything itself) when ``drive`` is cached already
    (or neither ``integrate`` nor ``integrate_batch`` is to be compiled), inside another
    such block, or when :func:`jobs` is 1.

    Parameters
    ----------
    entries : iterable of str
        Entry points the block will compile (or load, when cached).
    mod : module
        The imported integrator module (:func:`codegen.integrators.module`).
    path : pathlib.Path
        Its file in the cache.
    log : callable (str) -> None, optional
        Progress lines.

    Yields
    ------
    Session or None
    """
    plan = None if _ACTIVE else _plan(tuple(entries), mod)
    if plan is not None and jobs() < 2:
        if log is not None:
            log(f"one process ({os.cpu_count()} CPUs, load average {_load():.1f}; "
                "BONDLEG_COMPILE_JOBS=2 uses two)")
        plan = None
    if plan is None:
        yield None
        return
    session = Session(*plan, mod=mod, path=Path(path), log=log)
    _ACTIVE.append(session)
    try:
        try:
            session.start()
        except OSError as err:  # no second process here: this one compiles everything
            session.close(kill=True)
            session._say(f"no second process ({err}); compiling in this one")
            session = None
        yield session
    except BaseException:
        if session is not None:
            session.close(kill=True)  # Ctrl-C: no waiting
        raise
    finally:
        _ACTIVE.clear()
    if session is not None:
        session.close()


def _plan(entries, mod):
    """``(jobs from the start, jobs once drive is compiled)`` for `entries`, or None when the
    second process would have nothing worth its start (about a second)."""
    todo = [e for e in entries if not _cached(getattr(mod, e))]
    if not {"integrate", "integrate_batch"} & set(todo) or _cached(mod.drive):
        return None
    first = [job for job in FIRST if (job in todo or job in ALWAYS)
             and not all(_cached(getattr(mod, n)) for n in FIRST[job])]
    after = [job for job in AFTER_DRIVE if job in todo and "integrate" in todo]
    return first, after


class Session:
    """The second process and the hooks that hand its functions over (see the module text).

    Parameters
    ----------
    first : list of str
        Jobs of :data:`FIRST` the second process starts with.
    after : list of str
        Jobs of :data:`AFTER_DRIVE` it compiles once ``drive`` is compiled here.
    mod, path
        The integrator module and its file (as for :func:`parallel`).
    log : callable (str) -> None, optional
    """

    def __init__(self, first, after, mod, path, log=None):
        self.mod = mod
        self.path = path
        self.first = list(first)
        self.after = list(after)
        self.log = log
        self.proc = None
        self.folder = None
        self.worker_cache = None
        self.results: dict = {}  # job -> message of the second process
        self.ready = threading.Condition()
        self.hooked: list = []
        self.stderr: list = []
        self.handed: dict = {}  # function -> "second process" or why it was compiled here
        self.t0 = time.perf_counter()

    # ------------------------------------------------------------------ start, stop
    def start(self) -> None:
        mod, path = self.mod, self.path
        _remove_stale(path.parent)
        self.folder = path.parent / f"{_PREFIX}{os.getpid()}"
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder.mkdir(mode=0o700)
        env = dict(os.environ)
        env["NUMBA_CACHE_DIR"] = str(self.folder)
        root = str(Path(__file__).resolve().parent.parent)  # this code, whatever the cwd
        env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "codegen.prebuild", mod.__name__, str(path), str(os.getpid()),
             ",".join(self.first)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            cwd=self.folder, env=env, text=True)
        threading.Thread(target=self._read, daemon=True, name="bondleg-prebuild-out").start()
        threading.Thread(target=self._drain, daemon=True, name="bondleg-prebuild-err").start()
        for job in self.first:
            for name in FIRST[job]:
                self._hook(getattr(mod, name), before=job)
        if self.after:
            self._hook(mod.drive, after=tuple(self.after))
        for job in self.after:
            for name in AFTER_DRIVE[job]:
                self._hook(getattr(mod, name), before=job)
        self._say(f"second process (pid {self.proc.pid}) compiles "
                  + ", ".join(self.first + [f"then {j}" for j in self.after]))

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
            self.folder = None
        HISTORY.append(dict(self.handed))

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
            self.log(f"[{time.perf_counter() - self.t0:5.1f} s] {line}")

    def _fail(self, job: str, why: str) -> None:
        with self.ready:
            self.results.setdefault(job, {"name": job, "error": why})
            self.ready.notify_all()

    # ------------------------------------------------------------------ hand-over
    def _hook(self, disp, before=None, after=()) -> None:
        orig = disp.compile  # the bound method of the class

        def compile(sig):
            if before is not None:
                self._take(disp, before)
                misses = _misses(disp)
            out = orig(sig)
            if before is not None and _misses(disp) > misses:  # not the signature it made
                name = disp.py_func.__name__
                self.handed[name] = "compiled here: another signature"
                self._say(f"{name}: the second process compiled another signature; compiled in "
                          "this process instead")
            if after and disp.__dict__.pop("compile", None) is not None:  # once
                self._order(after, disp)
            return out

        disp.__dict__["compile"] = compile
        self.hooked.append(disp)

    def _wait(self, job: str):
        deadline = time.monotonic() + WAIT_S
        with self.ready:
            while job not in self.results and "__end__" not in self.results:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.ready.wait(min(left, 1.0))
            return self.results.get(job)

    def _take(self, disp, job: str) -> None:
        """Move the second process's cache files of ``disp`` (made by `job`) into place, before
        ``disp`` compiles (it then loads them)."""
        disp.__dict__.pop("compile", None)  # once
        name = disp.py_func.__name__
        if _cached(disp):
            self.handed[name] = "cached already"
            return
        t0 = time.perf_counter()
        msg = self._wait(job) or {}
        waited = time.perf_counter() - t0
        files = msg.get("files", {}).get(name)
        if not files:
            why = msg.get("error") or "; ".join(self.stderr[-3:]) or "it ended early"
            self.handed[name] = f"compiled here: {why}"
            self._say(f"{name}: the second process did not compile it ({why}); compiled in "
                      "this process instead")
            return
        index, _ = _cache_files(disp)
        try:
            for f in sorted(files, key=lambda f: f.endswith(".nbi")):  # the index last
                os.replace(f, index.parent / Path(f).name)
        except OSError as err:
            self.handed[name] = f"compiled here: {err}"
            self._say(f"{name}: cannot move its cache files ({err}); compiled in this process "
                      "instead")
            return
        self.handed[name] = "second process"
        if name != job:
            return
        self._say(f"{name}: compiled by the second process in {msg['seconds']:.1f} s"
                  + (f" (waited {waited:.1f} s for it)" if waited >= 0.1 else ""))

    def _order(self, jobs, dep) -> None:
        """``dep`` (drive) is compiled and cached: give the second process its files, then
        ask for `jobs`."""
        deadline = time.monotonic() + 60.0
        with self.ready:
            while (self.worker_cache is None and "__end__" not in self.results
                   and time.monotonic() < deadline):
                self.ready.wait(1.0)
        index, data = _cache_files(dep)
        try:
            if self.worker_cache is None or self.proc.poll() is not None:
                raise OSError("the second process has ended")
            self.worker_cache.mkdir(parents=True, exist_ok=True)
            for f in [*data, index]:  # the index last
                dst = self.worker_cache / f.name
                tmp = dst.with_name(dst.name + ".part")
                try:
                    os.link(f, tmp)
                except OSError:
                    shutil.copy2(f, tmp)
                os.replace(tmp, dst)
            for job in jobs:
                self.proc.stdin.write(json.dumps({"compile": job}) + "\n")
            self.proc.stdin.flush()
        except (OSError, ValueError) as err:
            for job in jobs:
                self._fail(job, str(err))
            return
        self._say(f"{dep.py_func.__name__.lstrip('_')} compiled; {', '.join(jobs)} started in "
                  "the second process")


def _misses(disp) -> int:
    """How often ``disp`` compiled instead of loading from the cache, in this process."""
    try:
        return sum(disp.stats.cache_misses.values())
    except AttributeError:
        return 0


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
