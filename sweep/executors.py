"""Where a sweep's runs are computed: in this process, in local worker processes, on Dask.

A sweep is cut into chunks of runs; an executor maps one function over the chunks::

    results = executor.map(fn, shared, chunks)      # results[i] = fn(shared, chunks[i])

``fn`` must be a module-level function (workers import it by name), ``shared``
is what every chunk needs (a compiled model, the time grid, tolerances, ...)
and is sent to each worker once, not once per chunk. A
:class:`codegen.CompiledModel` pickles as its generated source: a worker
writes that source into its own kernel cache and imports it (numba loads its
machine code from the cache beside it), so nothing is derived or generated
per chunk, and a worker compiles a model at most once per machine.

Executors
---------
:class:`InProcessExecutor` (the default)
    Every chunk in this process, one after another; inside a chunk the runs go
    through ``simulate_batch`` (numba ``prange`` threads).
:class:`ProcessExecutor`
    ``N`` local worker processes (``concurrent.futures``, ``spawn``), each with
    ``threads`` numba threads (default 1). A worker that dies takes its pool
    with it: the pool is started again and the unfinished chunks resubmitted
    (at most ``max_restarts`` times).
:class:`DaskExecutor`
    A ``dask.distributed`` cluster: a scheduler address, or a ``LocalCluster``
    of ``N`` worker processes. The scheduler reschedules the chunks of a worker
    that dies (``distributed.scheduler.allowed-failures`` times per chunk).

Bit-for-bit results
-------------------
Each run is integrated on its own (``simulate_batch`` runs the rows
independently, with the same compiled code), so a run's result does not depend
on the executor, the worker count, the chunking or the order of completion.
Results come back in chunk order whatever the order they finished in.

Chunk size and per-task overhead
--------------------------------
A chunk of ``c`` runs of ``t_run`` seconds each, with a per-task overhead
``t_task`` (scheduling, sending the chunk and its results), spends the fraction
``t_task / (t_task + c t_run)`` on overhead. It stays below ``f`` when::

    c >= t_task (1 - f) / (f t_run)          (f = 0.05: c >= 19 t_task / t_run)

:func:`chunk_size_for` applies this rule with the overheads measured by
``benchmarks/bench_executors.py`` (:data:`TASK_OVERHEAD_S`), with at least
:data:`MIN_CHUNK` runs per chunk and, when there are enough runs, about
:data:`CHUNKS_PER_WORKER` chunks per worker so that the workers stay busy to
the end.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import importlib.util
import json
import logging
import math
import os
import pickle
import re
import shutil
import tempfile
import threading
import warnings
from typing import Callable, Sequence

from bondgraph.files import atomic_write, read_input

from .errors import SweepError

__all__ = [
    "Executor",
    "InProcessExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "make_executor",
    "chunk_ranges",
    "chunk_size_for",
    "dask_available",
    "max_local_workers",
    "check_scheduler",
    "MIN_CHUNK",
    "IN_PROCESS_CHUNK",
    "CHUNKS_PER_WORKER",
    "TASK_OVERHEAD_S",
]

#: fewest runs per chunk when the runs go to other processes
MIN_CHUNK = 100
#: runs per chunk in this process: the progress (and a resumable sweep's parts) advance by
#: this many runs; inside a chunk, batches run on the CPUs' threads
IN_PROCESS_CHUNK = 4096
#: chunks per worker aimed at, so that the last chunks do not leave workers idle
CHUNKS_PER_WORKER = 4
#: per-task overhead (s) of each executor, measured by benchmarks/bench_executors.py on
#: a shared 2-core machine (noisy): processes 0.2-0.5 ms, a Dask LocalCluster 9.4-9.8 ms
TASK_OVERHEAD_S = {"in-process": 0.0, "processes": 0.001, "dask": 0.010}


def max_local_workers() -> int:
    """The most local worker processes a sweep may start: 4 per CPU."""
    return 4 * max(os.cpu_count() or 1, 1)


def check_scheduler(address: str) -> str:
    """`address` if it can name a Dask scheduler, else a SweepError saying what would.

    A scheduler is ``tcp://``, ``tls://``, ``ucx://``, ``ws://``/``wss://`` or ``inproc://``
    and a host (and port), or a scheduler file: a regular JSON file (at most 16 MiB) with an
    ``address``. Anything else (``/etc/passwd``) is refused at once, before a connection is
    tried.
    """

    text = str(address).strip()
    if re.fullmatch(r"(tcp|tls|ucx|ws|wss|inproc)://[^\s/]+(/[^\s]*)?", text):
        return text
    if text.endswith(".json"):
        raw = read_input(text, "scheduler file `--scheduler`")
        try:
            info = json.loads(raw)
        except ValueError:
            info = None
        if not isinstance(info, dict) or not isinstance(info.get("address"), str):
            raise SweepError(f"`--scheduler {text}`: not a Dask scheduler file (a JSON "
                                 "object with an \"address\", written by `dask scheduler "
                                 "--scheduler-file`)")
        return text
    raise SweepError(f"`--scheduler {text}`: not a Dask scheduler address; give "
                         "tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786) or a scheduler file "
                         "ending in .json")


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported (``pip install 'bondleg[dask]'``)."""
    return importlib.util.find_spec("distributed") is not None


