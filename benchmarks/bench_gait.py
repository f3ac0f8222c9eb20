"""``python -m benchmarks.bench_gait``: the gait analysis of a compiled hybrid model, end to end.

The shipped spring-mass runner ``slip-runner`` (k = 20 kN/m), measured in one process against baselines in the same process (medians of
interleaved rounds; wall and CPU time, since the shared machine's load inflates wall time):

- **one SLIP stride** (apex to apex, rtol 1e-8 as in bench_hybrid; target < 20 us): per run in
  a batch of 4096 (``CompiledHybrid.strides``: CPU time per run, and wall time on the batch
  threads) and a prepared single call (``prepare_run``/``run_into``), each judged against the
  target; the gait analysis's own single-row call (:class:`bondleg.gait.HybridStride` on
  ``prepare_strides``), and the stride's work (right-hand sides, steps, rejected steps);
  baseline: the scipy runner (tests/reference/slip_runner.py) at the same tolerance.
- **a fixed point with its multipliers** (alpha = 68 deg, the gait's default tolerances
  1e-10 / 1e-12; target < 5 ms): :func:`bondleg.gait.analyse`, and the same with the
  multipliers from the compiled stride Jacobian (``multipliers="variational"``); baselines:
  its strides called directly with the same batch sizes, and the same Newton on the scipy
  runner's strides; the multipliers' distance from the scipy reference's.
- **a 60 x 60 stability map over (k, alpha)** (k 10-35 kN/m, alpha 60-76 deg; target < 60 s on
  2 cores): in this process (the strides on the batch threads) and on 2 worker processes.

Writes ``--out`` (default ``results/bench_gait.json``); ``--update-committed`` also rewrites
benchmarks/gait_results.json, which the README's table quotes (``python -m benchmarks.readme``).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

DEG = math.pi / 180.0


def _median(fn, repeat, rounds):
    wall, cpu = [], []
    for _ in range(rounds):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(repeat):
            fn()
        wall.append((time.perf_counter() - t0) / repeat)
        cpu.append((time.process_time() - c0) / repeat)
    return float(np.median(wall)), float(np.median(cpu))


def _model():
    from bondleg.runtime import load_model

    return load_model("slip-runner"), "slip-runner"


def bench_stride(model, rounds):
    from bondleg.gait import HybridStride
    from tests.reference import slip_runner as ref

    hy = model.hybrid(model.spec.phase(None).name)
    cm = model.compiled()
    p = cm.params(alpha=1.19, k=20000.0)
    x0 = np.zeros(cm.n_states)
    x0[cm.state_index["body_y"]], x0[cm.state_index["body_vx"]] = 1.0, 5.0
    rtol, atol = 1e-8, 1e-10
    prep = hy.prepare_run([0.0, 10.0], p, strides=1, dense=False, rtol=rtol, atol=atol)
    prep.x0[:] = x0
    assert prep.run_into() == 2
    one = HybridStride(hy, "apex", rtol=rtol, atol=atol)
    X1, P1 = x0[None, :].copy(), p[None, :].copy()
    assert one(X1, P1)[2][0] == 0
    B = 4096
    X = np.tile(x0, (B, 1))
    X[:, cm.state_index["body_y"]] += np.linspace(0.0, 0.02, B)
    hy.strides(X, p, n=1, rtol=rtol, atol=atol)
    pr = ref.params(20000.0, 1.19)
    rows = {k: [] for k in ("batch_wall", "batch_cpu", "prepared", "hybrid_stride", "scipy")}
    for _ in range(rounds):
        w, c = _median(lambda: hy.strides(X, p, n=1, rtol=rtol, atol=atol), 1, 1)
        rows["batch_wall"].append(w / B)
        rows["batch_cpu"].append(c / B)
        rows["prepared"].append(_median(prep.run_into, 300, 1)[1])
        rows["hybrid_stride"].append(_median(lambda: one(X1, P1), 300, 1)[1])
        rows["scipy"].append(_median(lambda: ref.stride((0.0, 1.0, 5.0, 0.0), pr, rtol=rtol,
                                                        atol=atol), 3, 1)[1])
    us = {k: 1e6 * float(np.median(v)) for k, v in rows.items()}
    info = prep.info
    from codegen import _abi

    work = {"rhs": int(info[_abi.I_NRHS]), "steps": int(info[_abi.I_NSTEPS]),
            "rejected": int(info[_abi.I_NREJECT]), "transitions": int(info[_abi.I_NTRANS])}
    return {"us": us, "batch": B,
            "threads": int(os.environ.get("BONDLEG_THREADS", 0)) or os.cpu_count(),
            "work": work, "speedup_vs_scipy": us["scipy"] / us["batch_cpu"], "target_us": 20.0,
            "met": us["batch_cpu"] < 20.0, "met_single": us["prepared"] < 20.0}


class _Counting:
    """A stride that records its batch sizes (to replay them as the baseline)."""

    def __init__(self, stride):
        self.stride, self.sizes = stride, []

    def __call__(self, X, P):
        self.sizes.append(X.shape[0])
        return self.stride(X, P)


def bench_fixed_point(model, rounds):
    from dataclasses import replace

    from bondleg.gait import analyse, setup_gait
    from gaits import find_fixed_point
    from tests.reference import slip_runner as ref

    setup = setup_gait(model, hold=[("energy", None)], overrides={"alpha": 68 * DEG})
    fp = analyse(setup).points[0]
    assert fp.ok
    counting = _Counting(setup.stride)
    rmap = replace_stride(setup.rmap, counting)
    find_fixed_point(rmap)
    sizes = list(counting.sizes)
    x = setup.rmap.x_ref
    p = setup.rmap.params
    Xs = {n: np.tile(x, (n, 1)) for n in set(sizes)}
    Ps = {n: np.tile(p, (n, 1)) for n in set(sizes)}

    def strides_only():
        for n in sizes:
            setup.stride(Xs[n], Ps[n])

    # the same Newton on the scipy runner's strides (its parameter row in its own order)
    names = setup.rmap.param_names
    ref_p = ref.params(20000.0, 68 * DEG)

    # ... and its states in its own order (the model's order may differ)
    order = [setup.rmap.state_names.index(nm) for nm in ref.STATE_NAMES]
    back = np.argsort(order)

    def ref_stride(X, P):
        xn, per, st = ref.stride_batch(X[:, order], np.repeat(ref_p[None, :], X.shape[0], axis=0),
                                       rtol=1e-10, atol=1e-12)
        return xn[:, back], per, st

    ref_map = replace(setup.rmap, stride=ref_stride, messages=ref.MESSAGES)
    rfp = find_fixed_point(ref_map)  # the baseline finds the same gait (else it times nothing)
    assert rfp.ok and abs(rfp.value("body_y") - fp.value("body_y")) < 1e-8, rfp
    var_setup = setup_gait(model, hold=[("energy", None)], overrides={"alpha": 68 * DEG},
                           multipliers="variational")
    vfp = analyse(var_setup).points[0]
    assert vfp.ok and vfp.value("body_y") == fp.value("body_y"), vfp
    want = ref.fixed_points(ref_p)[0]  # the reference's brentq fixed point and its multiplier
    rows = {k: [] for k in ("wall", "cpu", "strides_cpu", "variational_cpu", "scipy_cpu")}
    for _ in range(rounds):
        w, c = _median(lambda: analyse(setup), 20, 1)
        rows["wall"].append(w)
        rows["cpu"].append(c)
        rows["strides_cpu"].append(_median(strides_only, 20, 1)[1])
        rows["variational_cpu"].append(_median(lambda: analyse(var_setup), 10, 1)[1])
        rows["scipy_cpu"].append(_median(lambda: find_fixed_point(ref_map), 1, 1)[1])
    ms = {k: 1e3 * float(np.median(v)) for k, v in rows.items()}
    return {"ms": ms, "strides": int(fp.strides), "calls": len(sizes),
            "iterations": int(fp.iterations), "y": float(fp.value("body_y")),
            "multiplier": float(fp.multipliers[0].real),
            "multiplier_variational": float(vfp.multipliers[0].real),
            "multiplier_reference": float(want.multiplier),
            "multiplier_error": abs(float(fp.multipliers[0].real) - want.multiplier),
            "multiplier_error_variational": abs(float(vfp.multipliers[0].real)
                                                - want.multiplier),
            "params": list(names),
            "speedup_vs_scipy": ms["scipy_cpu"] / ms["cpu"], "target_ms": 5.0,
            "met": ms["cpu"] < 5.0}


def replace_stride(rmap, stride):
    from dataclasses import replace

    return replace(rmap, stride=stride)


def bench_map(model, n, workers):
    from bondleg.gait import analyse, setup_gait

    setup = setup_gait(model, hold=[("energy", None)])
    vary = [("k", np.linspace(10000.0, 35000.0, n)), ("alpha", np.linspace(60, 76, n) * DEG)]
    out = {}
    for label, w in (("in_process", None), (f"workers_{workers}", workers)):
        t0, c0 = time.perf_counter(), time.process_time()
        res = analyse(setup, vary, workers=w)
        out[label] = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                      "converged": res.n_converged, "stable": res.n_stable,
                      "passes": int(res.result.passes), "strides": int(res.result.strides)}
    best = min(v["wall_s"] for v in out.values())
    return {"n": n, "cells": n * n, **out, "target_s": 60.0, "met": best < 60.0}


def bench(rounds: int = 5, n_map: int = 60, workers: int = 2) -> dict:
    model, source = _model()
    import numba
    import scipy

    return {
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "scipy": scipy.__version__,
                    "numba": numba.__version__, "load": list(os.getloadavg())},
        "date": time.strftime("%Y-%m-%d"),
        "model": source,
        "stride": bench_stride(model, rounds),
        "fixed_point": bench_fixed_point(model, rounds),
        "map": bench_map(model, n_map, workers),
    }


def format_table(r: dict) -> str:
    s, f, m = r["stride"]["us"], r["fixed_point"]["ms"], r["map"]
    w = [k for k in m if k.startswith("workers_")][0]
    return "\n".join([
        f"one SLIP stride (apex to apex, rtol 1e-8), CPU time, load {r['machine']['load'][0]:.1f}:",
        f"  per run in a batch of {r['stride']['batch']:<5d}       {s['batch_cpu']:9.2f} us  "
        f"(target < 20 us; wall {s['batch_wall']:.2f} us on the batch threads)",
        f"  prepared single call (run_into)   {s['prepared']:9.2f} us  (target < 20 us)",
        "  its work: {rhs} right-hand sides, {steps} steps, {rejected} rejected".format(
            **r["stride"]["work"]),
        f"  HybridStride, one row             {s['hybrid_stride']:9.2f} us",
        f"  scipy solve_ivp runner            {s['scipy']:9.2f} us  "
        f"({r['stride']['speedup_vs_scipy']:.0f}x the batch)",
        "a fixed point with its multipliers (rtol 1e-10):",
        f"  bondleg.gait.analyse              {f['cpu']:9.3f} ms CPU ({f['wall']:.3f} ms wall; "
        "target < 5 ms)",
        f"  its {r['fixed_point']['strides']} strides in {r['fixed_point']['calls']} calls, "
        f"directly {f['strides_cpu']:7.3f} ms",
        f"  multipliers from the stride Jacobian {f['variational_cpu']:6.3f} ms (multiplier "
        f"error {r['fixed_point']['multiplier_error_variational']:.1e}; differences "
        f"{r['fixed_point']['multiplier_error']:.1e})",
        f"  the same Newton on scipy strides  {f['scipy_cpu']:9.1f} ms  "
        f"({r['fixed_point']['speedup_vs_scipy']:.0f}x)",
        f"{m['n']} x {m['n']} stability map over (k, alpha):",
        f"  in this process                   {m['in_process']['wall_s']:9.1f} s wall "
        f"({m['in_process']['converged']} converged, {m['in_process']['stable']} stable)",
        f"  on {w.split('_')[1]} worker processes            {m[w]['wall_s']:9.1f} s wall "
        "(target < 60 s)",
    ])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_gait",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--map", type=int, default=60, help="cells per side of the map")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="results/bench_gait.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/gait_results.json")
    args = ap.parse_args(argv)
    from .run import write_results

    r = bench(args.rounds, args.map, args.workers)
    outs = write_results(r, args.out, "gait_results.json", args.update_committed, indent=2)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
