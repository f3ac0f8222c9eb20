"""Per-call cost of ``CompiledModel.simulate`` against ``run_into`` and the bare driver (issue 20).

``python -m benchmarks.bench_calls [--rounds 15] [--baseline-tree PATH] [--update-committed]``

The same run each time (the double pendulum of tests/codegen/systems.py, from
(1.2, -0.4, 0, 0.3), t_end 0.01 on a 2-point grid; and once more on a 101-point
grid), interleaved in one process:

- ``driver``: the compiled integrator alone, ``prepared.fn(*prepared.args)``;
- ``run_into``: :meth:`codegen._run.PreparedRun.run_into` (copies x0 and p in, no checks);
- ``simulate``: :meth:`codegen.CompiledModel.simulate` with the same arrays;
- ``simulate_c_driver``: the same through the C driver of a process's first runs
  (:mod:`codegen._cdrive`, ``BONDLEG_DRIVER=c``), on a twin of the model.

Each figure is the CPU time (``time.process_time``) of a block of calls divided by
the block's size, median and minimum over interleaved rounds; the machine is shared,
so CPU time is the measure and the load average is recorded beside it. The overhead
is ``simulate - driver`` (target: at most 5 us) and the ratios are to ``run_into``
and to the driver. ``--baseline-tree`` runs the same measurement in a process on
another checkout (for example main), in the same benchmark run.

Writes ``results/bench_calls.json`` (``--update-committed``: also the committed
``benchmarks/calls_results.json``) and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _block_us(fn, n: int) -> float:
    t0 = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - t0) / n * 1e6


def _c_driver_twin(dp, x0, te, p, ref):
    """A twin of `dp` whose plan of this call runs the C driver (codegen._cdrive), or None
    (a tree without it, or no C compiler)."""
    try:
        from codegen import _cdrive
        from codegen.model import CompiledModel
    except ImportError:
        return None
    if _cdrive.library() is None:
        return None
    twin = CompiledModel(dp.kernels, dp.key, True, dp.source)
    old = os.environ.get("BONDLEG_DRIVER")
    os.environ["BONDLEG_DRIVER"] = "c"  # the plan made now keeps the C driver
    try:
        r = twin.simulate(x0, te, p)
    finally:
        if old is None:
            os.environ.pop("BONDLEG_DRIVER")
        else:
            os.environ["BONDLEG_DRIVER"] = old
    assert np.array_equal(r.x, ref.x) and r.n_rhs == ref.n_rhs, "not the same run"
    return twin


def measure(rounds: int = 15, block: int = 2000) -> dict:
    """The three calls on both grids, interleaved; microseconds of CPU per call."""
    from codegen import compile_model
    from tests.codegen import systems as S

    dp = compile_model(S.double_pendulum())
    x0 = np.array([1.2, -0.4, 0.0, 0.3])
    p = dp.default_params()
    out = {}
    for label, te in (("t_end 0.01, 2 points", np.linspace(0.0, 0.01, 2)),
                      ("t_end 0.01, 101 points", np.linspace(0.0, 0.01, 101))):
        run = dp.prepare_run(te, p)
        run.x0[:] = x0
        fn, args = run.fn, run.args
        ref = dp.simulate(x0, te, p)
        assert run.run_into(x0, p) == 0 and np.array_equal(ref.x, run.x), "not the same run"
        calls = {"driver": lambda fn=fn, args=args: fn(*args),
                 "run_into": lambda run=run: run.run_into(x0, p),
                 "simulate": lambda te=te: dp.simulate(x0, te, p)}
        twin = _c_driver_twin(dp, x0, te, p, ref)
        if twin is not None:  # the same call through the C driver of first runs
            calls["simulate_c_driver"] = lambda te=te, twin=twin: twin.simulate(x0, te, p)
        for f in calls.values():  # warm
            _block_us(f, 200)
        rows = {k: [] for k in calls}
        for _ in range(rounds):
            for k, f in calls.items():
                rows[k].append(_block_us(f, block))
        med = {k: float(np.median(v)) for k, v in rows.items()}
        low = {k: float(np.min(v)) for k, v in rows.items()}
        out[label] = {
            "us_median": med, "us_min": low, "n_rhs": int(ref.n_rhs),
            "overhead_simulate_us": med["simulate"] - med["driver"],
            "overhead_simulate_us_min": low["simulate"] - low["driver"],
            "overhead_run_into_us": med["run_into"] - med["driver"],
            "simulate_over_driver": med["simulate"] / med["driver"],
            "simulate_over_run_into": med["simulate"] / med["run_into"],
        }
        if "simulate_c_driver" in med:
            out[label]["c_driver_over_simulate"] = med["simulate_c_driver"] / med["simulate"]
    return out


def bench(rounds: int = 15, baseline_tree: str | None = None) -> dict:
    load0 = os.getloadavg()
    r = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
         "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M"),
         "python": platform.python_version(), "measure": "CPU time (time.process_time)",
         "target_overhead_us": 5.0, "calls": measure(rounds)}
    if baseline_tree:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(Path(baseline_tree).resolve()),
                                             env.get("PYTHONPATH", "")])
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--json-only",
                               "--rounds", str(rounds)], env=env, cwd=baseline_tree,
                              capture_output=True, text=True, check=True)
        # the baseline is named by its revision (a path outside the repository is not kept)
        r["baseline"] = {"calls": json.loads(proc.stdout)}
        try:
            rev = subprocess.run(["git", "-C", baseline_tree, "rev-parse", "--short", "HEAD"],
                                 capture_output=True, text=True, check=True).stdout.strip()
            r["baseline"]["rev"] = rev
        except (OSError, subprocess.CalledProcessError):
            pass
    r["load_average"] = {"start": list(load0), "end": list(os.getloadavg())}
    return r


def format_table(r: dict) -> str:
    lines = [f"per call, double pendulum (CPU us, median of rounds; load "
             f"{r['load_average']['start'][0]:.1f} -> {r['load_average']['end'][0]:.1f})"]
    for label, c in r["calls"].items():
        m = c["us_median"]
        lines.append(f"  {label}:")
        lines.append(f"    driver alone        {m['driver']:8.2f} us")
        lines.append(f"    run_into            {m['run_into']:8.2f} us")
        lines.append(f"    simulate            {m['simulate']:8.2f} us   overhead "
                     f"{c['overhead_simulate_us']:.2f} us (target <= 5), "
                     f"{c['simulate_over_driver']:.2f}x the driver, "
                     f"{c['simulate_over_run_into']:.2f}x run_into")
        if "simulate_c_driver" in m:
            lines.append(f"    simulate, C driver  {m['simulate_c_driver']:8.2f} us   (first runs, "
                         f"before the compiled integrators load; "
                         f"{c['c_driver_over_simulate']:.2f}x simulate)")
        b = r.get("baseline", {}).get("calls", {}).get(label)
        if b:
            lines.append(f"    baseline simulate   {b['us_median']['simulate']:8.2f} us   overhead "
                         f"{b['overhead_simulate_us']:.2f} us ({r['baseline'].get('rev', '?')})")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_calls",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--baseline-tree", default=None,
                    help="another checkout to measure the same way (for example ../main)")
    ap.add_argument("--out", default="results/bench_calls.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/calls_results.json")
    ap.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.json_only:  # the baseline's process: the measurement only, as JSON
        print(json.dumps(measure(args.rounds)))
        return 0
    from benchmarks.run import write_results

    r = bench(args.rounds, args.baseline_tree)
    outs = write_results(r, args.out, "calls_results.json", args.update_committed, indent=2)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    if __package__ in (None, ""):  # run as a file (the baseline's process): its tree first
        sys.path.insert(0, os.getcwd())
    sys.exit(main())