def chunk_ranges(n: int, chunk_size: int) -> list:
    """``[(start, stop), ...]`` covering ``range(n)`` in chunks of `chunk_size` (the last shorter)."""
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise SweepError(f"`chunk_size` must be at least 1, got {chunk_size}")
    return [(a, min(a + chunk_size, n)) for a in range(0, n, chunk_size)]


def chunk_size_for(n_runs: int, executor, t_run: float | None = None, *,
                   overhead: float = 0.05) -> int:
    """The chunk size that keeps the per-task overhead of `executor` under `overhead`.

    Parameters
    ----------
    n_runs : int
    executor : Executor
    t_run : float, optional
        Seconds per run (e.g. measured on the baseline run); None: 1 ms.
    overhead : float
        The largest fraction of time allowed for per-task overhead.

    Returns
    -------
    int
        In-process: :data:`IN_PROCESS_CHUNK` runs per chunk at most (the batches
        inside a chunk run on the CPUs' threads). Otherwise ``max(MIN_CHUNK, 19 t_task / t_run)`` (for the
        default 5 %), lowered to ``n_runs / (CHUNKS_PER_WORKER workers)`` when
        that is larger than the floor, so that every worker gets several chunks.
    """
    n_runs = max(int(n_runs), 1)
    if executor.n_workers <= 1 and executor.name == "in-process":
        return min(n_runs, IN_PROCESS_CHUNK)
    t_task = TASK_OVERHEAD_S.get(executor.name, 0.01)
    t_run = 1e-3 if not t_run or not math.isfinite(t_run) or t_run <= 0 else float(t_run)
    need = math.ceil(t_task * (1 - overhead) / (overhead * t_run))
    size = max(MIN_CHUNK, need)
    balanced = math.ceil(n_runs / (CHUNKS_PER_WORKER * max(executor.n_workers, 1)))
    return max(1, min(size, max(balanced, MIN_CHUNK), n_runs))


