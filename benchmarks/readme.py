"""``python -m benchmarks.readme``: the README's performance table, from the committed results.

The README quotes these lines verbatim (``tests/docs/test_readme.py`` checks it), so its
numbers are always those of the committed ``benchmarks/*.json`` files, which
``make bench -- --update-committed`` (each benchmark's ``--update-committed``) rewrites on
purpose. Missing result files are left out of the table.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

HERE = Path(__file__).parent


def _load(name):
    path = HERE / name
    return json.loads(path.read_text()) if path.is_file() else None


def _ms(s):
    return f"{s * 1e3:.3g} ms"


def performance_lines() -> list:
    """The rows of the README's performance table (markdown), and its heading line."""
    rows = []
    run = _load("results.json")
    comp = _load("compile_results.json")
    sweep = _load("sweep_results.json")
    mj = _load("mujoco_results.json")
    fmu = _load("fmu_results.json")
    scale = _load("scaling_results.json")
    meta = run or comp or {}
    m = meta.get("machine", {})
    # the committed files were measured at different times, on the machines the project had
    # then: the heading says so; each file records its own machine (and date, where it has one)
    dates, cpus = [], set()
    for name in sorted(p.name for p in HERE.glob("*results*.json")):
        d = _load(name) or {}
        mach = d.get("machine")
        cpu = mach.get("cpu") if isinstance(mach, dict) else None
        if cpu and cpu != platform.machine():
            cpus.add(cpu)
        if isinstance(d.get("date"), str):
            dates.append(d["date"][:10])
    span = (f"dated runs {min(dates)} to {max(dates)}" if dates and min(dates) != max(dates)
            else (dates[0] if dates else "one run"))
    rows.append(f"Measured on {m.get('cores', '?')} cores, Python {m.get('python', '?')}, "
                f"numba {m.get('numba', '?')}, {span}, CPUs "
                f"{' and '.join(sorted(cpus)) or 'of this machine'} (each committed file under "
                f"benchmarks/ records its machine and, where it has one, its date):")
    rows.append("| measurement | bondleg | baseline | ratio |")
    rows.append("|---|---|---|---|")
    if run:
        md, r = run["median"], run["ratios"]
        rows.append(f"| double pendulum, 10 s at rtol 1e-8, whole simulation | "
                    f"{md['sim_numba']:.3g} ms | C Dormand-Prince loop, gcc -O3: "
                    f"{md['sim_c']:.3g} ms | {r['sim_numba_vs_c']:.2f}x |")
        rows.append(f"| the same, scipy `solve_ivp` on a lambdified right-hand side | "
                    f"{md['sim_numba']:.3g} ms | {md['sim_scipy_lambdify']:.3g} ms | "
                    f"{r['sim_scipy_lambdify_vs_numba']:.0f}x faster |")
        rows.append(f"| one right-hand side in a compiled loop | {md['rhs_numba_loop']:.3g} ns | "
                    f"gcc -O3: {md['rhs_c_loop']:.3g} ns | {r['rhs_numba_vs_c']:.2f}x |")
    if sweep:
        cs, rb = sweep["compiled_sweep"], sweep["rebuild_per_subset"]
        rows.append(f"| step 1 of the study, {cs['simulations']} simulations, warm | "
                    f"{cs['median_s']:.3g} s | rebuilding, deriving and lambdifying per subset: "
                    f"{rb['extrapolated_762_s']:.0f} s | {sweep['ratio']:.0f}x faster |")
    cli = _load("sweep_cli_results.json")
    if cli:
        mc = cli.get("machine", {})
        load = (f", load average {mc['load_start'][0]:.1f} at the start, {mc['load_end'][0]:.1f} "
                "at the end" if "load_start" in mc and "load_end" in mc else "")
        rows.append(f"| `bondleg sweep` of {cli['runs']:,} Linkage Leg swings (LHS over kp, kd), "
                    f"whole process, table written (target <= 1.5x{load}) | "
                    f"{cli['bondleg_sweep_s']:.3g} s"
                    f" | `simulate_batch` of the same runs, warm: {cli['simulate_batch_s']:.3g} s | "
                    f"{cli['ratio']:.2f}x |")
    warm = _load("warmup_results.json")
    if warm:
        w = warm["warmup"]
        two, one = w["two_processes"], w["one_process"]
        before = w.get("baseline")
        sp = warm.get("two_processes_split")
        loads = ", ".join(str(x["load_before"]) for x in two["runs"])
        idle = (f"the main process {sp['main_cpu_s']:.1f} s CPU + {sp['main_waited_s']:.1f} s "
                "waiting for the second (the wall time on an idle machine); " if sp else "")
        rows.append(
            "| `bondleg warmup`: the integrators compiled once per installation, empty cache "
            f"(target < 30 s wall on 2 cores) | two processes: {idle}{two['wall_s']:.1f} s wall "
            f"at load {loads}, {two['cpu_s']:.1f} s CPU in all | one process: "
            f"{one['wall_s']:.1f} s wall, {one['cpu_s']:.1f} s CPU"
            + (f"; before: {before['wall_s']:.1f} s wall, {before['cpu_s']:.1f} s CPU | "
               f"{before['cpu_s'] / one['cpu_s']:.2f}x less CPU in one process |"
               if before else " | |"))
    elif comp:
        rows.append(f"| integrators, compiled once per installation | "
                    f"{comp['integrators_once_s']:.0f} s | | |")
    if comp:
        for name, target in (("fourbar", 3.0), ("linkage-leg", 5.0)):
            e = comp[name]
            rows.append(f"| new {name}, nothing to its first result (target < {target:g} s) | "
                        f"{e['new_model_s']:.2f} s | gcc building its exported C: "
                        f"{e['gcc_build_exported_c_s']:.2f} s | |")
        rows.append(f"| warm `bondleg simulate --model pendulum --t-end 5 --out p.csv` "
                    f"(target < 1 s) | "
                    f"{comp['warm_simulate_pendulum_s']:.2f} s | `python -c \"import numpy\"`: "
                    f"{comp['python_import_numpy_s']:.2f} s | |")
        for tol, e in comp.get("leg_swing_us", {}).items():
            sim = e["simulate"][0]
            ic = e.get("integrator_call", [None])[0]
            extra = f"its integrator call alone: {ic:.0f} us" if ic else ""
            ratio = f"{sim / ic:.2f}x" if ic else ""
            rows.append(f"| Linkage Leg swing, `CompiledModel.simulate`, rtol {float(tol):.0e} | "
                        f"{sim:.0f} us | {extra} | {ratio} |")
            if "simulate_phase" in e:
                sp_ = e["simulate_phase"][0]
                rows.append(f"| Linkage Leg swing, `leg.simulate_phase(3, \"swing\")`, rtol "
                            f"{float(tol):.0e} (target < 1.2x `simulate`) | {sp_:.0f} us | "
                            f"`CompiledModel.simulate`: {sim:.0f} us | {sp_ / sim:.2f}x |")
    if scale:
        targets = {"8": 2.0, "16": 4.0, "32": 15.0}
        run = scale.get("chains_run", scale)  # a run of some sections records its own load
        load = (f"load {run.get('load_average_start', '?')} on {m.get('cores', '?')} cores, "
                f"{run.get('date', scale.get('date', '?'))}")
        for n, e in scale["chains"].items():
            if n == "growth_exponent" or n not in targets:
                continue
            p = e["parts"]["cpu"]
            rows.append(f"| planar {n}-link chain, new model file to its first result, CPU "
                        f"(target < {targets[n]:g} s) | {e['first_result_cpu_s']:.2f} s "
                        f"({e['first_result_s']:.1f} s wall, {load}) | derive "
                        f"{p['derive']:.2f} s, generate {p['generate']:.2f} s, compile "
                        f"{p['compile']:.2f} s ({e['parts']['c_rhs_kB']:.0f} kB of C) | |")
        g = scale["chains"]["growth_exponent"]
        rows.append(f"| chains N = {', '.join(k for k in scale['chains'] if k != 'growth_exponent')}"
                    f": growth exponent of derive / generate / compile (CPU) | {g['derive']:.2f} / "
                    f"{g['generate']:.2f} / {g['compile']:.2f} | target at most 2 | |")
        if "jansen" in scale:
            j = scale["jansen"]
            rows.append(f"| Jansen's linkage, new model to its first result, CPU (target < 3 s) | "
                        f"{j['first_result_cpu_s']:.2f} s ({j['first_result_s']:.1f} s wall) | | |")
        eq = scale.get("equations")
        if eq and all("nopyc_cpu_s" in e for e in eq.values()):
            name, cold = max(eq.items(), key=lambda kv: kv[1]["cpu_s"])
            wname, wall = max(eq.items(), key=lambda kv: kv[1]["wall_s"])
            cname, cached = max(eq.items(), key=lambda kv: kv[1]["cached_cpu_s"])
            nname, nopyc = max(eq.items(), key=lambda kv: kv[1]["nopyc_cpu_s"])
            run = scale.get("equations_run", {})
            load = run.get("load_average_start")
            rows.append(f"| `bondleg equations` of every shipped model from an empty cache, the "
                        f"slowest, CPU (target < 2 s) | {cold['cpu_s']:.2f} s ({name}; the "
                        f"slowest wall {wall['wall_s']:.2f} s, {wname}, load "
                        f"{wall['load_average']}{'' if load is None else f', {load} at the start'})"
                        f" | derivation cached: {cached['cached_cpu_s']:.2f} s ({cname}); each "
                        f"process compiling the sources (no bytecode): {nopyc['nopyc_cpu_s']:.2f} s "
                        f"({nname}) | |")
        elif eq:
            name, worst = max(eq.items(), key=lambda kv: kv[1]["cached_cpu_s"])
            cold = max(eq.items(), key=lambda kv: kv[1]["cpu_s"])
            rows.append(f"| `bondleg equations` of every shipped model, the slowest, CPU, "
                        f"derivation cached (target < 2 s) | {worst['cached_cpu_s']:.2f} s "
                        f"({name}) | from an empty cache: {cold[1]['cpu_s']:.2f} s ({cold[0]}) "
                        f"| |")
    calls = _load("calls_results.json")
    if calls:
        c = calls["calls"]["t_end 0.01, 2 points"]
        b = calls.get("baseline", {}).get("calls", {}).get("t_end 0.01, 2 points")
        rows.append(f"| one `CompiledModel.simulate` call above the compiled driver (double "
                    f"pendulum, t_end 0.01; CPU, load {calls['load_average']['start'][0]:.1f}; "
                    f"target <= 5 us) | {c['overhead_simulate_us']:.1f} us | the driver call "
                    f"alone: {c['us_median']['driver']:.1f} us"
                    + (f"; before: {b['overhead_simulate_us']:.1f} us above it" if b else "")
                    + f" | {c['simulate_over_driver']:.2f}x the driver |")
    if mj:
        rows.extend(mujoco_rows(mj))
    gait = _load("gait_results.json")
    if gait:
        st, fp, mp = gait["stride"]["us"], gait["fixed_point"], gait["map"]
        batch = gait["stride"].get("batch", 1024)
        rows.append(f"| one SLIP stride (apex to apex, rtol 1e-8), CPU per run in a batch of "
                    f"{batch} (target < 20 us) | {st['batch_cpu']:.1f} us | scipy `solve_ivp` "
                    f"runner: {st['scipy']:.0f} us | {gait['stride']['speedup_vs_scipy']:.0f}x "
                    f"faster |")
        rows.append(f"| the same stride, one prepared call (target < 20 us) / one "
                    f"`HybridStride` row (CPU) | {st['prepared']:.1f} us / "
                    f"{st['hybrid_stride']:.1f} us | | |")
        rows.append(f"| SLIP fixed point with its multipliers, rtol 1e-10, CPU (target < 5 ms) | "
                    f"{fp['ms']['cpu']:.2f} ms | the same Newton on the scipy runner's strides: "
                    f"{fp['ms']['scipy_cpu']:.0f} ms | {fp['speedup_vs_scipy']:.0f}x faster |")
        if "variational_cpu" in fp["ms"]:
            rows.append(f"| the same, multipliers from the compiled stride Jacobian "
                        f"(`--multipliers variational`; multiplier error "
                        f"{fp['multiplier_error_variational']:.0e}, differences "
                        f"{fp['multiplier_error']:.0e}) | {fp['ms']['variational_cpu']:.2f} ms "
                        f"| | |")
        w = next(k for k in mp if k.startswith("workers_"))
        rows.append(f"| SLIP stability map, {mp['n']} x {mp['n']} cells over (k, alpha), "
                    f"{w.split('_')[1]} worker processes (target < 60 s) | "
                    f"{mp[w]['wall_s']:.1f} s | in one process: {mp['in_process']['wall_s']:.1f} s"
                    f" | |")
    der = _load("derivs_results.json")
    if der:
        rows.extend(derivative_rows(der))
    if fmu:
        leg = fmu["models"]["linkage-leg"]
        rows.append(f"| Linkage Leg FMU (ME and CS): size, `export_fmu` time | "
                    f"{leg['fmu_bytes'] / 1000:.1f} kB, {leg['export_fmu_s']:.1f} s | | |")
    return rows


