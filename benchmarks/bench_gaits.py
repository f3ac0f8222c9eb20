"""``python -m benchmarks.bench_gaits``: the gait analysis's own cost, apart from the strides.

gaits calls a batched stride function; its own work (assembling states on the section, the
held-coordinate Newton, the Jacobian's bookkeeping, the linear algebra, the multipliers) adds
to the strides' cost. To see it alone the stride here is a closed-form map with the shape of a
runner's apex map (states ``body_x, body_y, body_vx, body_vy``; the section ``body_vy = 0``,
``body_x`` ignored, the energy ``g y + vx^2 / 2`` held by ``body_vx``;
``y -> y + mu - (y - 1)^2 + 0.1 sin(alpha)``), so that almost all the time measured is gaits'.

Rows (fastest of ``--rounds``; ratios against the strides' own time in the same process):

* one fixed point with its multipliers (Newton + the Richardson pass), and the same strides
  called directly with the same batch sizes (the baseline);
* a 60 x 60 stability map (one batch per Newton round for all 3600 cells), and its strides.

The issue's targets for the compiled engine (one SLIP stride < 20 us, a fixed point with its
multipliers < 5 ms, a 60 x 60 map < 60 s on 2 cores) leave gaits the difference between the
stride cost and the target; ``overhead_ms`` below is that share.

Writes ``--out`` (default ``results/bench_gaits.json``).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np


class _Recorder:
    """A cheap stride that records the batch sizes it was called with."""

    def __init__(self):
        self.sizes = []

    def __call__(self, X, P):
        self.sizes.append(X.shape[0])
        return _stride(X, P)


def _stride(X, P):
    mu, alpha = P[:, 0], P[:, 1]
    y = X[:, 1]
    E = 9.81 * y + 0.5 * X[:, 2] ** 2
    yn = y + mu - (y - 1.0) ** 2 + 0.1 * np.sin(alpha)
    out = X.copy()
    out[:, 0] += X[:, 2] * 0.4
    out[:, 1] = yn
    out[:, 2] = np.sqrt(np.maximum(2.0 * (E - 9.81 * yn), 0.0))
    out[:, 3] = 0.0
    return out, np.full(X.shape[0], 0.4), np.where(E - 9.81 * yn > 0, 0, 1)


def _energy(X, P):
    return 9.81 * X[:, 1] + 0.5 * (X[:, 2] ** 2 + X[:, 3] ** 2)


def _map(stride):
    from gaits import Hold, ReturnMap

    return ReturnMap(stride, ("body_x", "body_y", "body_vx", "body_vy"), [0.0, 1.1, 5.0, 0.0],
                     section={"body_vy": 0.0}, ignore=("body_x",),
                     hold=Hold("energy", _energy, "body_vx"), param_names=("mu", "alpha"),
                     params=[0.05, 1.2], stride_tol=1e-12)


def _replay(sizes, rounds):
    X = np.tile([0.0, 1.1, 5.0, 0.0], (max(sizes), 1))
    P = np.tile([0.05, 1.2], (max(sizes), 1))
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for n in sizes:
            _stride(X[:n], P[:n])
        best = min(best, time.perf_counter() - t0)
    return best


def bench(rounds: int = 5, n_grid: int = 60) -> dict:
    from gaits import find_fixed_point, stability_map

    rec = _Recorder()
    rm = _map(rec)
    fp = find_fixed_point(rm)
    assert fp.ok, fp
    t_fp = np.inf
    for _ in range(rounds * 4):
        rec.sizes.clear()
        t0 = time.perf_counter()
        find_fixed_point(rm)
        t_fp = min(t_fp, time.perf_counter() - t0)
    fp_sizes = list(rec.sizes)
    t_fp_strides = _replay(fp_sizes, rounds * 4)

    mus = np.linspace(-0.05, 0.6, n_grid)
    als = np.linspace(0.9, 1.4, n_grid)
    t_map = np.inf
    for _ in range(max(1, rounds // 2)):
        rec.sizes.clear()
        t0 = time.perf_counter()
        sm = stability_map(rm, ("mu", mus), ("alpha", als))
        t_map = min(t_map, time.perf_counter() - t0)
    map_sizes = list(rec.sizes)
    t_map_strides = _replay(map_sizes, max(1, rounds // 2))
    n_cells = n_grid * n_grid
    return {
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "platform": platform.platform()},
        "fixed_point": {
            "strides": int(sum(fp_sizes)), "stride_calls": len(fp_sizes),
            "total_ms": 1e3 * t_fp, "strides_ms": 1e3 * t_fp_strides,
            "overhead_ms": 1e3 * (t_fp - t_fp_strides),
            "ratio_total_vs_strides": t_fp / t_fp_strides,
        },
        "stability_map": {
            "cells": n_cells, "converged": int(np.sum(sm.status == 0)),
            "stable": int(np.sum(sm.stable)), "passes": sm.passes,
            "strides": int(sum(map_sizes)), "stride_calls": len(map_sizes),
            "total_s": t_map, "strides_s": t_map_strides,
            "overhead_us_per_cell": 1e6 * (t_map - t_map_strides) / n_cells,
            "ratio_total_vs_strides": t_map / t_map_strides,
        },
    }


def format_table(r: dict) -> str:
    f, m = r["fixed_point"], r["stability_map"]
    return "\n".join([
        f"{'measurement':52s} {'value':>12s}",
        f"{'fixed point + multipliers, total':52s} {f['total_ms']:9.3f} ms",
        f"{'  its %d strides in %d calls, called directly' % (f['strides'], f['stride_calls']):52s}"
        f" {f['strides_ms']:9.3f} ms",
        f"{'  gaits overhead':52s} {f['overhead_ms']:9.3f} ms",
        f"{'%d x %d stability map, total' % (int(m['cells'] ** 0.5), int(m['cells'] ** 0.5)):52s}"
        f" {m['total_s']:9.3f} s",
        f"{'  its %d strides in %d calls, called directly' % (m['strides'], m['stride_calls']):52s}"
        f" {m['strides_s']:9.3f} s",
        f"{'  gaits overhead per cell':52s} {m['overhead_us_per_cell']:9.1f} us",
        f"{'  cells converged / stable / passes':52s} "
        f"{m['converged']:>5d} / {m['stable']} / {m['passes']}",
    ])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_gaits",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--grid", type=int, default=60)
    ap.add_argument("--out", default="results/bench_gaits.json")
    args = ap.parse_args(argv)
    r = bench(args.rounds, args.grid)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=1) + "\n")
    print(format_table(r))
    print(f"results -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
