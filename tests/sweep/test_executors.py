"""Executors: the same sweep bit for bit in-process, on local processes and on a Dask cluster;
lost work is retried (a worker killed in the middle of a sweep).

The model: tf_chain() with n = 0, i.e. (m1 + m2) x'' + b x' + k x = F from rest, whose step
response is known in closed form.
"""

import math
import os
import signal

import numpy as np
import pytest

from reduction import run_parameter_sweep, run_sweep
from sweep.errors import SweepError
from sweep.executors import (
    IN_PROCESS_CHUNK,
    DaskExecutor,
    InProcessExecutor,
    ProcessExecutor,
    chunk_ranges,
    chunk_size_for,
    make_executor,
)

T = np.linspace(0.0, 5.0, 101)
X0 = [0.0, 0.0]
ELEMENTS = {"m1": ("m1",), "m2": ("m2",), "m3": ("m3",)}


def _grid(model, n=60):
    ks = np.linspace(1.0, 9.0, n)
    return np.array([model.params(k=k, m1=1.0 + 0.01 * i) for i, k in enumerate(ks)])


def _step_response(t, F, m, k, b):
    """x(t) of m x'' + b x' + k x = F, x(0) = x'(0) = 0 (underdamped)."""
    w = math.sqrt(k / m)
    z = b / (2 * math.sqrt(k * m))
    wd = w * math.sqrt(1 - z * z)
    return F / k * (1 - math.exp(-z * w * t) * (math.cos(wd * t) + z * w / wd * math.sin(wd * t)))


def _same(a, b):
    """Bitwise equality of two metric dicts / results (NaN equal to NaN)."""
    for k in a.metrics:
        va, vb = a.metrics[k], b.metrics[k]
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and np.array_equal(va, vb, equal_nan=True), k
        else:
            assert va == vb, k


def test_chunks_and_the_overhead_rule():
    assert chunk_ranges(10, 4) == [(0, 4), (4, 8), (8, 10)]
    with pytest.raises(SweepError, match="chunk_size"):
        chunk_ranges(10, 0)
    inproc = InProcessExecutor()
    # in-process: one batch per chunk (prange inside it), capped so that a chunk's
    # outputs stay bounded and the progress bar moves
    assert chunk_size_for(3000, inproc, 1e-4) == 3000
    assert chunk_size_for(5000, inproc, 1e-4) == IN_PROCESS_CHUNK == 4096

    class Fake:
        name, n_workers = "dask", 2

    # 10 ms per task, 0.1 ms per run: c >= 19 * 0.01 / 1e-4 = 1900 runs keeps it under 5 %
    assert chunk_size_for(10**6, Fake(), 1e-4) == 1900
    c = 1900
    assert 0.01 / (0.01 + c * 1e-4) < 0.05
    # few runs: at least MIN_CHUNK (100) unless there are fewer runs
    assert chunk_size_for(150, Fake(), 1.0) == 100
    assert chunk_size_for(40, Fake(), 1.0) == 40


def test_parameter_sweep_against_closed_form(chain_model):
    P = _grid(chain_model)
    r = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False, rtol=1e-10,
                            atol=1e-12)
    assert np.all(r.status == 0)
    iq = r.state_names.index("q_spring")
    err = []
    for i, p in enumerate(P):
        d = dict(zip(chain_model.param_names, p))
        m = d["m1"] + d["m2"]
        exact = [_step_response(t, d["F"], m, d["k"], d["b"]) for t in T]
        err.append(abs(r.metrics["final"][i, iq] - exact[-1]))
        # extrema over the output points: the closed form on the same points
        assert abs(r.metrics["max"][i, 0] - max(exact)) < 2e-9  # measured 2.1e-11
        assert abs(r.metrics["min"][i, 0] - min(exact)) < 2e-9
    assert max(err) < 4e-9  # measured 4.0e-11
    # the cost against row 0 is the sum of squared differences on the grid
    d0 = dict(zip(chain_model.param_names, P[0]))
    d5 = dict(zip(chain_model.param_names, P[5]))
    y0 = np.array([_step_response(t, 1.0, d0["m1"] + d0["m2"], d0["k"], d0["b"]) for t in T])
    y5 = np.array([_step_response(t, 1.0, d5["m1"] + d5["m2"], d5["k"], d5["b"]) for t in T])
    assert r.cost[0] == 0.0
    assert abs(r.cost[5] - np.sum((y5 - y0) ** 2)) < 1e-7 * np.sum((y5 - y0) ** 2)