class Executor:
    """Maps a function over chunks of runs (see the module docstring).

    Attributes
    ----------
    name : str
        ``"in-process"``, ``"processes"`` or ``"dask"``.
    n_workers : int
    """

    name = "executor"
    n_workers = 1

    def map(self, fn: Callable, shared, chunks: Sequence, *, sizes: Sequence | None = None,
            progress: Callable[[int, int], None] | None = None,
            on_result: Callable[[int, object], None] | None = None) -> list:
        """``[fn(shared, c) for c in chunks]``, computed where this executor computes.

        Parameters
        ----------
        fn : callable (shared, chunk) -> result
            A module-level function (workers import it by name).
        shared : object
            Sent once per worker.
        chunks : sequence
        sizes : sequence of int, optional
            Runs per chunk, for `progress` (default 1 each).
        progress : callable (done, total), optional
            Called as chunks finish (in runs when `sizes` is given).
        on_result : callable (index, result), optional
            Called in this process for every chunk as it finishes (in any order),
            e.g. to store it for a resumable sweep.

        Returns
        -------
        list
            The results in chunk order.
        """
        raise NotImplementedError

    def describe(self) -> str:
        return f"{self.name} ({self.n_workers} worker{'s' if self.n_workers != 1 else ''})"

    def close(self) -> None:
        """Release workers and clusters this executor started."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class _Tracker:
    def __init__(self, chunks, sizes, progress, on_result):
        self.sizes = list(sizes) if sizes is not None else [1] * len(chunks)
        if len(self.sizes) != len(chunks):
            raise SweepError(f"`sizes` has {len(self.sizes)} entries for {len(chunks)} chunks")
        self.total = int(sum(self.sizes))
        self.done = 0
        self.progress = progress
        self.on_result = on_result
        self.results = [None] * len(chunks)
        self.finished = [False] * len(chunks)

    def finish(self, i, result):
        if self.finished[i]:
            return
        self.results[i] = result
        self.finished[i] = True
        self.done += self.sizes[i]
        if self.on_result is not None:
            self.on_result(i, result)
        if self.progress is not None:
            self.progress(self.done, self.total)


class InProcessExecutor(Executor):
    """Every chunk in this process (numba ``prange`` threads inside each batch)."""

    name = "in-process"
    n_workers = 1

    def map(self, fn, shared, chunks, *, sizes=None, progress=None, on_result=None):
        tr = _Tracker(chunks, sizes, progress, on_result)
        for i, c in enumerate(chunks):
            tr.finish(i, fn(shared, c))
        return tr.results


# ------------------------------------------------------------------------------ local processes
_WORKER_SHARED: dict = {}  # in a worker process: token -> the loaded shared object


def _init_process(threads: int) -> None:
    # runs in the worker before anything imports numba: its thread pool size is read at import
    os.environ["NUMBA_NUM_THREADS"] = str(max(int(threads), 1))


def _load_shared(token: str, path: str):
    hit = _WORKER_SHARED.get(token)
    if hit is None:
        with open(path, "rb") as fh:
            hit = pickle.load(fh)
        if len(_WORKER_SHARED) >= 4:
            _WORKER_SHARED.clear()
        _WORKER_SHARED[token] = hit
    return hit


def _process_task(fn, token: str, path: str, chunk):
    return fn(_load_shared(token, path), chunk)


class ProcessExecutor(Executor):
    """`workers` local processes (``concurrent.futures``, spawned), restarted if one dies.

    Parameters
    ----------
    workers : int
    threads : int
        numba threads per worker process (default 1: one core each).
    max_restarts : int
        How often the pool may be started again after a worker died.
    """

    name = "processes"

    def __init__(self, workers: int, *, threads: int = 1, max_restarts: int = 3):
        workers = int(workers)
        if workers < 1:
            raise SweepError(f"`workers` must be at least 1, got {workers}")
        self.n_workers = workers
        self.threads = max(int(threads), 1)
        self.max_restarts = int(max_restarts)
        self.restarts = 0
        self._pool = None
        self._tmp = tempfile.mkdtemp(prefix="bondleg_shared_")

    def _start(self):
        import multiprocessing as mp

        self._pool = cf.ProcessPoolExecutor(
            max_workers=self.n_workers, mp_context=mp.get_context("spawn"),
            initializer=_init_process, initargs=(self.threads,))
        return self._pool

    def worker_pids(self) -> list:
        """Process ids of the pool's workers (empty before the first map)."""
        if self._pool is None:
            return []
        return sorted(p.pid for p in getattr(self._pool, "_processes", {}).values())

    def map(self, fn, shared, chunks, *, sizes=None, progress=None, on_result=None):
        tr = _Tracker(chunks, sizes, progress, on_result)
        blob = pickle.dumps(shared, protocol=pickle.HIGHEST_PROTOCOL)
        token = hashlib.sha256(blob).hexdigest()
        path = os.path.join(self._tmp, f"shared_{token[:32]}.pkl")
        if not os.path.exists(path):
            atomic_write(path, blob, perm=0o600)
        while True:
            todo = [i for i in range(len(chunks)) if not tr.finished[i]]
            if not todo:
                return tr.results
            pool = self._pool or self._start()
            futs = {pool.submit(_process_task, fn, token, path, chunks[i]): i for i in todo}
            try:
                for f in cf.as_completed(futs):
                    tr.finish(futs[f], f.result())
            except cf.process.BrokenProcessPool as err:
                self._pool = None
                pool.shutdown(wait=False, cancel_futures=True)
                self.restarts += 1
                if self.restarts > self.max_restarts:
                    raise SweepError(
                        f"worker processes died {self.restarts} times ({err}); the last "
                        f"{len(chunks) - sum(tr.finished)} chunks were not computed. A worker "
                        "killed by the system is often out of memory: use smaller chunks "
                        "(`chunk_size`) or fewer workers") from err
                continue
            except BaseException:
                for f in futs:
                    f.cancel()
                raise

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        shutil.rmtree(self._tmp, ignore_errors=True)


# ------------------------------------------------------------------------------ Dask
def _dask_unpickle(blob: bytes):
    return pickle.loads(blob)


def _dask_task(fn, shared, chunk):
    return fn(shared, chunk)


