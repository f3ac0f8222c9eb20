"""``python -m benchmarks.bench_executors``: sweep throughput per executor, Dask's per-task overhead.

In one process, side by side (timings on a shared machine are noisy; the ratios
between rows measured in the same run are what to read):

* **throughput** (simulations per second) of one general parameter sweep of the
  Linkage Leg's stance (``reduction.run_parameter_sweep``: N runs with the ground
  stiffness and damping varied, to lift-off, rtol 1e-8) in-process (batched,
  numba threads), on 2 local worker processes (concurrent.futures) and on a Dask
  LocalCluster of 2 workers (1 numba thread each), warm (workers started and
  their kernels loaded before timing; the fastest of 3 rounds);
* **per-task overhead**: M tasks that do nothing, mapped on each executor:
  ``t_task = wall * workers / M``;
* **chunk size** keeping the overhead under 5 %: ``c >= 19 t_task / t_run``
  with ``t_run = workers / throughput`` (seconds per run on one worker);
* **projection**: the wall time of a robustness study of 10^6 simulations on 64
  cores, ``10^6 t_core / 64 (1 + overhead) + start-up``, with ``t_core`` the time
  per simulation per core of that study's own workload (a few parameter sets
  timed here), the arithmetic printed and stored.

Writes ``--out`` (default ``results/bench_executors.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np


def _noop(shared, chunk):
    return chunk


def _sweep_inputs(n: int, seed: int = 0):
    from bondleg import leg
    from bondleg.runtime import load_model

    model = load_model("linkage-leg")
    cm = leg.compiled_leg()
    base = model.prepare("stance", "case3", rtol=1e-8, atol=1e-10)
    rng = np.random.default_rng(seed)
    P = np.repeat(base["p"][None, :], n, axis=0)
    P[:, cm.param_index["k_ground"]] *= rng.uniform(0.7, 1.3, n)
    P[:, cm.param_index["c_ground"]] *= rng.uniform(0.7, 1.3, n)
    return cm, P, base


def _sweep(cm, P, base, executor=None, chunk_size=None):
    from reduction import run_parameter_sweep

    t0 = time.perf_counter()
    r = run_parameter_sweep(cm, P, base["x0"], base["t_eval"], test=["thigh_theta", "q_knee"],
                            events=base["events"], rtol=1e-8, atol=1e-10, executor=executor,
                            chunk_size=chunk_size)
    return r, time.perf_counter() - t0


def _best(fn, rounds: int):
    """The fastest of `rounds` runs (the least disturbed by other jobs on the machine)."""
    best = None
    for _ in range(max(rounds, 1)):
        r, t = fn()
        if best is None or t < best[1]:
            best = (r, t)
    return best


def _overhead(executor, m: int) -> float:
    chunks = list(range(m))
    executor.map(_noop, None, chunks[: max(4, m // 10)])  # warm
    t0 = time.perf_counter()
    executor.map(_noop, None, chunks)
    return (time.perf_counter() - t0) * executor.n_workers / m


def main(argv=None) -> int:
    from reduction.executors import DaskExecutor, InProcessExecutor, ProcessExecutor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/bench_executors.json")
    ap.add_argument("--runs", type=int, default=2048, help="runs per sweep (default 2048)")
    ap.add_argument("--tasks", type=int, default=400, help="no-op tasks for the overhead")
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds, the fastest kept")
    ap.add_argument("--sets", type=int, default=4, help="robustness sets timed for the projection")
    args = ap.parse_args(argv)
    cm, P, base = _sweep_inputs(args.runs)
    rows = {}
    # in-process (warm: the kernels loaded, then timed)
    ex = InProcessExecutor()
    _sweep(cm, P, base)  # warm: every kernel (both methods) loaded
    ref, t = _best(lambda: _sweep(cm, P, base), args.rounds)
    rows["in-process"] = {"wall_s": t, "sims_per_s": ref.n_simulations / t, "workers": 1,
                          "chunk": args.runs, "task_overhead_s": _overhead(ex, args.tasks)}
    results = {}
    for name, make in (("2 processes", lambda: ProcessExecutor(2)),
                       ("dask LocalCluster, 2 workers", lambda: DaskExecutor(workers=2))):
        with make() as ex:
            _sweep(cm, P, base, ex, chunk_size=256)  # start and warm the workers
            t_task = _overhead(ex, args.tasks)
            r, t = _best(lambda ex=ex: _sweep(cm, P, base, ex, chunk_size=256), args.rounds)
            results[name] = r
            rows[name] = {"wall_s": t, "sims_per_s": r.n_simulations / t, "workers": 2,
                          "chunk": 256, "task_overhead_s": t_task}
    identical = all(np.array_equal(ref.metrics[k], r.metrics[k], equal_nan=True)
                    for r in results.values() for k in ref.metrics if isinstance(ref.metrics[k],
                                                                                   np.ndarray))
    dask = rows["dask LocalCluster, 2 workers"]
    t_run = dask["workers"] / dask["sims_per_s"]  # seconds per run on one worker
    c5 = math.ceil(19 * dask["task_overhead_s"] / t_run)
    for row in rows.values():
        row["t_run_s"] = row["workers"] / row["sims_per_s"]
        row["chunk_for_5pct"] = (math.ceil(19 * row["task_overhead_s"] / row["t_run_s"])
                                 if row["task_overhead_s"] > 0 else None)
    # projection: 10^6 simulations of the robustness study (step 1 on parameter sets) on 64
    # cores, from the time per simulation of that very workload here (in-process, 2 threads)
    from bondleg.robustness import CLUSTER_N, RobustnessConfig, draw, evaluate_set, load_ranges

    rng = load_ranges()
    X = draw(rng, args.sets, seed=1)
    evaluate_set(rng, X[0], RobustnessConfig())  # warm
    t0 = time.perf_counter()
    n_rob = sum(evaluate_set(rng, x, RobustnessConfig())["n_simulations"] for x in X)
    t_rob = time.perf_counter() - t0
    t_core = t_rob * 2 / n_rob  # s per simulation per core (2 threads in-process)
    n_sims, cores, start = 1_000_000, 64, 60.0
    over = dask["task_overhead_s"] / (dask["task_overhead_s"] + 762 * t_core)  # a set per task
    proj = n_sims * t_core / cores * (1 + over) + start
    arithmetic = (f"{args.sets} parameter sets here: {n_rob} simulations (with the stiff retries "
                  f"and the reference runs) in {t_rob:.2f} s on 2 cores = {t_core * 1e3:.3g} ms "
                  f"per simulation per core; 10^6 x {t_core * 1e3:.3g} ms / 64 cores x (1 + "
                  f"{100 * over:.2g} % Dask per-task overhead, one 762-run set per task) + "
                  f"{start:.0f} s start-up (workers; kernels compiled once per machine) = "
                  f"{proj:.0f} s = {proj / 60:.1f} min. The documented cluster study, "
                  f"{CLUSTER_N} sets = {CLUSTER_N * 762:,} simulations, scales to "
                  f"{(CLUSTER_N * 762 * t_core / cores * (1 + over) + start) / 60:.1f} min")
    out = {"machine": {"python": platform.python_version(), "cores": __import__("os").cpu_count(),
                       "note": "shared 2-core machine; timings noisy, compare rows of one run"},
           "workload": f"Linkage Leg stance to lift-off, {args.runs} runs, k_ground and c_ground "
                       "+-30 %, rtol 1e-8",
           "executors": rows, "identical_results": bool(identical),
           "chunk_for_5pct_dask": c5, "projection_1e6_on_64_cores_s": proj,
           "projection_arithmetic": arithmetic}
    p = Path(args.out)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{'executor':<32}{'sims/s':>10}{'wall s':>9}{'task ms':>9}{'t_run ms':>10}"
          f"{'chunk 5%':>10}")
    for name, row in rows.items():
        c = "-" if row["chunk_for_5pct"] is None else str(row["chunk_for_5pct"])
        print(f"{name:<32}{row['sims_per_s']:>10.0f}{row['wall_s']:>9.2f}"
              f"{1e3 * row['task_overhead_s']:>9.2f}{1e3 * row['t_run_s']:>10.3f}{c:>10}")
    print(f"results identical on every executor: {identical}")
    print(f"projection: {arithmetic}")
    print(f"-> {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
