"""``python -m benchmarks.readme``: the README's performance table, from the committed results.

The README quotes these lines verbatim (``tests/docs/test_readme.py`` checks it), so its
numbers are always those of the committed ``benchmarks/*.json`` files, which
``make bench -- --update-committed`` (each benchmark's ``--update-committed``) rewrites on
purpose. Missing result files are left out of the table.
"""

from __future__ import annotations

import json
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
    date = (comp or {}).get("date") or meta.get("date", "")
    rows.append(f"Measured on {m.get('cpu', 'this machine')}, {m.get('cores', '?')} cores, "
                f"Python {m.get('python', '?')}, numba {m.get('numba', '?')}"
                + (f", {date}" if date else "") + ":")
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
    if comp:
        rows.append(f"| integrators, compiled once per installation | "
                    f"{comp['integrators_once_s']:.0f} s | | |")
        for name, target in (("fourbar", 3.0), ("linkage-leg", 5.0)):
            e = comp[name]
            rows.append(f"| new {name}, nothing to its first result (target < {target:g} s) | "
                        f"{e['new_model_s']:.2f} s | gcc building its exported C: "
                        f"{e['gcc_build_exported_c_s']:.2f} s | |")
        rows.append(f"| warm `bondleg simulate --model pendulum --t-end 5` (target < 1 s) | "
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
        for n, e in scale["chains"].items():
            if n == "growth_exponent" or n not in targets:
                continue
            p = e["parts"]
            rows.append(f"| planar {n}-link chain, new model file to its first result (target "
                        f"< {targets[n]:g} s) | {e['first_result_s']:.2f} s | derive "
                        f"{p['derive']:.2f} s, generate {p['generate']:.2f} s, compile "
                        f"{p['compile']:.2f} s ({p['c_rhs_kB']:.0f} kB of C) | |")
        g = scale["chains"]["growth_exponent"]
        rows.append(f"| chains N = {', '.join(k for k in scale['chains'] if k != 'growth_exponent')}"
                    f": growth exponent of derive / generate / compile | {g['derive']:.2f} / "
                    f"{g['generate']:.2f} / {g['compile']:.2f} | target at most 2 | |")
        rows.append(f"| Jansen's linkage, new model to its first result (target < 3 s) | "
                    f"{scale['jansen']['first_result_s']:.2f} s | | |")
        name, worst = max(scale["equations_s"].items(), key=lambda kv: kv[1])
        rows.append(f"| `bondleg equations` of every shipped model, the slowest (target < 2 s) | "
                    f"{worst:.2f} s ({name}) | | |")
    if mj:
        for tol, c in mj["cells"].items():
            t = c["times_us"]
            for kind, label in (("single", "single run"), ("batch", "batch of 256, 2 threads, per run")):
                dt = c[f"mujoco_{kind}"]["dt"]
                rows.append(
                    f"| Linkage Leg swing within {float(tol):g} rad of the reference, {label} | "
                    f"{t[f'bondleg_{kind}']:.0f} us | MuJoCo {mj.get('mujoco_version', '')} RK4, "
                    f"dt {dt:.3g} s: {t[f'mujoco_{kind}']:.0f} us | "
                    f"{t[f'mujoco_{kind}'] / t[f'bondleg_{kind}']:.1f}x faster |")
    gait = _load("gait_results.json")
    if gait:
        st, fp, mp = gait["stride"]["us"], gait["fixed_point"], gait["map"]
        rows.append(f"| one SLIP stride (apex to apex, rtol 1e-8), CPU per run in a batch of "
                    f"1024 (target < 20 us) | {st['batch_cpu']:.1f} us | scipy `solve_ivp` "
                    f"runner: {st['scipy']:.0f} us | {gait['stride']['speedup_vs_scipy']:.0f}x "
                    f"faster |")
        rows.append(f"| the same stride, one prepared call / one `HybridStride` row (CPU) | "
                    f"{st['prepared']:.1f} us / {st['hybrid_stride']:.1f} us | | |")
        rows.append(f"| SLIP fixed point with its multipliers, rtol 1e-10, CPU (target < 5 ms) | "
                    f"{fp['ms']['cpu']:.2f} ms | the same Newton on the scipy runner's strides: "
                    f"{fp['ms']['scipy_cpu']:.0f} ms | {fp['speedup_vs_scipy']:.0f}x faster |")
        w = next(k for k in mp if k.startswith("workers_"))
        rows.append(f"| SLIP stability map, {mp['n']} x {mp['n']} cells over (k, alpha), "
                    f"{w.split('_')[1]} worker processes (target < 60 s) | "
                    f"{mp[w]['wall_s']:.1f} s | in one process: {mp['in_process']['wall_s']:.1f} s"
                    f" | |")
    if fmu:
        leg = fmu["models"]["linkage-leg"]
        rows.append(f"| Linkage Leg FMU (ME and CS): size, `export_fmu` time | "
                    f"{leg['fmu_bytes'] / 1000:.1f} kB, {leg['export_fmu_s']:.1f} s | | |")
    return rows


def main() -> int:
    print("\n".join(performance_lines()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
