"""``python -m benchmarks.bench_compile``: whole-process times of a new model and of a warm run.

Every figure is the wall time of a fresh Python process, from its start to its exit,
median of ``--rounds``; baselines run in the same benchmark:

* **integrators, once per installation**: ``bondleg warmup --no-models`` into an empty cache.
* **new model, nothing to first result** (integrators cached, empty kernel cache): a
  crank-rocker four-bar (build, derive, compile, simulate 1 s) and the Linkage Leg
  (``leg.simulate_phase(3, "swing")``). Baselines: ``python -c "import numpy"``; gcc
  building the exported C of the same model (``export_c`` + ``cc -O2 -shared``); with
  ``--baseline-rev REV``, the same script on that revision of the code (``git archive``)
  with an empty cache.
* **warm process**: ``bondleg simulate --model pendulum --t-end 5 --out p.csv`` with
  everything cached (the issue's target: under 1 s).
* **warm per simulation**: the Linkage Leg swing (case 3) through
  ``CompiledModel.simulate`` at rtol 3e-4 and 1e-8, the integrator call alone (the
  wrapper's overhead), and ``leg.simulate_phase(3, "swing")`` around it (the issue's
  target: within 1.2x of ``simulate``), in this process; with ``--baseline-rev``, the same in a process
  on that revision.

* **scaling** (``--chains``): planar N-link chains (``mechanisms.chain``), a never-seen
  model file each, ``bondleg simulate --t-end 1`` from process start to CSV, and in
  another process its phases (derive, generate, compile the C kernels, first simulate)
  and the rhs time per call; the growth exponents are log-log fits over N. Jansen's
  linkage the same way, and ``bondleg equations`` of every shipped model.

Writes ``results/bench_compile.json`` (or ``--out``; ``--update-committed`` also the
committed ``benchmarks/compile_results.json``) and prints a table.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent

# Self-contained scripts (they run on this tree or on an older revision of it).
FOURBAR = r'''
import math, sys, time
t0 = time.perf_counter()
import numpy as np
from bondgraph import BondGraph, Se, derive
from mechanisms.rigid_body import pin_to_ground, planar_body, revolute
from codegen import compile_model
t1 = time.perf_counter()
g = BondGraph("fourbar")
for k, v in dict(lc=0.10, lk=0.35, lr=0.25, mc=0.5, mk=1.0, mr=0.8, gg=9.81).items():
    g.param(k, v)
bars = {"crank": ("A", "B", "lc", "mc", "state"), "coupler": ("B", "C", "lk", "mk", "dependent"),
        "rocker": ("D", "C", "lr", "mr", "dependent")}
for name, (p0, p1, ln, m, rot) in bars.items():
    body = planar_body({p0: ("-l/2", 0), p1: ("l/2", 0)}, geometry={"l": 1.0}, rotation=rot,
                       translation="dependent", name=name)
    g.add_submodel(body, name, params=dict(m=m, J=f"{m}*{ln}**2/12", g="gg", l=ln))
pin_to_ground(g, "crank.A", "pinA")
pin_to_ground(g, "rocker.D", "pinD")
revolute(g, "crank.B", "coupler.B")
revolute(g, "coupler.C", "rocker.C")
w = g.flow_of("crank.J")
g.add(Se("motor", 2.0 - 0.5 * w))
g.bond("motor", "crank.omega")
system = derive(g)
t2 = time.perf_counter()
model = compile_model(system)
t3 = time.perf_counter()
crank, A, D = 0.3, (0.0, 0.0), (0.20, -0.25)
B = np.array(A) + 0.10 * np.array([math.cos(crank), math.sin(crank)])
d = np.array(D) - B
L = np.hypot(*d)
th_k = math.atan2(d[1], d[0]) + math.acos((0.35**2 + L**2 - 0.25**2) / (2 * 0.35 * L))
C = B + 0.35 * np.array([math.cos(th_k), math.sin(th_k)])
th_r = math.atan2(C[1] - D[1], C[0] - D[0])
x0 = {"crank_omega": 0.0, "crank_theta": crank, "coupler_theta": th_k, "rocker_theta": th_r}
r = model.simulate([x0.get(n, 0.0) for n in model.state_names], np.linspace(0, 1, 101),
                   rtol=1e-8, atol=1e-10)
t4 = time.perf_counter()
assert r.status == 0, r.message
print("JSON", {"import": t1 - t0, "derive": t2 - t1, "compile_model": t3 - t2,
               "first_simulate": t4 - t3, "n_rhs": r.n_rhs})
'''

LEG_FIRST = r'''
import time
t0 = time.perf_counter()
from bondleg import leg
t1 = time.perf_counter()
system = leg.leg_system()
t2 = time.perf_counter()
cm = leg.compiled_leg()
t3 = time.perf_counter()
r = leg.simulate_phase(3, "swing")
t4 = time.perf_counter()
assert r.status >= 0, r.message
print("JSON", {"import": t1 - t0, "derive": t2 - t1, "compile_model": t3 - t2,
               "first_simulate": t4 - t3, "n_rhs": r.n_rhs})
'''

#: the Linkage Leg swing of case 3 (its compiled model, parameters, initial state, 1 ms
#: grid) that the warm scripts time (also benchmarks/bench_warmup.py)
LEG_SWING = r'''
from bondleg import leg
from leg_models import linkage_leg as LL
from leg_models.parameters import load_case
cm = leg.compiled_leg()
lp = load_case(3)
pv, u = leg.phase_inputs(lp, "swing")
p = cm.params(**pv)
x0 = LL.initial_state(lp, "swing", cm.state_names)
te = leg._grid(0.0, lp.swing_duration, 1e-3)
'''

LEG_WARM = r'''
import statistics, time
import numpy as np
''' + LEG_SWING + r'''out = {}
for rtol, atol in ((3e-4, 1e-6), (1e-8, 1e-10)):
    sim = lambda: cm.simulate(x0, te, p, events=False, rtol=rtol, atol=atol)
    r = sim()
    assert r.status == 0, r.message
    kernel = None
    if hasattr(cm, "_kern_for"):
        # the same kernel simulate() picks: with the always-on singularity watch of the
        # four-bar (an event function per step), so the ratio is the wrapper alone
        prepared = cm.prepare_run(te, p, events=False, rtol=rtol, atol=atol)
        prepared.x0[:] = x0
        fn, args = prepared.fn, prepared.args
        kernel = lambda: fn(*args)
    rows = {"simulate": [], "integrator_call": [], "simulate_phase": []}
    phase_call = lambda: leg.simulate_phase(3, "swing", rtol=rtol, atol=atol)
    assert phase_call().n_rhs == r.n_rhs  # the same run as `sim`
    for _ in range(15):
        t0 = time.perf_counter()
        for _ in range(50):
            sim()
        rows["simulate"].append((time.perf_counter() - t0) / 50 * 1e6)
        t0 = time.perf_counter()
        for _ in range(50):
            phase_call()
        rows["simulate_phase"].append((time.perf_counter() - t0) / 50 * 1e6)
        if kernel is not None:
            t0 = time.perf_counter()
            for _ in range(50):
                kernel()
            rows["integrator_call"].append((time.perf_counter() - t0) / 50 * 1e6)
    out[f"{rtol:g}"] = {k: (min(v), statistics.median(v)) for k, v in rows.items() if v}
    out[f"{rtol:g}"]["n_rhs"] = r.n_rhs
print("JSON", out)
'''


CHAIN = r'''
import resource, sys, time
def cpu():
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime
c0 = cpu()
t0 = time.perf_counter()
import numpy as np
from mechanisms.model_file import load_model
from codegen import compile_model
t1 = time.perf_counter()
c1 = cpu()
mech = load_model(sys.argv[1])
system = mech.derive()
t2 = time.perf_counter()
c2 = cpu()
model = compile_model(system)
t3 = time.perf_counter()
c3 = cpu()
model.warm() if "--all" in sys.argv else model._kern_for(False, False)
t4 = time.perf_counter()
c4 = cpu()
x0 = mech.state_vector(mech.initial_state(), model.state_names)
r = model.simulate(x0, np.linspace(0.0, 1.0, 101))
t5 = time.perf_counter()
c5 = cpu()
assert r.status == 0, r.message
X = np.tile(r.x[-1], (4000, 1))  # a reached (assembled) state: closed chains need one
model.rhs(0.0, X[:4])
best = min((lambda t: (model.rhs(0.0, X), time.perf_counter() - t)[1])(time.perf_counter())
           for _ in range(7))
print("JSON", {"import": t1 - t0, "derive": t2 - t1, "generate": t3 - t2, "compile": t4 - t3,
               "first_simulate": t5 - t4, "rhs_ns": best / len(X) * 1e9,
               "cpu": {"import": c1 - c0, "derive": c2 - c1, "generate": c3 - c2,
                       "compile": c4 - c3, "first_simulate": c5 - c4},
               "backend": model.backend, "solve": model.spec["solve"],
               "module_kB": len(model.source) / 1e3,
               "c_rhs_kB": len(getattr(model.kernels, "C_SOURCES", {}).get("rhs", "")) / 1e3})
'''


def fit_exponent(ns, ts) -> float:
    """The least-squares slope of log t against log N (the growth exponent)."""
    import math

    xs = [math.log(n) for n in ns]
    ys = [math.log(max(t, 1e-9)) for t in ts]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return (sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True))
            / sum((x - mx) ** 2 for x in xs))


def bench_chains(chains, rounds: int, integ: Path, base: Path) -> dict:
    """N-link chains (mechanisms.chain): whole `bondleg simulate` processes and their phases."""
    from mechanisms.chain import write_chain

    py = sys.executable
    out = {}
    for n in chains:
        path = write_chain(base / f"chain{n}.toml", n)
        walls, cpus, parts, loads = [], [], [], [_load()]
        for _ in range(rounds if n < 32 else max(1, rounds - 2)):
            cmd = [py, "-m", "bondleg.cli", "simulate", "--model", str(path), "--t-end", "1",
                   "--out", str(base / f"chain{n}.csv")]
            walls.append(_run(cmd, _env(_fresh_cache(base, integ)))[0])
            cpus.append(_LAST_CPU[0])
            parts.append(_run([py, "-c", CHAIN, str(path)], _env(_fresh_cache(base, integ)))[1])
        loads.append(_load())
        mid = sorted(parts, key=lambda d: d["cpu"]["derive"] + d["cpu"]["generate"]
                     + d["cpu"]["compile"])
        out[str(n)] = {"first_result_s": statistics.median(walls), "all_s": walls,
                       "first_result_cpu_s": statistics.median(cpus), "all_cpu_s": cpus,
                       "parts": mid[len(mid) // 2], "load_average": loads}
        print(f"  chain {n}: {out[str(n)]['first_result_s']:.2f} s wall, "
              f"{out[str(n)]['first_result_cpu_s']:.2f} s CPU (load {loads[-1]})",
              file=sys.stderr, flush=True)
    ns = [int(k) for k in out]
    out["growth_exponent"] = {
        k: fit_exponent(ns, [out[str(n)]["parts"]["cpu"][k] for n in ns])
        for k in ("derive", "generate", "compile")}
    out["growth_exponent"]["rhs_ns"] = fit_exponent(ns, [out[str(n)]["parts"]["rhs_ns"]
                                                         for n in ns])
    out["growth_exponent"]["derive+generate"] = fit_exponent(
        ns, [out[str(n)]["parts"]["cpu"]["derive"] + out[str(n)]["parts"]["cpu"]["generate"]
             for n in ns])
    out["growth_exponent"]["first_result_cpu_s"] = fit_exponent(
        ns, [out[str(n)]["first_result_cpu_s"] for n in ns])
    out["growth_exponent"]["first_result_s"] = fit_exponent(
        ns, [out[str(n)]["first_result_s"] for n in ns])
    out["growth_exponent"]["note"] = ("phases by CPU time (derive, generate, compile: the "
                                      "process's own CPU, gcc included in compile)")
    return out


def bench_equations(rounds: int, integ: Path, base: Path) -> dict:
    """`bondleg equations --model NAME` of every shipped model, from an empty cache.

    Python's compiled bytecode of the code is there, as it is in an installation after
    its first run: in a cache of this benchmark's own (``PYTHONPYCACHEPREFIX``), filled
    by one unmeasured run of each command (the tree is not written). ``nopyc_*`` is the
    same as a shell with ``PYTHONDONTWRITEBYTECODE=1`` sees it when no bytecode of the tree
    was ever written: each process compiles the sources it imports (0.1-0.3 s more).
    """
    from bondleg.models import list_models

    py = sys.executable
    out = {}
    pyc = base / "pycache"
    for name, _doc in list_models():
        cmd = [py, "-m", "bondleg.cli", "equations", "--model", name]
        _run(cmd, _bytecode_env(_env(_fresh_cache(base, integ)), pyc, write=True))  # bytecode
        rows = {"wall_s": [], "cpu_s": [], "cached_wall_s": [], "cached_cpu_s": [],
                "nopyc_wall_s": [], "nopyc_cpu_s": []}
        for _ in range(rounds):
            cache = _fresh_cache(base, integ)
            rows["wall_s"].append(_run(cmd, _bytecode_env(_env(cache), pyc))[0])
            rows["cpu_s"].append(_LAST_CPU[0])
            # the same again: the derivation is now in the cache
            rows["cached_wall_s"].append(_run(cmd, _bytecode_env(_env(cache), pyc))[0])
            rows["cached_cpu_s"].append(_LAST_CPU[0])
            nopyc = dict(_env(_fresh_cache(base, integ)), PYTHONDONTWRITEBYTECODE="1")
            nopyc.pop("PYTHONPYCACHEPREFIX", None)
            rows["nopyc_wall_s"].append(_run(cmd, nopyc)[0])
            rows["nopyc_cpu_s"].append(_LAST_CPU[0])
        out[name] = {k: statistics.median(v) for k, v in rows.items()}
        out[name]["load_average"] = _load()
        print(f"  equations {name}: {out[name]['cpu_s']:.2f} s CPU ({out[name]['wall_s']:.2f} s "
              f"wall) from an empty cache, {out[name]['cached_cpu_s']:.2f} s with the "
              f"derivation cached, {out[name]['nopyc_cpu_s']:.2f} s compiling the sources, "
              f"load {out[name]['load_average']}", file=sys.stderr, flush=True)
    return out


def _bytecode_env(env: dict, prefix: Path, write: bool = False) -> dict:
    """`env` reading Python bytecode from (and with `write`, writing it to) `prefix`."""
    env = dict(env)
    env["PYTHONPYCACHEPREFIX"] = str(prefix)
    if write:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _env(cache: Path, tree: Path | None = None) -> dict:
    """Environment of a benchmark process: its cache, the code tree first on the path."""
    env = dict(os.environ)
    env["BONDLEG_CACHE_DIR"] = str(cache)
    src = str(tree or ROOT)
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


_LAST_CPU = [0.0]


def _children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes so far (with theirs)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _run(cmd, env, cwd=None) -> tuple:
    """(wall seconds, the JSON the script printed or None); the process's CPU seconds (its
    children's included) are left in ``_LAST_CPU[0]``.

    The process runs in ``cwd`` (default this checkout): with ``python -c`` the working
    directory comes first on the import path, so a baseline tree must be its ``cwd``.
    """
    t0 = time.perf_counter()
    c0 = _children_cpu()
    proc = subprocess.run(cmd, env=env, cwd=cwd or ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    _LAST_CPU[0] = _children_cpu() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    data = None
    for line in proc.stdout.splitlines():
        if line.startswith("JSON "):
            import ast

            data = ast.literal_eval(line[5:])
    return wall, data


def _fresh_cache(base: Path, integrators_from: Path | None) -> Path:
    d = Path(tempfile.mkdtemp(prefix="bondleg-bench-", dir=base))
    if integrators_from is not None:
        shutil.copytree(integrators_from / "integrators", d / "integrators",
                        copy_function=shutil.copy2)
    return d


def _export_tree(rev: str, base: Path) -> Path:
    dst = Path(tempfile.mkdtemp(prefix="bondleg-rev-", dir=base))
    arch = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dst)], input=arch.stdout, check=True)
    return dst


def _cc_build(model: str, base: Path) -> float:
    """Wall time of exporting the model's C and building it (a process, like the others)."""
    code = (
        "import shutil, subprocess, sys, time\n"
        "from codegen import export_c\n"
        + ("from bondleg.leg import leg_system as get\n" if model == "linkage-leg" else
           "exec(open(sys.argv[1]).read().split('system = derive(g)')[0] + 'system = derive(g)')\n"
           "get = lambda: system\n")
        + "t0 = time.perf_counter()\n"
        "files = export_c(get(), sys.argv[2], name='m')\n"
        "t1 = time.perf_counter()\n"
        "cc = shutil.which('gcc') or shutil.which('cc')\n"
        "subprocess.run([cc, '-O2', '-shared', '-fPIC', '-o', sys.argv[2] + '/libm.so', "
        "str(files['source']), '-lm'], check=True)\n"
        "print('JSON', {'export': t1 - t0, 'cc': time.perf_counter() - t1})\n")
    out = Path(tempfile.mkdtemp(prefix="bondleg-cc-", dir=base))
    script = out / "fourbar.py"
    script.write_text(FOURBAR)
    cache = _fresh_cache(base, None)
    _, data = _run([sys.executable, "-c", code, str(script), str(out)], _env(cache))
    return data["cc"]


