"""``bondleg warmup`` from an empty cache (wall and CPU seconds), and the warm speed it leaves.

``python -m benchmarks.bench_warmup [--rounds 2] [--baseline-rev REV] [--out FILE]``

Whole processes, each into a fresh kernel cache of its own:

- ``bondleg warmup --no-models`` (the integrators alone): wall seconds, and the CPU seconds
  of the process with its children (the second compile process of
  :mod:`codegen.prebuild` included), with the load average before each run, on two
  processes (``BONDLEG_COMPILE_JOBS=2``) and in one (``=1``); with
  ``--baseline-rev``, the same for that revision's code. Rounds alternate between them, so
  that a change of the machine's load falls on all alike. Target (issue 20): under 30 s
  wall on 2 cores.
- warm speed: the Linkage Leg swing through the compiled integrator alone (a prepared run,
  no Python wrapper), Dormand-Prince at rtol 1e-8, Rosenbrock at 1e-5, Radau IIA at 1e-8,
  the fastest of ``--speed-rounds`` rounds of 20 runs, in microseconds and rhs evaluations
  per second, this code against the baseline in alternating processes (needs
  ``--baseline-rev``).

The machine is shared: compare CPU seconds when the load average is not near 0. Run as
``nice -n -10 python -m benchmarks.bench_warmup ...`` (as root), the processes measured run
ahead of the others' work, which comes closer to a quiet machine (the niceness is recorded).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import bench_compile as B

ROOT = Path(__file__).resolve().parent.parent

SPEED = r'''
import json, time, sys
''' + B.LEG_SWING + r'''out = {}
for method, rtol, atol in (("dopri5", 1e-8, 1e-10), ("rosenbrock23", 1e-5, 1e-8),
                           ("radau5", 1e-8, 1e-10)):
    prepared = cm.prepare_run(te, p, events=False, rtol=rtol, atol=atol, method=method)
    prepared.x0[:] = x0
    fn, args = prepared.fn, prepared.args
    r = cm.simulate(x0, te, p, events=False, rtol=rtol, atol=atol, method=method)
    assert r.status == 0, r.message
    best = 1e9
    for _ in range(int(sys.argv[1])):
        t0 = time.perf_counter()
        for _ in range(20):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / 20)
    out[method] = {"us": best * 1e6, "n_rhs": int(r.n_rhs), "rhs_per_s": r.n_rhs / best}
print("JSON", out)
'''


SPLIT = r'''
import re, resource, time
t0 = time.perf_counter()
from codegen.warmup import warmup
lines = []
warmup(log=lines.append)
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
waited = sum(float(x) for x in re.findall(r"waited ([0-9.]+) s", " ".join(lines)))
print("JSON", {"wall_s": time.perf_counter() - t0, "main_cpu_s": time.process_time(),
               "second_cpu_s": ru.ru_utime + ru.ru_stime, "main_waited_s": waited,
               "log": lines})
'''


def _warmup(env, cwd=None) -> dict:
    load = B._load()
    wall, _ = B._run([sys.executable, "-m", "bondleg.cli", "warmup", "--no-models"], env,
                     cwd=cwd)
    return {"wall_s": round(wall, 2), "cpu_s": round(B._LAST_CPU[0], 2), "load_before": load}


def bench(rounds: int = 2, baseline_rev: str | None = None, speed_rounds: int = 5) -> dict:
    base = Path(tempfile.mkdtemp(prefix="bondleg-bench-warmup-"))
    res: dict = {"rounds": rounds, "baseline_rev": baseline_rev, "cpus": os.cpu_count(),
                 "machine": platform.machine(), "python": platform.python_version(),
                 "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                 "niceness": os.nice(0)}
    try:
        old = B._export_tree(baseline_rev, base) if baseline_rev else None
        kinds = {"two_processes": (None, {"BONDLEG_COMPILE_JOBS": "2"}),
                 "one_process": (None, {"BONDLEG_COMPILE_JOBS": "1"})}
        if old is not None:
            kinds["baseline"] = (old, {})
        runs = {k: [] for k in kinds}
        caches = {}
        for i in range(rounds):
            for kind, (tree, extra) in kinds.items():
                cache = B._fresh_cache(base, None)
                env = {**B._env(cache, tree), **extra}
                row = _warmup(env, cwd=tree)
                runs[kind].append(row)
                print(f"  warmup {kind} round {i + 1}: {row['wall_s']:.1f} s wall, "
                      f"{row['cpu_s']:.1f} s CPU (load {row['load_before']})", file=sys.stderr,
                      flush=True)
                if kind != "one_process":
                    if kind in caches:
                        shutil.rmtree(caches[kind], ignore_errors=True)
                    caches[kind] = cache
                else:
                    shutil.rmtree(cache, ignore_errors=True)
        # where the CPU goes on two processes: the main one (its CPU plus what it waited for
        # the second is the wall time on an idle machine), and the second
        split = []
        for _ in range(rounds):
            cache = B._fresh_cache(base, None)
            load = B._load()
            _, data = B._run([sys.executable, "-c", SPLIT],
                             {**B._env(cache), "BONDLEG_COMPILE_JOBS": "2"})
            data["load_before"] = load
            split.append(data)
            shutil.rmtree(cache, ignore_errors=True)
            print(f"  two processes, split: main {data['main_cpu_s']:.1f} s CPU (waited "
                  f"{data['main_waited_s']:.1f} s), second {data['second_cpu_s']:.1f} s CPU, "
                  f"{data['wall_s']:.1f} s wall (load {load})", file=sys.stderr, flush=True)
        res["two_processes_split"] = {
            "main_cpu_s": statistics.median(d["main_cpu_s"] for d in split),
            "main_waited_s": statistics.median(d["main_waited_s"] for d in split),
            "second_cpu_s": statistics.median(d["second_cpu_s"] for d in split), "runs": split}
        res["warmup"] = {k: {"wall_s": statistics.median(r["wall_s"] for r in v),
                             "cpu_s": statistics.median(r["cpu_s"] for r in v), "runs": v}
                         for k, v in runs.items()}
        if old is not None:
            speed = {"new": [], "baseline": []}
            for _ in range(3):
                for kind, tree in (("new", None), ("baseline", old)):
                    cache = caches["two_processes" if kind == "new" else "baseline"]
                    _, data = B._run([sys.executable, "-c", SPEED, str(speed_rounds)],
                                     B._env(cache, tree), cwd=tree)
                    speed[kind].append(data)
            res["leg_swing_integrator_us"] = {
                kind: {m: min(d[m]["us"] for d in rows) for m in rows[0]}
                for kind, rows in speed.items()}
            res["leg_swing_n_rhs"] = {m: speed["new"][0][m]["n_rhs"] for m in speed["new"][0]}
        res["load_average_end"] = B._load()
    finally:
        shutil.rmtree(base, ignore_errors=True)
    return res


def format_table(r) -> str:
    lines = [f"bondleg warmup --no-models from an empty cache ({r['date']}, {r['cpus']} CPUs, "
             f"niceness {r.get('niceness', 0)}, median of {r['rounds']}; target < 30 s wall)"]
    for kind, e in r["warmup"].items():
        loads = ", ".join(str(x["load_before"]) for x in e["runs"])
        lines.append(f"  {kind:14s} {e['wall_s']:6.1f} s wall {e['cpu_s']:6.1f} s CPU  "
                     f"(load before: {loads})")
    sp = r.get("two_processes_split")
    if sp:
        lines.append(f"  two processes: the main one {sp['main_cpu_s']:.1f} s CPU (waited "
                     f"{sp['main_waited_s']:.1f} s for the second: on an idle machine the wall "
                     f"time), the second {sp['second_cpu_s']:.1f} s CPU")
    if "leg_swing_integrator_us" in r:
        s = r["leg_swing_integrator_us"]
        lines.append("Linkage Leg swing, the integrator call (fastest of the rounds)")
        for m in s["new"]:
            lines.append(f"  {m:13s} {s['new'][m]:8.0f} us  baseline {s['baseline'][m]:8.0f} us"
                         f"  ({s['new'][m] / s['baseline'][m]:.2f}x), "
                         f"{r['leg_swing_n_rhs'][m]} rhs evaluations")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_warmup",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--speed-rounds", type=int, default=5)
    ap.add_argument("--baseline-rev", default=None,
                    help="a git revision to compare with (its code compiles in one process)")
    ap.add_argument("--out", default="results/bench_warmup.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/warmup_results.json")
    args = ap.parse_args(argv)
    r = bench(args.rounds, args.baseline_rev, args.speed_rounds)
    print(format_table(r))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=1))
    if args.update_committed:
        (ROOT / "benchmarks" / "warmup_results.json").write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