def _faster(r):
    return f"{r:.2f}x faster" if r >= 1 else f"{1 / r:.2f}x slower"


def derivative_rows(der) -> list:
    """The rows of ``benchmarks/bench_derivs.py`` (CPU times)."""
    rows = []
    jc = der["jacobian_cost"]
    ph, v = max(jc["phases"].items(), key=lambda kv: kv[1]["jac_vs_rhs"])
    rows.append(f"| Linkage Leg `dxdot/dx` ({jc['n_states']} x {jc['n_states']}), one evaluation, "
                f"{ph} states (target <= 3 rhs) | {v['jac_ns']:.0f} ns | one right-hand side: "
                f"{v['rhs_ns']:.0f} ns (differences: {v['forward_differences_vs_rhs']}) | "
                f"{v['jac_vs_rhs']:.1f}x |")
    se = der["sensitivities"]
    for tol, c in se["cells"].items():
        also = ""
        if "all" in c:
            also = (f"; sensitivities error-controlled too: {c['all']['sens_us']:.0f} us "
                    f"({c['all']['ratio']:.1f}x)")
        rows.append(f"| Linkage Leg swing with sensitivities to {len(se['params'])} parameters, "
                    f"rtol {float(tol):.0e} (target <= 4x) | {c['sens_us']:.0f} us | the plain "
                    f"run: {c['plain_us']:.0f} us; forward differences: "
                    f"{c['forward_differences_us']:.0f} us{also} | {c['ratio']:.1f}x |")
    im = der["implicit"]
    n = sum(g["n"] for g in im["groups"])
    for key, t in im["totals"].items():
        meth, tol = key.split()
        label = {"radau5": "Radau IIA 5", "rosenbrock23": "Rosenbrock 2(3)"}.get(meth, meth)
        rows.append(f"| {label}, {n} stiff leg stances, rtol {float(tol):.0e}, analytic Jacobian "
                    f"(target 2x faster) | {t['analytic'] * 1e3:.0f} ms | finite differences: "
                    f"{t['fd'] * 1e3:.0f} ms | {_faster(t['speedup'])} |")
    st = der.get("stride")
    if st:
        a, d = st["stride_jacobian"], st["differences"]
        if "multiplier_rel_err" in a:
            rows.append(f"| SLIP apex fixed point with the compiled stride Jacobian (multiplier "
                        f"error {a['multiplier_rel_err']:.0e}) | {a['newton_ms']:.1f} ms | "
                        f"gaits' differences of strides (error {d['multiplier_rel_err']:.0e}): "
                        f"{d['newton_ms']:.1f} ms | {_faster(d['newton_ms'] / a['newton_ms'])} |")
        else:
            rows.append(f"| SLIP apex fixed point with the compiled stride Jacobian | "
                        f"{a['newton_ms']:.1f} ms | gaits' differences of strides: "
                        f"{d['newton_ms']:.1f} ms | {_faster(d['newton_ms'] / a['newton_ms'])} |")
    return rows


