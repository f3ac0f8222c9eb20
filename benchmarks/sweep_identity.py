"""Before/after check of the sweep tables, the study's step 1 and the robustness table.

``python -m benchmarks.sweep_identity save DIR`` runs ``bondleg sweep`` on representative
designs (a grid with invalid points, a Sobol' sample of the Linkage Leg's swing, element
subsets with the hip-torque replay, a double pendulum swept from varied initial states
where the flags allow it, chunked and on worker processes), the study's step 1 and a small
robustness study, and keeps their tables in DIR; ``... compare DIR`` runs them again and
compares every table byte for byte (the columns of seconds and wall times aside), printing
the first difference. Exit status 0 when everything is identical.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from pathlib import Path

#: (name, arguments of `bondleg sweep` without --out)
SWEEPS = (
    ("msd_grid", ["--model", "msd", "--vary", "k=-5:40:10", "--vary", "b=0.1,0.5",
                  "--t-end", "2", "--dt", "0.01", "--quiet"]),
    ("msd_chunks", ["--model", "msd", "--vary", "k=1:40:25", "--t-end", "2", "--dt", "0.01",
                    "--chunk-size", "7", "--quiet"]),
    ("leg_sobol", ["--model", "linkage-leg", "--phase", "swing", "--sample", "sobol:64",
                   "--range", "kp=10:200", "--range", "kd=0.5:20", "--quiet"]),
    ("leg_subsets", ["--model", "linkage-leg", "--phase", "swing", "--subsets", "m1,m2,I3,m4",
                     "--levels", "0-2", "--quiet"]),
    ("leg_stance", ["--model", "linkage-leg", "--phase", "stance", "--params", "1",
                    "--vary", "k_ground=1e4:1e6:4:log", "--set", "m1=0.05", "--quiet"]),
    ("dp_grid", ["--model", "double-pendulum", "--vary", "m1=0.5:2:6", "--t-end", "3",
                 "--quiet"]),
)


def _strip_times(d):
    if isinstance(d, dict):
        return {k: _strip_times(v) for k, v in d.items()
                if not any(w in k for w in ("wall", "seconds", "time_s", "executor"))}
    if isinstance(d, list):
        return [_strip_times(v) for v in d]
    return d


def run_all(out: Path) -> None:
    from bondleg.cli import main

    out.mkdir(parents=True, exist_ok=True)
    for name, args in SWEEPS:
        rc = main(["sweep", *args, "--out", str(out / f"{name}.csv"), "--no-parquet", "--fresh"])
        print(f"{name}: exit {rc}")
    rc = main(["sweep", *SWEEPS[2][1], "--out", str(out / "leg_sobol_workers.csv"),
               "--no-parquet", "--fresh", "--workers", "2", "--backend", "processes",
               "--chunk-size", "10"])
    print(f"leg_sobol_workers: exit {rc}")
    with tempfile.TemporaryDirectory() as tmp:
        rc = main(["study", "--cases", "1,2,3", "--phases", "swing,stance", "--out", tmp,
                   "--quiet", "--no-sensitivity", "--no-reduced", "--analyse", "elements"])
        print(f"study: exit {rc}")
        for f in sorted(Path(tmp).rglob("*.json")):
            d = _strip_times(json.loads(f.read_text()))
            (out / f"study_{f.name}").write_text(json.dumps(d, indent=1, sort_keys=True))
        rc = main(["robustness", "--n", "3", "--phases", "swing,stance", "--out",
                   str(Path(tmp) / "rob"), "--quiet"])
        print(f"robustness: exit {rc}")
        shutil.copy(Path(tmp) / "rob" / "robustness_sets.csv", out / "robustness_sets.csv")
        d = _strip_times(json.loads((Path(tmp) / "rob" / "robustness.json").read_text()))
        (out / "robustness.json").write_text(json.dumps(d, indent=1, sort_keys=True))


def _normal(text: str) -> list:
    """Lines without resume keys (they hash the package's sources) and with the checkout's
    folder written as <repo> (the tables name the parameter files they read)."""
    root = str(Path(__file__).resolve().parents[1])
    out = []
    for line in text.splitlines():
        if line.strip().startswith(('"key":', '"out":')):
            continue
        out.append(re.sub(r'"[^"]*/(leg_models|bondleg)/', r'"<repo>/\1/', line.replace(root, "<repo>")))
    return out


def compare(ref: Path) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        now = Path(tmp)
        run_all(now)
        for d in now.glob("*.parts"):
            shutil.rmtree(d)
        bad = 0
        for f in sorted(ref.iterdir()):
            if f.is_dir():
                continue
            g = now / f.name
            if not g.exists():
                print(f"MISSING {f.name}")
                bad += 1
                continue
            a, b = _normal(f.read_text()), _normal(g.read_text())
            if a == b:
                print(f"same     {f.name} ({len(a)} lines)")
                continue
            bad += 1
            for i, (x, y) in enumerate(zip(a, b)):
                if x != y:
                    print(f"DIFFERS  {f.name} line {i + 1}:\n  before {x[:300]}\n  after  {y[:300]}")
                    break
            else:
                print(f"DIFFERS  {f.name}: {len(a)} lines before, {len(b)} after")
    return 1 if bad else 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] not in ("save", "compare"):
        print(__doc__)
        return 2
    if argv[0] == "save":
        run_all(Path(argv[1]))
        return 0
    return compare(Path(argv[1]))


if __name__ == "__main__":
    sys.exit(main())
