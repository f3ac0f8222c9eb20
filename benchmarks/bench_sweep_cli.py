"""``python -m benchmarks.bench_sweep_cli``: ``bondleg sweep`` of 10^5 Linkage Leg swings
against ``simulate_batch`` of the same runs, in one benchmark process run.

* **simulate_batch** (the baseline, warm, in this process): the swing's parameter vector,
  initial state, time grid and events from ``Model.prepare``, the design's kp and kd
  written into a parameter matrix, then ``CompiledModel.simulate_batch`` over it in batches
  of 2048 runs with the outputs (the sweep's test quantities th1, th2 are outputs), the
  states and outputs on the 1 ms grid: what a user writing the loop by hand gets.
* **bondleg sweep** (a whole process, its imports and the model's loading included):
  ``bondleg sweep --model linkage-leg --phase swing --sample lhs:N --range kp=.. --range
  kd=..`` writing the table (status, final state, events, extrema, cost per run) to CSV.

Target (issue 19): the sweep at most 1.5x the time of ``simulate_batch``. The run also
checks that the sweep's final states equal those of ``simulate_batch`` bit for bit.
Writes ``results/bench_sweep_cli.json`` (``--update-committed``: also the committed
``benchmarks/sweep_cli_results.json``).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RANGES = (("kp", 10.0, 200.0), ("kd", 0.5, 20.0))


def batch_baseline(n: int, seed: int = 0, chunk: int = 2048) -> dict:
    from bondleg.runtime import load_model
    from sweep.design import Sample

    model = load_model("linkage-leg")
    cm = model.compiled()
    r = model.prepare("swing", None, outputs="all")
    V = Sample("lhs", n, RANGES, seed).points()
    P = np.repeat(r["p"][None, :], n, axis=0)
    for j, (name, _, _) in enumerate(RANGES):
        P[:, cm.param_index[name]] = V[:, j]
    kw = dict(events=r["events"], outputs=True, rtol=r["rtol"], atol=r["atol"])
    cm.simulate_batch(r["x0"], r["t_eval"], P[:8], **kw)  # warm
    t0 = time.perf_counter()
    finals = np.empty((n, cm.n_states))
    for a in range(0, n, chunk):
        br = cm.simulate_batch(r["x0"], r["t_eval"], P[a:a + chunk], **kw)
        finals[a:a + chunk] = br.x[np.arange(br.x.shape[0]), br.n_out - 1]
    return {"s": time.perf_counter() - t0, "finals": finals, "state_names": cm.state_names}


def sweep_cli(n: int, seed: int = 0) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep.csv"
        cmd = [str(Path(sys.executable).with_name("bondleg")), "sweep", "--model", "linkage-leg", "--phase",
               "swing", "--sample", f"lhs:{n}", "--seed", str(seed),
               *[a for name, lo, hi in RANGES for a in ("--range", f"{name}={lo}:{hi}")],
               "--out", str(out), "--no-parquet", "--quiet", "--fresh"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"bondleg sweep failed ({p.returncode}): {p.stderr[-2000:]}")
        with open(out, newline="") as fh:
            rows = list(csv.reader(fh))
    head, body = rows[0], rows[1:]
    return {"s": wall, "summary": p.stdout.strip(), "head": head, "rows": body}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_sweep_cli",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100_000, help="runs (default 100000)")
    ap.add_argument("--out", default="results/bench_sweep_cli.json")
    ap.add_argument("--update-committed", action="store_true")
    args = ap.parse_args(argv)
    load_start = os.getloadavg()
    b = batch_baseline(args.n)
    s = sweep_cli(args.n)
    cols = [s["head"].index(f"final.{k}") for k in b["state_names"]]
    F = np.array([[float(r[c]) for c in cols] for r in s["rows"]])
    same = bool(np.array_equal(F, b["finals"]))
    res = {"machine": {"python": platform.python_version(), "cores": os.cpu_count(),
                       "load_1min": os.getloadavg()[0],
                       # the machine is shared: the load average (1, 5, 15 min) at the start
                       # and at the end of the run, for reading the ratio
                       "load_start": list(load_start), "load_end": list(os.getloadavg())},
           "runs": args.n, "simulate_batch_s": b["s"], "bondleg_sweep_s": s["s"],
           "ratio": s["s"] / b["s"], "target_ratio": 1.5, "finals_bit_identical": same,
           "sweep_summary": s["summary"]}
    from .run import write_results

    write_results(res, args.out, "sweep_cli_results.json", args.update_committed)
    print(f"{args.n} Linkage Leg swings (LHS over kp, kd), one benchmark process run:")
    print(f"  simulate_batch, warm, in batches of 2048   {b['s']:8.2f} s")
    print(f"  bondleg sweep, whole process, CSV written  {s['s']:8.2f} s")
    print(f"  ratio {res['ratio']:.2f}x (target <= 1.5x); final states bit-identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
