"""Hybrid runs and thin calls: one SLIP stride, strides batches, and the per-call overhead.

``python -m benchmarks.bench_hybrid [--rounds 7] [--out results/bench_hybrid.json]``

Measured in one process (medians of interleaved rounds):

- **one SLIP stride** (apex, flight, touchdown, stance, lift-off, flight to the next apex; the
  spring-mass runner of tests/codegen/hybrid_models.py at k = 20 kN/m, alpha = 1.19 rad,
  rtol 1e-8): the compiled run through a prepared call (``CompiledHybrid.prepare_run``,
  ``run_into``), through ``CompiledHybrid.strides`` with one row, and per run in a batch of
  1024 (``strides``, on a thread per core); the baseline is the independent
  scipy runner (tests/reference/slip_reference.py) at the same tolerance, as a ratio. Target:
  one stride under 20 us.
- **per-call overhead** (issue 20; double pendulum, t_end 0.01): ``CompiledModel.simulate``,
  ``PreparedRun.run_into`` and the compiled driver alone (``prepared.fn(*prepared.args)``),
  the same run each time. Target: ``simulate`` at most 5 us above the driver.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np


def _median_us(fn, repeat, rounds):
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        out.append((time.perf_counter() - t0) / repeat * 1e6)
    return float(np.median(out))


def bench(rounds: int = 7) -> dict:
    from codegen import compile_model
    from codegen.hybrid import compile_hybrid
    from tests.codegen import hybrid_models as H
    from tests.codegen import systems as S
    from tests.reference import slip_reference as ref

    system, events, hybrid = H.slip()
    cm = compile_model(system, events=events)
    hy = compile_hybrid(cm, hybrid, system)
    p = cm.params(alpha=1.19)
    x0 = np.array([0.0, 1.0, 5.0, 0.0])
    rtol, atol = 1e-8, 1e-10
    prepared = hy.prepare_run([0.0, 10.0], p, strides=1, dense=False, rtol=rtol, atol=atol)
    prepared.x0[:] = x0
    status = prepared.run_into()
    assert status == 2, prepared.result().message
    one = hy.strides(x0, p, n=1, rtol=rtol, atol=atol)
    B = 1024
    X0 = np.tile(x0, (B, 1))
    X0[:, 1] += np.linspace(0.0, 0.02, B)
    hy.strides(X0, p, n=1, rtol=rtol, atol=atol)
    ref_apex = ref.apex_map(0.0, 1.0, 5.0, alpha=1.19)
    ref.RTOL = ref.ATOL = rtol  # the same tolerance for the timing
    rows = {k: [] for k in ("stride_prepared", "stride_strides_1", "stride_batch", "scipy")}
    for _ in range(rounds):
        rows["stride_prepared"].append(_median_us(prepared.run_into, 200, 1))
        rows["stride_strides_1"].append(
            _median_us(lambda: hy.strides(x0, p, n=1, rtol=rtol, atol=atol), 50, 1))
        t0 = time.perf_counter()
        hy.strides(X0, p, n=1, rtol=rtol, atol=atol)
        rows["stride_batch"].append((time.perf_counter() - t0) / B * 1e6)
        rows["scipy"].append(_median_us(lambda: ref.apex_map(0.0, 1.0, 5.0, alpha=1.19), 3, 1))
    ref.RTOL = ref.ATOL = 1e-12
    med = {k: float(np.median(v)) for k, v in rows.items()}
    # per-call overhead on the double pendulum
    dp = compile_model(S.double_pendulum())
    xd = np.array([1.2, -0.4, 0.0, 0.3])
    te = np.linspace(0.0, 0.01, 2)
    pv = dp.default_params()
    run = dp.prepare_run(te, pv)
    run.x0[:] = xd
    fn, args = run.fn, run.args
    dp.simulate(xd, te, pv)
    calls = {k: [] for k in ("simulate", "run_into", "driver")}
    for _ in range(rounds):
        calls["simulate"].append(_median_us(lambda: dp.simulate(xd, te, pv), 2000, 1))
        calls["run_into"].append(_median_us(lambda: run.run_into(xd, pv), 2000, 1))
        calls["driver"].append(_median_us(lambda: fn(*args), 2000, 1))
    cmed = {k: float(np.median(v)) for k, v in calls.items()}
    return {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "date": time.strftime("%Y-%m-%d"),
        "slip": {"us": med, "n_rhs": int(one.n_rhs[0]), "apex": one.x[0].tolist(),
                 "apex_scipy_1e-12": list(ref_apex[1:]),
                 "speedup_vs_scipy": med["scipy"] / med["stride_prepared"],
                 "target_us": 20.0, "met": med["stride_prepared"] < 20.0},
        "calls": {"us": cmed, "overhead_simulate_us": cmed["simulate"] - cmed["driver"],
                  "overhead_run_into_us": cmed["run_into"] - cmed["driver"],
                  "target_overhead_us": 5.0},
    }


def format_table(r: dict) -> str:
    s, c = r["slip"]["us"], r["calls"]["us"]
    return "\n".join([
        "one SLIP stride (apex to apex, rtol 1e-8):",
        f"  prepared call (run_into)       {s['stride_prepared']:9.2f} us  (target < 20 us)",
        f"  strides(), one row             {s['stride_strides_1']:9.2f} us",
        f"  strides(), per run of 1024     {s['stride_batch']:9.2f} us",
        f"  scipy solve_ivp runner         {s['scipy']:9.2f} us  "
        f"({r['slip']['speedup_vs_scipy']:.0f}x slower)",
        "per call, double pendulum, t_end 0.01:",
        f"  CompiledModel.simulate         {c['simulate']:9.2f} us",
        f"  PreparedRun.run_into           {c['run_into']:9.2f} us",
        f"  the compiled driver alone      {c['driver']:9.2f} us",
        f"  overhead of simulate           {r['calls']['overhead_simulate_us']:9.2f} us  "
        "(target <= 5 us)",
        f"  overhead of run_into           {r['calls']['overhead_run_into_us']:9.2f} us",
    ])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_hybrid",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", default="results/bench_hybrid.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/hybrid_results.json")
    args = ap.parse_args(argv)
    from .run import write_results

    r = bench(args.rounds)
    outs = write_results(r, args.out, "hybrid_results.json", args.update_committed, indent=2)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
