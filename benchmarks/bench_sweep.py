"""``python -m benchmarks.bench_sweep``: the study's step 1 (762 simulations) against rebuild-per-subset.

In one process, side by side:

* **compiled sweep**: :func:`bondleg.study.step1` for 3 cases x 2 phases, 127 subsets each,
  through ``simulate_batch`` on the one compiled Linkage Leg kernel (parameters zeroed in
  the parameter vector). Warm (kernels compiled and loaded before timing); median of rounds.
* **rebuild per subset** (what a user without a compiled, parameterised kernel does): for a
  few subsets, rebuild the graph without the removed elements, derive, lambdify (numpy, cse)
  and integrate with ``scipy.integrate.solve_ivp`` (RK45, same tolerances); the per-subset
  mean is extrapolated to 762 subsets.

Writes ``results/bench_sweep.json`` (or ``--out``; ``--update-committed`` also
the committed ``benchmarks/sweep_results.json``) and prints a table. Targets: under 1 s warm on
2 cores; at least 1000x faster than rebuild-per-subset.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def compiled_sweep(rounds: int = 5, rtol: float = 1e-8, atol: float = 1e-10) -> dict:
    from bondleg import leg
    from bondleg.study import StudyConfig, step1
    from bondleg.study.setup import resolve_cases

    cfg = StudyConfig(rtol=rtol, atol=atol)
    cases = {c.label: c for c in resolve_cases(cfg)}
    leg.compiled_leg()
    for lp in cases.values():  # warm: compile, load, record the swing torque tables
        for phase in ("swing", "stance"):
            step1.run(lp, phase, cfg)
    times, n_sims = [], 0
    for _ in range(rounds):
        t0 = time.perf_counter()
        n_sims = 0
        for lp in cases.values():
            for phase in ("swing", "stance"):
                n_sims += step1.run(lp, phase, cfg).n_simulations
        times.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(times), "min_s": min(times), "rounds": rounds,
            "simulations": n_sims}


def rebuild_per_subset(subsets=(("m4",), ("I3", "I4"), ("m2", "m4", "I3")), rtol: float = 1e-8,
                       atol: float = 1e-10) -> dict:
    import sympy as sp
    from scipy.integrate import solve_ivp

    from bondgraph import derive
    from bondleg import leg
    from leg_models import linkage_leg as LL
    from leg_models.parameters import load_case

    lp = load_case(3)
    per = []
    for zero in subsets:
        t0 = time.perf_counter()
        system = derive(LL.build(without=zero))
        args = [system.states, system.inputs, system.params]
        fM = sp.lambdify(args, system.M, "numpy", cse=True)
        fF = sp.lambdify(args, system.F, "numpy", cse=True)
        pv, _ = leg.phase_inputs(lp, "stance", zero)
        p = [pv[n] for n in system.param_names]
        x0 = LL.initial_state(lp, "stance", system.state_names)
        u = [0.0]

        def rhs(t, x, fM=fM, fF=fF, u=u, p=p):
            return np.linalg.solve(np.array(fM(x, u, p), float), np.array(fF(x, u, p), float).ravel())

        sol = solve_ivp(rhs, (0.0, 0.15), x0, rtol=rtol, atol=atol)
        per.append({"subset": list(zero), "s": time.perf_counter() - t0, "nfev": int(sol.nfev),
                    "success": bool(sol.success)})
    mean = statistics.mean(r["s"] for r in per)
    return {"per_subset": per, "mean_s": mean, "extrapolated_762_s": 762 * mean}


def main(argv=None) -> int:
    import argparse
    import platform

    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_sweep",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results/bench_sweep.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/sweep_results.json")
    args = ap.parse_args(argv)
    t = compiled_sweep()
    r = rebuild_per_subset()
    res = {"machine": {"python": platform.python_version(), "cores": __import__("os").cpu_count()},
           "compiled_sweep": t, "rebuild_per_subset": r,
           "ratio": r["extrapolated_762_s"] / t["median_s"]}
    from .run import write_results

    write_results(res, args.out, "sweep_results.json", args.update_committed)
    print(f"{'step 1, all 3 cases x 2 phases':<44}{'time':>14}")
    print(f"{'compiled sweep, warm (' + str(t['simulations']) + ' simulations)':<44}{t['median_s']:>12.3f} s")
    print(f"{'rebuild per subset (mean of ' + str(len(r['per_subset'])) + ')':<44}{r['mean_s']:>12.3f} s/subset")
    print(f"{'rebuild per subset, extrapolated to 762':<44}{r['extrapolated_762_s']:>12.1f} s")
    print(f"{'ratio (rebuild / compiled)':<44}{res['ratio']:>12.0f} x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
