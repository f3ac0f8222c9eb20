"""``python -m benchmarks.run``: RHS and whole-simulation cost, compiled vs C vs lambdify.

For one model (default: the hand-written double pendulum, ``--model NAME`` for a
registry model) and in one process, side by side, in interleaved rounds (medians):

* RHS ns/call: the numba kernel in a compiled loop; the exported C (gcc -O3) in a
  C loop; the numba kernel called from Python; lambdify (numpy, cse) +
  ``numpy.linalg.solve`` called from Python.
* Whole simulation ms (Dormand-Prince 5(4), rtol 1e-8, atol 1e-10): the compiled
  numba integrator (``CompiledModel.simulate``); a C Dormand-Prince loop around the
  exported C (generated in :mod:`benchmarks.c_driver`, gcc -O3); scipy
  ``solve_ivp(RK45)`` with the lambdified RHS.
* Batch: B simulations through ``simulate_batch`` (prange) vs a Python loop.

Writes ``results/bench_run.json`` (or ``--out``; with machine and library
versions) and prints a table with the ratios; ``--update-committed`` also
rewrites the committed ``benchmarks/results.json``. Targets: numba within 1.2x
of the C loop, and >= 100x faster than lambdify + solve_ivp.
"""

from __future__ import annotations

import os

if __name__ == "__main__":
    # the lambdify baseline's numpy.linalg.solve must not leave OpenBLAS threads spinning
    # against the numba threads of the batch measurement (2 cores)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ctypes
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def _machine():
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cc = shutil.which("gcc") or shutil.which("cc")
    ccv = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.split("\n")[0] \
        if cc else "none"
    vers = {p: metadata.version(p) for p in ("numpy", "scipy", "sympy", "numba")}
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "cc": ccv, **vers}


def _build_c(system, workdir: Path):
    from codegen import export_c

    from .c_driver import driver_source

    files = export_c(system, workdir, name="bm")
    drv = workdir / "driver.c"
    drv.write_text(driver_source(files["prefix"], system.n_inputs))
    lib = workdir / "libbm.so"
    cc = shutil.which("gcc") or shutil.which("cc")
    subprocess.run([cc, "-O3", "-std=c99", "-shared", "-fPIC", "-o", str(lib),
                    str(files["source"]), str(drv), "-lm"], check=True)
    so = ctypes.CDLL(str(lib))
    D = ctypes.POINTER(ctypes.c_double)
    L = ctypes.POINTER(ctypes.c_long)
    so.bl_dopri.restype = ctypes.c_int
    so.bl_dopri.argtypes = [D, D, D, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                            ctypes.c_long, D, L, L]
    so.bl_rhs_loop.restype = ctypes.c_double
    so.bl_rhs_loop.argtypes = [ctypes.c_long, ctypes.c_double, D, D, D]
    return so


def _lambdified(system, p):
    import sympy as sp

    args = (system.t, *system.states, *system.inputs, *system.params)
    fM = sp.lambdify(args, system.M, "numpy", cse=True)
    fF = sp.lambdify(args, system.F, "numpy", cse=True)
    u0 = [0.0] * system.n_inputs
    pl = list(p)

    def f(t, x):
        a = (t, *x, *u0, *pl)
        return np.linalg.solve(np.asarray(fM(*a), dtype=float),
                               np.asarray(fF(*a), dtype=float).ravel())

    return f


def _time(fn, repeat=1):
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat


def bench(model_name="double_pendulum", rounds=7, t_end=10.0, n_rhs_loop=2_000_000,
          batch=256):
    """Run every measurement; returns the results dict (also written as JSON)."""
    from scipy.integrate import solve_ivp

    from codegen import compile_model

    from .models import get

    system = get(model_name)
    t0 = time.perf_counter()
    model = compile_model(system)
    p = model.default_params()
    n = model.n_states
    x0 = np.zeros(n)
    x0[: min(2, n)] = [1.2, -0.4][: min(2, n)]
    t_eval = np.linspace(0.0, t_end, 1001)
    rtol, atol = 1e-8, 1e-10
    from codegen import integrators

    K = integrators.module()
    kern = model._kern_for(False, False)
    u = np.zeros(max(model.n_inputs, 1))
    xd = np.empty(n)
    # warm up (jit or load from the cache)
    with __import__("codegen._jit", fromlist=["x"]).no_loop_vectorize():
        K.rhs_loop(kern, 10, 0.0, x0 + 0.1, u, p, xd)
    model.kernels.rhs(0.0, x0 + 0.1, u, p, xd)
    res = model.simulate(x0, t_eval, p=p, rtol=rtol, atol=atol)
    model.simulate_batch(np.tile(x0, (4, 1)), t_eval, p=p, rtol=rtol, atol=atol)
    compile_s = time.perf_counter() - t0
    assert res.success, res.message

    work = Path(tempfile.mkdtemp(prefix="bondleg_bench_"))
    so = _build_c(system, work)
    D = ctypes.POINTER(ctypes.c_double)
    xq = np.ascontiguousarray(x0 + 0.1)
    out_c = np.zeros((len(t_eval), n))
    nfev_c, nstep_c = ctypes.c_long(0), ctypes.c_long(0)

    def c_sim():
        st = so.bl_dopri(x0.ctypes.data_as(D), p.ctypes.data_as(D), t_eval.ctypes.data_as(D),
                         len(t_eval), rtol, atol, 10_000_000, out_c.ctypes.data_as(D),
                         ctypes.byref(nfev_c), ctypes.byref(nstep_c))
        assert st == 0, st

    c_sim()
    f_lam = _lambdified(system, p)

    def scipy_sim():
        return solve_ivp(f_lam, (0.0, t_end), x0, method="RK45", t_eval=t_eval, rtol=rtol,
                         atol=atol)

    ref = scipy_sim()
    agree_c = float(np.abs(out_c - res.x).max())
    agree_scipy = float(np.abs(ref.y.T - res.x).max())

    Xb = np.tile(x0, (batch, 1)) + np.linspace(0, 0.2, batch)[:, None]
    Pb = np.tile(p, (batch, 1))

    # the integrator kernel alone, with the arguments simulate() prepares
    prepared = model.prepare_run(t_eval, p=p, rtol=rtol, atol=atol, max_steps=10_000_000)
    prepared.x0[:] = x0

    def kernel_sim():
        prepared.fn(*prepared.args)

    kernel_sim()
    rows = {k: [] for k in ("rhs_numba_loop", "rhs_c_loop", "rhs_numba_from_python",
                            "rhs_lambdify", "sim_numba", "sim_numba_kernel", "sim_c",
                            "sim_scipy_lambdify",
                            "batch_prange", "batch_python_loop")}
    n_lam = 2000
    for _ in range(rounds):
        rows["rhs_numba_loop"].append(
            _time(lambda: K.rhs_loop(kern, n_rhs_loop, 0.0, xq, u, p, xd)) / n_rhs_loop * 1e9)
        rows["rhs_c_loop"].append(
            _time(lambda: so.bl_rhs_loop(n_rhs_loop, 0.0, xq.ctypes.data_as(D),
                                         p.ctypes.data_as(D), xd.ctypes.data_as(D)))
            / n_rhs_loop * 1e9)
        rows["rhs_numba_from_python"].append(
            _time(lambda: model.kernels.rhs(0.0, xq, u, p, xd), repeat=20000) * 1e9)
        rows["rhs_lambdify"].append(_time(lambda: f_lam(0.0, xq), repeat=n_lam) * 1e9)
        rows["sim_numba"].append(
            _time(lambda: model.simulate(x0, t_eval, p=p, rtol=rtol, atol=atol), 20) * 1e3)
        rows["sim_numba_kernel"].append(_time(kernel_sim, 20) * 1e3)
        rows["sim_c"].append(_time(c_sim, 20) * 1e3)
        rows["sim_scipy_lambdify"].append(_time(scipy_sim) * 1e3)
        rows["batch_prange"].append(
            _time(lambda: model.simulate_batch(Xb, t_eval, p=Pb, rtol=rtol, atol=atol)) * 1e3)
        rows["batch_python_loop"].append(
            _time(lambda: [model.simulate(Xb[b], t_eval, p=p, rtol=rtol, atol=atol)
                           for b in range(batch)]) * 1e3)
    med = {k: statistics.median(v) for k, v in rows.items()}
    ratios = {
        "rhs_numba_vs_c": med["rhs_numba_loop"] / med["rhs_c_loop"],
        "rhs_lambdify_vs_numba": med["rhs_lambdify"] / med["rhs_numba_loop"],
        "sim_numba_vs_c": med["sim_numba"] / med["sim_c"],
        "sim_numba_kernel_vs_c": med["sim_numba_kernel"] / med["sim_c"],
        "sim_scipy_lambdify_vs_numba": med["sim_scipy_lambdify"] / med["sim_numba"],
        "batch_speedup_prange": med["batch_python_loop"] / med["batch_prange"],
    }
    result = {
        "model": model_name,
        "machine": _machine(),
        "settings": {"t_end": t_end, "n_t_eval": len(t_eval), "rtol": rtol, "atol": atol,
                     "rounds": rounds, "rhs_loop_calls": n_rhs_loop, "batch": batch,
                     "factorisation": model.spec["factorisation"]},
        "counts": {"numba_n_rhs": res.n_rhs, "numba_n_steps": res.n_steps,
                   "c_n_rhs": int(nfev_c.value), "c_n_steps": int(nstep_c.value),
                   "scipy_nfev": int(ref.nfev)},
        "agreement": {"max_abs_numba_vs_c": agree_c, "max_abs_numba_vs_scipy": agree_scipy},
        "compile_or_load_s": compile_s,
        "median": med,
        "ratios": ratios,
        "targets": {"sim_numba_vs_c <= 1.2": ratios["sim_numba_vs_c"] <= 1.2,
                    "sim_scipy_lambdify_vs_numba >= 100":
                        ratios["sim_scipy_lambdify_vs_numba"] >= 100},
    }
    shutil.rmtree(work, ignore_errors=True)
    return result