def main() -> int:
    print("\n".join(performance_lines()))
    return 0



def _us(v: float) -> str:
    return f"{v:.0f} us" if v < 1e3 else f"{v / 1e3:.3g} ms"


def mujoco_rows(mj: dict) -> list:
    """The MuJoCo comparison's rows (benchmarks/bench_mujoco.py), one per model, target, kind."""
    rows = []
    labels = {"leg": ("Linkage Leg swing", "hip and knee"), "jansen": ("Jansen's linkage, 2 s",
                                                                       "crank")}
    for name, r in mj.get("models", {}).items():
        what, angles = labels.get(name, (name, "angles"))
        for tol, c in r.get("cells", {}).items():
            t = c["times_us"]
            for kind, label in (("single", "single run"),
                                ("batch", "batch of 256, 2 threads, per run")):
                mt = (min(t["mujoco_single"], t["mujoco_single_python_loop"]) if kind == "single"
                      else t["mujoco_batch"])
                m = c[f"mujoco_{kind}"]
                rows.append(
                    f"| {what}, {angles} within {float(tol):g} rad of the reference, {label} | "
                    f"{_us(t[f'bondleg_{kind}'])} | MuJoCo {mj.get('mujoco_version', '')} RK4, "
                    f"solref {r['solref_steps']} dt, {m['n_steps']} steps: {_us(mt)} | "
                    f"{c[f'speedup_{kind}']:.1f}x faster |")
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
