"""How robust are the paper's conclusions? Step 1 on many plausible parameter sets.

``run_robustness(cfg, out, ranges=None, executor=None)``:

1. draws ``cfg.n`` parameter sets (a Latin hypercube over the ranges of
   ``ranges.toml``, each range justified there; every set is the paper's three
   cases, :mod:`bondleg.robustness.core`);
2. runs the study's step 1 (127 subsets x phases x cases) on each, on the
   executor given (in-process, local processes or Dask; a set per task, i.e.
   762 simulations), storing each finished set under ``out/.robustness_parts``
   keyed by every input so that an interrupted study resumes;
3. decides claims 1-5 with the study's criteria and reports how often each
   holds (Wilson intervals), which parameters decide it (first-order Sobol'
   indices by RBD-FAST, SALib) and where the paper's Table 4 pattern appears
   (:mod:`bondleg.robustness.report`).

Writes ``robustness.md``, ``robustness.json``, ``robustness_sets.csv``,
``robustness.png`` and ``table4_region.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from bondgraph.files import atomic_output, atomic_write
from bondleg.runtime import package_digest

from . import core, report
from .core import CLAIM_IDS, DEFAULT_RANGES, RobustnessConfig, draw, evaluate_set, load_ranges

__all__ = ["RobustnessConfig", "run_robustness", "load_ranges", "draw", "evaluate_set",
           "DEFAULT_RANGES", "DEFAULT_N", "CLUSTER_N"]

#: parameter sets of the default study (46-173 s on 2 cores in-process, measured with other jobs)
DEFAULT_N = 128  # also in bondleg/commands/robustness.py (a test keeps them equal)
#: a study for a cluster: 4096 sets, 3.1 million simulations (see benchmarks/bench_executors.py)
CLUSTER_N = 4096


def _key(ranges, cfg, x) -> str:
    payload = {"ranges": ranges.digest, "cfg": dataclasses.asdict(cfg), "x": x.tolist(),
               "packages": package_digest(), "format": "bondleg.robustness/1"}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def run_robustness(cfg: RobustnessConfig, out, *, ranges=None, executor=None, progress=None,
                   resume: bool = True) -> dict:
    """Run the robustness study into the directory `out`; returns the ``robustness.json`` data."""
    from reduction.executors import InProcessExecutor

    t0 = time.perf_counter()
    rng = ranges if isinstance(ranges, core.Ranges) else load_ranges(ranges)
    X = draw(rng, cfg.n, cfg.seed)
    out = Path(out)
    pdir = out / ".robustness_parts"
    pdir.mkdir(parents=True, exist_ok=True)
    keys = [_key(rng, cfg, x) for x in X]
    sets: list = [None] * cfg.n
    if resume:
        for i, k in enumerate(keys):
            f = pdir / f"set_{i}.json"
            try:
                d = json.loads(f.read_text())
                if d.get("key") == k and isinstance(d.get("value"), dict) and "ok" in d["value"]:
                    sets[i] = d["value"]
            except (OSError, ValueError):
                pass
    todo = [i for i in range(cfg.n) if sets[i] is None]
    ex = executor if executor is not None else InProcessExecutor()
    chunks = [(np.array([i]), X[i:i + 1]) for i in todo]
    n_resumed = cfg.n - len(todo)
    done = {"n": n_resumed}
    if progress is not None and n_resumed:
        progress(n_resumed, cfg.n)

    def finished(j, res):
        i = todo[j]
        sets[i] = res[0]
        atomic_write(pdir / f"set_{i}.json", json.dumps({"key": keys[i], "value": res[0]}),
                     fsync=True)
        done["n"] += 1
        if progress is not None:
            progress(done["n"], cfg.n)

    if chunks:
        ex.map(core._chunk, core._Task(rng, cfg), chunks, on_result=finished)
    result = report.analyse(rng, X, sets, seed=cfg.seed)
    wall = time.perf_counter() - t0
    result.update({"format": "bondleg.robustness/1", "config": dataclasses.asdict(cfg),
                   "ranges": rng.source, "executor": ex.describe(), "wall_time_s": wall,
                   "n_resumed": n_resumed})
    margins3 = [s["margins"].get("3", np.nan) if s.get("ok") else np.nan for s in sets]
    good = [i for i, s in enumerate(sets) if s.get("ok")]
    files = report.write_report(result, out, {
        "X": X[good], "margins3": [margins3[i] for i in good], "names": rng.names,
        "seed": cfg.seed, "ranges": rng.source, "phases": cfg.phases, "wall": wall,
        "executor": ex.describe()})
    with atomic_output(out / "robustness_sets.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["set", *rng.names, "ok", *(f"holds_{c}" for c in CLAIM_IDS),
                    *(f"margin_{c}" for c in CLAIM_IDS), "table4_case1", "table4_case2",
                    "table4_case3", "error"])
        for i, s in enumerate(sets):
            h, m, pc = s.get("holds", {}), s.get("margins", {}), s.get("per_case_table4", {})
            w.writerow([i, *(repr(float(v)) for v in X[i]), int(bool(s.get("ok"))),
                        *("" if h.get(str(c)) is None else int(h[str(c)]) for c in CLAIM_IDS),
                        *("" if m.get(str(c)) is None else repr(m[str(c)]) for c in CLAIM_IDS),
                        *(int(bool(pc.get(c))) for c in ("case1", "case2", "case3")),
                        s.get("error", "")])
    atomic_write(out / "robustness.json", json.dumps(result, indent=1, default=float) + "\n")
    result["files"] = [str(f) for f in files] + [str(out / "robustness_sets.csv"),
                                                 str(out / "robustness.json")]
    return result