def bench(rounds: int = 3, baseline_rev: str | None = None, workdir: Path | None = None,
          chains=(2, 4, 8, 16, 32), only_scaling: bool = False,
          sections=("chains", "equations", "jansen"), integrators_from=None) -> dict:
    base = Path(tempfile.mkdtemp(prefix="bondleg-bench-", dir=workdir))
    res: dict = {"rounds": rounds, "baseline_rev": baseline_rev, "load_average_start": _load()}
    try:
        py = sys.executable
        # integrators, once per installation (or copied from a cache that has them)
        integ = _fresh_cache(base, None)
        if integrators_from:
            shutil.rmtree(integ)
            integ = _fresh_cache(base, Path(integrators_from))
        else:
            wall, _ = _run([py, "-m", "bondleg.cli", "warmup", "--no-models"], _env(integ))
            res["integrators_once_s"] = wall
            res["integrators_once_cpu_s"] = _LAST_CPU[0]
        if "chains" in sections:
            res["chains"] = bench_chains(chains, rounds, integ, base)
        if "equations" in sections:
            res["equations"] = bench_equations(rounds, integ, base)
        if "jansen" in sections:
            jw, jc, jd = [], [], []
            for _ in range(rounds):
                jpath = ROOT / "leg_models" / "examples" / "jansen.toml"
                cmd = [py, "-m", "bondleg.cli", "simulate", "--model", str(jpath), "--t-end",
                       "1", "--out", str(base / "jansen.csv")]
                jw.append(_run(cmd, _env(_fresh_cache(base, integ)))[0])
                jc.append(_LAST_CPU[0])
                jd.append(_run([py, "-c", CHAIN, str(jpath)],
                               _env(_fresh_cache(base, integ)))[1])
            res["jansen"] = {"first_result_s": statistics.median(jw), "all_s": jw,
                             "first_result_cpu_s": statistics.median(jc), "all_cpu_s": jc,
                             "parts": jd[len(jd) // 2], "load_average": _load()}
        res["load_average_end"] = _load()
        if only_scaling:
            return res
        floor = [_run([py, "-c", "import numpy"], _env(integ))[0] for _ in range(rounds)]
        res["python_import_numpy_s"] = statistics.median(floor)
        old = _export_tree(baseline_rev, base) if baseline_rev else None
        for name, script in (("fourbar", FOURBAR), ("linkage-leg", LEG_FIRST)):
            new_w, new_d, old_w, old_d = [], [], [], []
            for _ in range(rounds):
                w, d = _run([py, "-c", script], _env(_fresh_cache(base, integ)))
                new_w.append(w)
                new_d.append(d)
                if old is not None:
                    w, d = _run([py, "-c", script], _env(_fresh_cache(base, None), old), cwd=old)
                    old_w.append(w)
                    old_d.append(d)
            entry = {"new_model_s": statistics.median(new_w), "all_s": new_w,
                     "parts": new_d[len(new_d) // 2],
                     "gcc_build_exported_c_s": _cc_build(name, base)}
            if old is not None:
                entry.update(baseline_new_model_s=statistics.median(old_w), baseline_all_s=old_w,
                             baseline_parts=old_d[len(old_d) // 2])
            res[name] = entry
        # warm process: bondleg simulate
        warm = _fresh_cache(base, integ)
        cmd = [py, "-m", "bondleg.cli", "simulate", "--model", "pendulum", "--t-end", "5",
               "--out", str(base / "p.csv")]
        _run(cmd, _env(warm))
        res["warm_simulate_pendulum_s"] = statistics.median(
            [_run(cmd, _env(warm))[0] for _ in range(max(rounds, 5))])
        # warm per simulation, Linkage Leg swing
        _run([py, "-c", LEG_FIRST], _env(warm))
        res["leg_swing_us"] = _run([py, "-c", LEG_WARM], _env(warm))[1]
        if old is not None:
            oc = _fresh_cache(base, None)
            _run([py, "-c", LEG_FIRST], _env(oc, old), cwd=old)
            res["baseline_leg_swing_us"] = _run([py, "-c", LEG_WARM], _env(oc, old), cwd=old)[1]
    finally:
        shutil.rmtree(base, ignore_errors=True)
    return res


def format_table(r) -> str:
    lines = [f"{'measurement (whole processes, median)':58s} {'value':>9s}  baseline"]
    ch = r.get("chains")
    if ch:
        targets = {"8": 2.0, "16": 4.0, "32": 15.0}
        lines.append("N-link chains, bondleg simulate --t-end 1 from an empty kernel cache "
                     "(integrators warm):")
        lines.append(f"  {'N':>3s} {'first result':>16s} {'derive':>7s} {'generate':>8s} "
                     f"{'compile':>7s} {'simulate':>8s} {'rhs':>9s}  C rhs, solve  (CPU s)")
        for n, e in ch.items():
            if n == "growth_exponent":
                continue
            p = e["parts"]["cpu"]
            tgt = f"  (target < {targets[n]:g} s)" if n in targets else ""
            lines.append(f"  {n:>3s} {e['first_result_cpu_s']:6.2f} ({e['first_result_s']:5.1f} "
                         f"wall) {p['derive']:6.2f}s {p['generate']:7.2f}s {p['compile']:6.2f}s "
                         f"{p['first_simulate']:7.2f}s {e['parts']['rhs_ns']:7.0f}ns  "
                         f"{e['parts']['c_rhs_kB']:.0f} kB, {e['parts']['solve']}{tgt}")
        g = ch["growth_exponent"]
        lines.append("  growth exponent (log-log fit over N): " + ", ".join(
            f"{k} {v:.2f}" for k, v in g.items() if k != "note"))
    if r.get("jansen"):
        lines.append(f"{'new Jansen linkage, nothing to first result (target < 3 s)':58s} "
                     f"{r['jansen']['first_result_cpu_s']:8.2f} s CPU "
                     f"({r['jansen']['first_result_s']:.2f} s wall)")
    if r.get("equations"):
        lines.append("bondleg equations (CPU s; from an empty cache / derivation cached; "
                     "target < 2 s):")
        for name, e in r["equations"].items():
            nopyc = (f", sources compiled {e['nopyc_cpu_s']:.2f} s CPU / "
                     f"{e['nopyc_wall_s']:.2f} s wall" if "nopyc_cpu_s" in e else "")
            lines.append(f"  {name:18s} {e['cpu_s']:6.2f} / {e['cached_cpu_s']:5.2f} s CPU  "
                         f"(wall {e['wall_s']:.2f} / {e['cached_wall_s']:.2f} s, load "
                         f"{e['load_average']}{nopyc})")
    if "fourbar" not in r:
        return "\n".join(lines)
    lines.append(f"{'integrators compiled once per installation':58s} "
                 f"{r['integrators_once_s']:8.1f} s")
    label = 'python -c "import numpy"'
    lines.append(f"{label:58s} {r['python_import_numpy_s']:8.2f} s")
    targets = {"fourbar": 3.0, "linkage-leg": 5.0}
    for name in ("fourbar", "linkage-leg"):
        e = r[name]
        base = (f"  old code {e['baseline_new_model_s']:.1f} s "
                f"({e['baseline_new_model_s'] / e['new_model_s']:.1f}x)"
                if "baseline_new_model_s" in e else "")
        lines.append(f"{'new ' + name + ', nothing to first result (target < %g s)' % targets[name]:58s} "
                     f"{e['new_model_s']:8.2f} s{base}; gcc builds its C in "
                     f"{e['gcc_build_exported_c_s']:.2f} s")
        p = e["parts"]
        lines.append(f"    import {p['import']:.2f}, derive {p['derive']:.2f}, compile_model "
                     f"{p['compile_model']:.2f}, first simulate {p['first_simulate']:.2f} s")
    lines.append(f"{'warm bondleg simulate --model pendulum (target < 1 s)':58s} "
                 f"{r['warm_simulate_pendulum_s']:8.2f} s")
    for tol, e in r["leg_swing_us"].items():
        old = r.get("baseline_leg_swing_us", {}).get(tol)
        sim = e["simulate"][0]
        ratio = f"  old code {old['simulate'][0]:.0f} us ({sim / old['simulate'][0]:.2f}x)" \
            if old else ""
        lines.append(f"{'Linkage Leg swing, simulate(), rtol ' + tol + ' (min)':58s} "
                     f"{sim:8.0f} us{ratio}")
        if "integrator_call" in e:
            ic = e["integrator_call"][0]
            lines.append(f"{'    the integrator call alone; wrapper overhead':58s} {ic:8.0f} us"
                         f"  {sim / ic:.2f}x")
        if "simulate_phase" in e:
            sp_ = e["simulate_phase"][0]
            label = '    leg.simulate_phase(3, "swing") (target < 1.2x simulate)'
            lines.append(f"{label:58s} {sp_:8.0f} us  {sp_ / sim:.2f}x")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_compile",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--baseline-rev", default=None,
                    help="a git revision to run the same scripts on (e.g. the code before "
                    "the integrators were compiled once)")
    ap.add_argument("--out", default="results/bench_compile.json")
    ap.add_argument("--chains", default="2,4,8,16,32",
                    help="chain lengths N of the scaling measurement (comma separated)")
    ap.add_argument("--only-scaling", action="store_true",
                    help="only the chains, Jansen and the equations (skip the rest)")
    ap.add_argument("--sections", default="chains,equations,jansen",
                    help="with --only-scaling: which of chains, equations, jansen to run")
    ap.add_argument("--only-equations", action="store_true",
                    help="only `bondleg equations` of every shipped model (--only-scaling "
                    "--sections equations); --update-committed then replaces only its entry "
                    "of benchmarks/scaling_results.json")
    ap.add_argument("--integrators-from", default=None,
                    help="a kernel cache whose compiled integrators to copy (skips the "
                    "once-per-installation compile)")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/compile_results.json")
    args = ap.parse_args(argv)
    if args.only_equations:
        args.only_scaling, args.sections = True, "equations"
    r = bench(args.rounds, args.baseline_rev,
              chains=tuple(int(c) for c in args.chains.split(",") if c.strip()),
              only_scaling=args.only_scaling,
              sections=tuple(x.strip() for x in args.sections.split(",")),
              integrators_from=args.integrators_from)
    from .run import _machine, write_results

    r["machine"] = _machine()
    r["date"] = time.strftime("%Y-%m-%d")
    sections = tuple(x.strip() for x in args.sections.split(","))
    committed = HERE / "scaling_results.json"
    if args.only_scaling and set(sections) != {"chains", "equations", "jansen"} \
            and args.update_committed and committed.exists():
        # some sections only: they replace their entries of the committed file, with when,
        # where and at what load they ran; the other entries stay
        import json

        merged = json.loads(committed.read_text())
        for sec in sections:
            merged[sec] = r[sec]
            merged[f"{sec}_run"] = {k: r[k] for k in ("date", "machine", "rounds",
                                                      "load_average_start", "load_average_end")}
        r = merged
    # the scaling section alone has its own committed file (the README quotes both)
    outs = write_results(r, args.out, "scaling_results.json" if args.only_scaling
                         else "compile_results.json", args.update_committed)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