class DaskExecutor(Executor):
    """A ``dask.distributed`` cluster: `address`, or a LocalCluster of `workers` processes.

    Parameters
    ----------
    address : str, optional
        The scheduler (``tcp://host:8786``, or a scheduler file path ending in
        ``.json``). None: start a ``LocalCluster``.
    workers : int
        Worker processes of the LocalCluster.
    threads : int
        numba threads per LocalCluster worker (default 1); remote workers keep
        their own ``NUMBA_NUM_THREADS``.
    timeout : float
        Seconds to wait for the scheduler.
    """

    name = "dask"

    def __init__(self, address: str | None = None, *, workers: int = 2, threads: int = 1,
                 timeout: float = 6.0):
        if not dask_available():
            raise SweepError(
                "the Dask executor needs dask.distributed: pip install 'bondleg[dask]' "
                "(or use local worker processes without Dask)")
        from distributed import Client, LocalCluster

        self.address = address
        self._cluster = None
        if address is None:
            workers = int(workers)
            if workers < 1:
                raise SweepError(f"`workers` must be at least 1, got {workers}")
            with warnings.catch_warnings():
                # the scheduler's HTTP server moves to a free port when 8787 is taken
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                self._cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR,
                    env={"NUMBA_NUM_THREADS": str(max(int(threads), 1))})
            self.client = Client(self._cluster, set_as_default=False)
        else:
            address = check_scheduler(address)
            logging.getLogger("distributed").setLevel(logging.CRITICAL)  # one line, ours
            try:
                if str(address).endswith(".json"):
                    self.client = Client(scheduler_file=address, timeout=timeout,
                                         set_as_default=False)
                else:
                    self.client = Client(address, timeout=timeout, set_as_default=False)
            except Exception as err:  # noqa: BLE001 - OSError, TimeoutError, CommClosedError...
                raise SweepError(
                    f"cannot reach the Dask scheduler at `{address}` within {timeout:g} s "
                    f"({type(err).__name__}: {' '.join(str(err).split())[:200]}); start one "
                    f"with `dask scheduler` and workers with `dask worker {address} "
                    "--nthreads 1`, or drop `--scheduler`") from None
        self._lock = threading.Lock()

    @property
    def n_workers(self) -> int:
        return max(len(self.client.scheduler_info(n_workers=-1).get("workers", {})), 1)

    def worker_pids(self) -> dict:
        """Worker address -> process id."""
        return self.client.run(os.getpid)

    def map(self, fn, shared, chunks, *, sizes=None, progress=None, on_result=None):
        from distributed import as_completed
        from distributed.client import FutureCancelledError  # noqa: F401 - documented type

        tr = _Tracker(chunks, sizes, progress, on_result)
        if not chunks:
            return tr.results
        blob = pickle.dumps(shared, protocol=pickle.HIGHEST_PROTOCOL)
        token = hashlib.sha256(blob).hexdigest()[:24]
        # the shared object is a task's result: a worker that loses it recomputes it from the
        # task itself (a scattered value would be gone with the worker)
        shared_f = self.client.submit(_dask_unpickle, blob, key=f"bondleg-shared-{token}",
                                      pure=False)
        futs = [self.client.submit(_dask_task, fn, shared_f, c, key=f"bondleg-chunk-{token}-{i}",
                                   pure=False)
                for i, c in enumerate(chunks)]
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for f in as_completed(futs, loop=self.client.loop):
                try:
                    res = f.result()
                except Exception as err:
                    name = type(err).__name__
                    if name == "KilledWorker":
                        raise SweepError(
                            f"chunk {index[f.key]} of {len(chunks)} killed its worker again and "
                            f"again ({err}); a worker that dies is often out of memory: use "
                            "smaller chunks or give the workers more memory") from err
                    raise
                tr.finish(index[f.key], res)
                f.release()
        finally:
            for f in futs:
                if not f.done():
                    f.cancel()
            shared_f.release()
        return tr.results

    def describe(self) -> str:
        where = "LocalCluster" if self._cluster is not None else f"scheduler {self.address}"
        return f"dask ({where}, {self.n_workers} workers)"

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None


def make_executor(workers: int | None = None, scheduler: str | None = None, *,
                  backend: str = "auto", threads: int | None = None) -> Executor:
    """The executor the command line asks for.

    Parameters
    ----------
    workers : int, optional
        Local worker processes; None (or with neither argument): in-process.
    scheduler : str, optional
        A Dask scheduler address: the runs go to that cluster.
    backend : {"auto", "dask", "processes"}
        How `workers` local processes are run: a Dask LocalCluster (``"auto"``
        when dask.distributed is installed) or ``concurrent.futures``.
    threads : int, optional
        numba threads per worker process (default 1).
    """
    if backend not in ("auto", "dask", "processes"):
        raise SweepError(f"`backend` must be 'auto', 'dask' or 'processes', got {backend!r}")
    if scheduler is not None:
        if workers is not None:
            raise SweepError("give `--workers` (local processes) or `--scheduler` (a Dask "
                                 "cluster), not both: a cluster's size is set where it is started")
        return DaskExecutor(scheduler)
    if workers is None:
        return InProcessExecutor()
    workers = int(workers)
    if workers < 1:
        raise SweepError(f"`--workers {workers}`: must be at least 1")
    if workers > max_local_workers():
        raise SweepError(f"`--workers {workers}`: at most {max_local_workers()} local worker "
                             f"processes (4 per CPU); for more, give a Dask `--scheduler`")
    t = 1 if threads is None else int(threads)
    if backend == "dask" or (backend == "auto" and dask_available()):
        return DaskExecutor(workers=workers, threads=t)
    return ProcessExecutor(workers, threads=t)