def format_table(r) -> str:
    m, q = r["median"], r["ratios"]
    lines = [
        f"model {r['model']} ({r['settings']['factorisation']}), {r['machine']['cpu']}, "
        f"{r['machine']['cores']} cores",
        f"{'measurement':44s} {'value':>12s}  ratio",
        f"{'RHS, numba kernel in a compiled loop':44s} {m['rhs_numba_loop']:9.1f} ns  "
        f"{q['rhs_numba_vs_c']:.2f}x C",
        f"{'RHS, exported C (gcc -O3) in a C loop':44s} {m['rhs_c_loop']:9.1f} ns  1.00x C",
        f"{'RHS, numba kernel called from Python':44s} {m['rhs_numba_from_python']:9.1f} ns",
        f"{'RHS, lambdify + numpy.linalg.solve':44s} {m['rhs_lambdify']:9.0f} ns  "
        f"{q['rhs_lambdify_vs_numba']:.0f}x numba",
        f"{'simulation, numba CompiledModel.simulate()':44s} {m['sim_numba']:9.3f} ms  "
        f"{q['sim_numba_vs_c']:.2f}x C",
        f"{'simulation, numba integrate() kernel alone':44s} {m['sim_numba_kernel']:9.3f} ms  "
        f"{q['sim_numba_kernel_vs_c']:.2f}x C",
        f"{'simulation, C Dormand-Prince (gcc -O3)':44s} {m['sim_c']:9.3f} ms  1.00x C",
        f"{'simulation, solve_ivp RK45 + lambdify':44s} {m['sim_scipy_lambdify']:9.1f} ms  "
        f"{q['sim_scipy_lambdify_vs_numba']:.0f}x numba",
        f"{'batch of %d, simulate_batch (prange)' % r['settings']['batch']:44s} "
        f"{m['batch_prange']:9.1f} ms  {q['batch_speedup_prange']:.2f}x faster than a loop",
        f"{'batch of %d, Python loop of simulate' % r['settings']['batch']:44s} "
        f"{m['batch_python_loop']:9.1f} ms",
        f"evaluations: numba {r['counts']['numba_n_rhs']}, C {r['counts']['c_n_rhs']}, scipy "
        f"{r['counts']['scipy_nfev']}; max |numba - C| = {r['agreement']['max_abs_numba_vs_c']:.1e}",
        "targets: " + ", ".join(f"{k}: {'met' if v else 'MISSED'}"
                                for k, v in r["targets"].items()),
    ]
    return "\n".join(lines)


def write_results(r: dict, out, committed: str, update_committed: bool, indent: int = 1) -> list:
    """Write a benchmark's results as JSON to `out`, and to the committed
    ``benchmarks/<committed>`` only when asked (``--update-committed``); the paths written."""
    text = json.dumps(r, indent=indent) + "\n"
    outs = [Path(out)] + ([HERE / committed] if update_committed else [])
    for path in outs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return outs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="double_pendulum")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", default="results/bench_run.json",
                    help="where to write the results (default results/bench_run.json)")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/results.json")
    args = ap.parse_args(argv)
    r = bench(args.model, rounds=args.rounds)
    outs = write_results(r, args.out, "results.json", args.update_committed, indent=2)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