def test_events_and_failures_are_metrics(chain_model):
    P = _grid(chain_model, 8)
    P[3, chain_model.param_index["m1"]] = 0.0
    P[3, chain_model.param_index["m2"]] = 0.0  # M singular: a failure with a reason
    r = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"],
                            events={"reach": {"terminal": True, "direction": 1}})
    assert r.status[3] == -1 and "Singular mass matrix" in r.metrics["messages"][3]
    assert r.metrics["retried"][3] and math.isnan(r.cost[3])
    ok = [i for i in range(8) if i != 3]
    # F/k >= 0.2 for every k <= 5: the spring reaches q = 0.2 and the run stops there
    for i in ok:
        k = P[i, chain_model.param_index["k"]]
        first = r.metrics["event_first"][i, 0]
        if k < 4.0:
            assert r.status[i] == 1 and r.metrics["t_end"][i] == first
            assert abs(r.metrics["final"][i, r.state_names.index("q_spring")] - 0.2) < 1e-8


def test_sweep_identical_in_process_chunked_and_on_processes(chain_model):
    ref = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False)
    chunked = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"],
                        events=False, chunk_size=3)
    with ProcessExecutor(2) as ex:
        procs = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"],
                          events=False, executor=ex, chunk_size=2)
    for other in (chunked, procs):
        assert np.array_equal(ref.costs, other.costs)
        assert np.array_equal(ref.trajectories, other.trajectories, equal_nan=True)
        assert ref.messages == other.messages and ref.methods == other.methods
        assert np.array_equal(ref.status, other.status) and ref.best == other.best


def test_process_worker_killed_mid_sweep_is_retried(chain_model):
    P = _grid(chain_model, 400)
    clean = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False)
    with ProcessExecutor(2) as ex:
        killed = []

        def kill_one(done, total):
            if not killed:
                pid = ex.worker_pids()[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        r = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False,
                                executor=ex, chunk_size=5, progress=kill_one)
        assert killed and ex.restarts >= 1
    _same(clean, r)


@pytest.fixture(scope="module")
def dask_cluster(kernel_cache_dir):
    with DaskExecutor(workers=2) as ex:
        yield ex


def test_dask_local_cluster_identical(chain_model, dask_cluster):
    assert dask_cluster.n_workers == 2
    ref = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False)
    r = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False,
                  executor=dask_cluster, chunk_size=1)
    assert np.array_equal(ref.costs, r.costs) and ref.messages == r.messages
    assert np.array_equal(ref.trajectories, r.trajectories, equal_nan=True)
    P = _grid(chain_model, 300)
    a = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False)
    b = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False,
                            executor=dask_cluster, chunk_size=7)
    _same(a, b)


def test_dask_worker_killed_mid_sweep(chain_model, dask_cluster):
    P = _grid(chain_model, 600)
    clean = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False)
    before = dask_cluster.worker_pids()
    killed = []

    def kill_one(done, total):
        if not killed:
            pid = sorted(before.values())[0]
            os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker; its chunks rerun
            killed.append(pid)

    r = run_parameter_sweep(chain_model, P, X0, T, test=["q_spring"], events=False,
                            executor=dask_cluster, chunk_size=4, progress=kill_one)
    assert killed
    _same(clean, r)
    import time

    for _ in range(100):  # the replacement worker joins
        after = dask_cluster.worker_pids()
        if len(after) == 2:
            break
        time.sleep(0.1)
    assert killed[0] not in after.values()


def test_make_executor_choices():
    assert make_executor().name == "in-process"
    with pytest.raises(SweepError, match="not both"):
        make_executor(2, "tcp://127.0.0.1:1")
    with pytest.raises(SweepError, match="at least 1"):
        make_executor(0)
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1)
    with make_executor(1, backend="processes") as ex:
        assert ex.name == "processes" and ex.n_workers == 1
