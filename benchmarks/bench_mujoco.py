"""``python -m benchmarks.bench_mujoco``: the Linkage Leg swing and Jansen's linkage against MuJoCo.

The peer a roboticist would pick instead of bondleg is MuJoCo. This benchmark builds the
same mechanisms in MuJoCo (MJCF generated here from the same parameter values), checks
that they are the same mechanisms, and times both simulators at the same accuracy. It
needs the optional ``bench`` extra (``pip install -e '.[bench]'``) and skips with a
message without it.

The two comparisons (``--models leg,jansen``, both by default):

* ``leg``: the swing phase of case 3 of the Linkage Leg, 0.63 s, hip and knee angles
  (:mod:`benchmarks.mujoco_leg`: a four-bar closed by one ``connect``, solref 10 dt);
* ``jansen``: Theo Jansen's linkage of ``leg_models/examples/jansen.toml`` from rest,
  2 s, the crank angle (:mod:`benchmarks.mujoco_jansen`: 7 hinges, 3 ``connect``
  equalities, solref 1 dt with refsafe off).

MuJoCo is set up as its experts would: RK4, the loops' equalities made rigid with the time
constant tuned per model (:func:`solref_scan` records the search), the torque laws as
actuators with affine bias (evaluated at every RK4 stage), the unused pipeline stages
disabled, ``mujoco.rollout`` (C loop, recorded states) for single runs and batches.
bondleg: ``CompiledModel.simulate`` with the model's parameters and initial state, output
on a 1 ms grid, ``atol = rtol`` (the states are O(1) in SI units); batches through
``simulate_batch`` (numba threads).

Accuracy is the largest error of the compared angles over the run (rad) against an
independent reference (the leg: ``tests/reference/leg_mechanics.py``, Kane's equations;
Jansen: the Lagrangian of ``tests/mechanisms/reference.py``; both scipy DOP853 at rtol
1e-12), at MuJoCo's steps and at bondleg's 1 ms output grid. Steps, per model:

1. **Same mechanism**: MuJoCo at small steps must converge to the reference (below 1e-5
   rad at the smallest); bondleg at rtol 1e-12 is compared too. Otherwise the benchmark
   stops and reports no speed ratio.
2. For each target (1e-3, 1e-5 rad): MuJoCo's largest step ``dt = t_end / n`` (smallest
   ``n``) and bondleg's loosest ``rtol`` (on ``10^(-k/8)``) that meet it, each also met at
   the next two finer settings.
3. Timings, best of ``--rounds`` rounds (bondleg and MuJoCo interleaved): single runs, and
   batches of 256 runs from a 16 x 16 grid of initial states on ``--threads`` threads. The
   batch settings meet the target on the grid's corners and the nominal state.

The speed-up is MuJoCo's time over bondleg's (above 1: bondleg is faster); MuJoCo's single
run is the faster of ``rollout`` and a Python loop of ``mj_step``. Also reported, as
context: MuJoCo constrained to deliver the 1 ms output grid (its step must divide 1 ms);
bondleg reporting only at MuJoCo's steps (the same output points); bondleg writing into
buffers made once (``prepare_run(...).run_into``, ``prepare_batch(...).run``), as
MuJoCo's rollout writes into its preallocated array; the errors of the timed batches at
the grid's corners; the load average.

Writes ``results/bench_mujoco.json`` (or ``--out``; ``--update-committed`` also the
committed ``benchmarks/mujoco_results.json``) and prints a table.
"""

from __future__ import annotations

import os

if __name__ == "__main__":
    # numba's thread count is fixed when numba is first imported
    import sys as _sys

    _n = "2"
    for _i, _a in enumerate(_sys.argv):
        if _a == "--threads" and _i + 1 < len(_sys.argv):
            _n = _sys.argv[_i + 1]
        elif _a.startswith("--threads="):
            _n = _a.split("=", 1)[1]
    os.environ["NUMBA_NUM_THREADS"] = _n
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from .mujoco_leg import (  # noqa: F401 - the leg's names, as the tests and users know them
    GRID_DT,
    LegCase,
    MuJoCoLeg,
    Reference,
    Swing,
    _angles,
    leg_mjcf,
    swing_problem,
)

HERE = Path(__file__).parent

#: accuracy targets (max compared-angle error over the run, rad)
TARGETS = (1e-3, 1e-5)
#: the model must converge below this at the finest validation step, or no ratio is reported
SAME_MODEL_RAD = 1e-5
#: the models compared, by name
MODELS = ("leg", "jansen")
#: the time constants (in steps) the solref scan tries; 1 runs with refsafe off
SOLREF_SCAN = (1, 2, 5, 10, 20)


def make_case(name: str):
    """The comparison `name` (``leg`` or ``jansen``)."""
    if name == "leg":
        return LegCase(3)
    if name == "jansen":
        from .mujoco_jansen import JansenCase

        return JansenCase()
    raise ValueError(f"bench_mujoco: no model {name!r}; models: {', '.join(MODELS)}")


# ----------------------------------------------------------------------------------------------
# Errors and the searches
# ----------------------------------------------------------------------------------------------
def _starts(case, batch: bool) -> np.ndarray:
    """The states accuracy is checked from: the nominal one, and for a batch its corners too."""
    if not batch:
        return case.x0[None]
    return np.vstack([case.x0[None], case.batch_x0[list(case.check_rows)]])


def angle_error(case, X, t, A) -> float:
    """Largest |angle - reference| over the runs from `X`; `A` (B, len(t), k)."""
    err = 0.0
    for b, x in enumerate(X):
        e = np.abs(A[b] - case.ref_angles(x, t))
        err = max(err, float(e.max()) if np.all(np.isfinite(e)) else math.inf)
    return err


def mujoco_error(case, n_steps: int, batch=False, tuned=True, **kw) -> tuple:
    """(max angle error at MuJoCo's steps, loop gap), from the nominal state or a batch's."""
    sim = case.mujoco(n_steps, tuned, **kw)
    X = _starts(case, batch)
    out = sim.rollout(sim.states(X))
    return angle_error(case, X, sim.times(), sim.compared(out)), sim.loop_gap(out)


def bondleg_error(case, rtol: float, batch=False, grid=None) -> tuple:
    """(max angle error on `grid` (default the 1 ms grid), n_rhs of the nominal run)."""
    X = _starts(case, batch)
    grid = case.grid if grid is None else grid
    err, n_rhs = 0.0, 0
    for x in X:
        r = case.cm.simulate(x, grid, case.p, events=False, rtol=rtol, atol=rtol)
        if r.status != 0:
            return math.inf, r.n_rhs
        err = max(err, angle_error(case, [x], grid, case.bondleg_angles(r.x)[None]))
        n_rhs = n_rhs or r.n_rhs
    return err, n_rhs


def largest_step(case, target, batch=False, n_max=200_000, **kw) -> dict:
    """MuJoCo's largest ``dt = t_end / n`` meeting `target` (and at n + 1, n + 2).

    Doubling from n = 2 to the first n that meets it, bisection below it to the smallest
    n that does, then up by one until n + 1 and n + 2 meet it too.
    """
    errs: dict = {}

    def e(n):
        if n not in errs:
            errs[n] = mujoco_error(case, n, batch, **kw)[0]
        return errs[n]

    hi = 2
    while e(hi) > target:
        hi *= 2
        if hi > n_max:
            raise RuntimeError(f"MuJoCo did not reach {target:g} rad with up to {n_max} steps")
    lo = max(hi // 2, 1)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if e(mid) <= target:
            hi = mid
        else:
            lo = mid
    n = hi
    while not (e(n) <= target and e(n + 1) <= target and e(n + 2) <= target):
        n += 1
        if n > n_max:
            raise RuntimeError(f"MuJoCo did not reach {target:g} rad with up to {n_max} steps")
    return {"n_steps": n, "dt": case.t_end / n, "error": e(n)}


def loosest_rtol(case, target, batch=False) -> dict:
    """bondleg's loosest ``rtol = 10^(-k/8)`` meeting `target` (and at the next two tighter)."""
    errs: dict = {}

    def e(k):
        if k not in errs:
            errs[k] = bondleg_error(case, 10 ** (-k / 8), batch)
        return errs[k][0]

    for k in range(8, 97):
        if e(k) <= target and e(k + 1) <= target and e(k + 2) <= target:
            return {"rtol": 10 ** (-k / 8), "atol": 10 ** (-k / 8), "error": e(k),
                    "n_rhs": errs[k][1]}
    raise RuntimeError(f"bondleg did not reach {target:g} rad with rtol down to 1e-12")


def solref_scan(case, target=1e-5, steps=SOLREF_SCAN) -> dict:
    """MuJoCo's largest step at `target` for each connect time constant (in steps).

    The tuning an expert does: 1 step runs with ``refsafe`` off (on, MuJoCo raises it to
    2); the model's own setting is the one the comparison uses.
    """
    out = {}
    for k in steps:
        kw = {"solref_steps": k}
        if case.name == "jansen":
            kw["refsafe"] = k >= 2
        elif k < 2:
            continue  # the leg's MJCF keeps refsafe on (10 steps are its best)
        try:
            out[str(k)] = largest_step(case, target, **kw)["n_steps"]
        except RuntimeError as err:
            out[str(k)] = str(err)
    return out


# ----------------------------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------------------------
def _best(rows: dict, key: str, fn, inner: int) -> None:
    """Append the mean time (us) of `inner` calls of `fn` to ``rows[key]``."""
    t0 = time.perf_counter()
    for _ in range(inner):
        fn()
    rows.setdefault(key, []).append((time.perf_counter() - t0) / inner * 1e6)


def _inner(fn, budget_s=0.05) -> int:
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    return max(1, min(2000, int(budget_s / one)))


def _bondleg_calls(case, c) -> dict:
    """The timed bondleg calls of one target's settings."""
    cm, x0, grid, p, X0 = case.cm, case.x0, case.grid, case.p, case.batch_x0
    rt, rb = c["bondleg_single"]["rtol"], c["bondleg_batch"]["rtol"]
    te_mj = np.linspace(0.0, case.t_end, c["mujoco_single"]["n_steps"] + 1)
    calls = {
        "bondleg_single": lambda: cm.simulate(x0, grid, p, events=False, rtol=rt, atol=rt),
        # output only where MuJoCo's single run has its states
        "bondleg_single_at_mujoco_steps": lambda: cm.simulate(x0, te_mj, p, events=False,
                                                              rtol=rt, atol=rt),
        "bondleg_batch": lambda: cm.simulate_batch(X0, grid, p, events=False, rtol=rb, atol=rb),
    }
    # the thinnest calls, writing into buffers made once as MuJoCo's rollout writes into its
    # preallocated array (context: the headline is simulate / simulate_batch)
    run = cm.prepare_run(grid, p, events=False, rtol=rt, atol=rt)
    if run.run_into(x0) != 0 or not np.array_equal(run.x, calls["bondleg_single"]().x):
        raise RuntimeError("the prepared run differs from simulate")
    pb = cm.prepare_batch(grid, rows=len(X0), events=False, rtol=rb, atol=rb)
    PB = np.ascontiguousarray(np.broadcast_to(p, (len(X0), len(p))))
    if not np.array_equal(pb.run(X0, PB)["out_x"], calls["bondleg_batch"]().x):
        raise RuntimeError("the prepared batch differs from simulate_batch")
    calls["bondleg_single_prepared"] = lambda: run.run_into(x0)
    calls["bondleg_batch_prepared"] = lambda: pb.run(X0, PB)
    calls.update(case.extra_calls(rt))
    return calls


def _mujoco_calls(case, c, runner, threads) -> tuple:
    """The timed MuJoCo calls of one target's settings, and the batch's simulator."""
    import mujoco

    sl = case.mujoco(c["mujoco_single"]["n_steps"])
    s0 = sl.state(case.x0)
    out1 = np.empty((1, sl.n_steps, sl.nstate))
    rec = np.empty((sl.n_steps, sl.model.nq))
    bl = case.mujoco(c["mujoco_batch"]["n_steps"])
    S0 = bl.states(case.batch_x0)
    outb = np.empty((len(S0), bl.n_steps, bl.nstate))
    datas = [mujoco.MjData(bl.model) for _ in range(threads)]
    gl = case.mujoco(c["mujoco_grid"]["n_steps"])
    g0 = gl.state(case.x0)
    outg = np.empty((1, gl.n_steps, gl.nstate))

    def python_loop():  # mj_step from Python, recording qpos
        m, d = sl.model, sl.data
        mujoco.mj_setState(m, d, s0, sl.spec)
        for k in range(sl.n_steps):
            mujoco.mj_step(m, d)
            rec[k] = d.qpos

    return ({"mujoco_single": lambda: sl.rollout(s0, out1),
             "mujoco_single_python_loop": python_loop,
             "mujoco_batch": lambda: bl.rollout(S0, outb, runner=runner, datas=datas),
             "mujoco_single_1ms_grid": lambda: gl.rollout(g0, outg)}, bl)


def time_cells(case, cells: dict, rounds: int, threads: int) -> tuple:
    """Best-of-`rounds` times (us per run) for every target's settings, interleaved.

    Also returns the angle errors of the timed batches on the grid's corners.
    """
    from mujoco import rollout

    rows: dict = {}
    checked: dict = {}
    corners = list(case.check_rows)
    Xc = case.batch_x0[corners]
    with rollout.Rollout(nthread=threads) as runner:
        calls, batch_sims = {}, {}
        for tgt, c in cells.items():
            fns = _bondleg_calls(case, c)
            mj, batch_sims[tgt] = _mujoco_calls(case, c, runner, threads)
            fns.update(mj)
            for what, f in fns.items():
                f()  # warm up (kernels, thread pools)
                calls[(tgt, what)] = (f, _inner(f))
        for _ in range(rounds):
            for key, (f, inner) in calls.items():
                _best(rows, key, f, inner)
        for tgt in cells:
            rb = calls[(tgt, "bondleg_batch")][0]()
            if not np.all(rb.status == 0):
                raise RuntimeError(f"a bondleg batch run failed: {rb.messages[0]}")
            eb = angle_error(case, Xc, case.grid, case.bondleg_angles(rb.x[corners]))
            bl = batch_sims[tgt]
            em = angle_error(case, Xc, bl.times(),
                             bl.compared(calls[(tgt, "mujoco_batch")][0]()[corners]))
            checked[tgt] = {"bondleg": eb, "mujoco": em}
    out: dict = {}
    B = len(case.batch_x0)
    for (tgt, what), v in rows.items():
        per_run = B if "_batch" in what else 1
        out.setdefault(tgt, {})[what] = {"best_us": min(v) / per_run,
                                         "all_us": [x / per_run for x in v]}
    return out, checked


# ----------------------------------------------------------------------------------------------
def validate(case) -> dict:
    """Step 1: MuJoCo converges to the reference; bondleg at rtol 1e-12 against it too."""
    val = []
    for n in case.validation_steps:
        err, gap = mujoco_error(case, n)
        val.append({"n_steps": n, "dt": case.t_end / n, "error": err, "loop_gap": gap})
    n0 = case.validation_steps[0]
    e_def, _ = mujoco_error(case, n0, tuned=False)
    tight = case.cm.simulate(case.x0, case.grid, case.p, events=False, rtol=1e-12, atol=1e-14)
    e_tight = angle_error(case, [case.x0], case.grid, case.bondleg_angles(tight.x)[None])
    # MuJoCo at the finest step against bondleg's tight run, at the grid points it lands on
    sim = case.mujoco(case.validation_steps[-1])
    A = sim.compared(sim.rollout(sim.state(case.x0)))[0]
    every = case.validation_steps[-1] // (len(case.grid) - 1)
    e_mb = float(np.abs(A[every - 1::every] - case.bondleg_angles(tight.x)[1:]).max())
    same = val[-1]["error"] <= SAME_MODEL_RAD
    return {"mujoco": val, "same_mechanism": same, "threshold_rad": SAME_MODEL_RAD,
            "mujoco_default_equality_error_rad": e_def,
            "mujoco_default_equality_dt": case.t_end / n0,
            "bondleg_rtol_1e-12_error_rad": e_tight,
            "mujoco_finest_vs_bondleg_rtol_1e-12_rad": e_mb}


def bench_case(case, rounds: int = 7, threads: int = 2, scan: bool = True) -> dict:
    """Validate, search the settings, time one comparison; returns its results dict."""
    res: dict = {"title": case.title, "problem": case.problem,
                 "mujoco_setup": case.mujoco_setup,
                 "solref_steps": case.solref_steps, "refsafe": case.refsafe}
    print(f"bench_mujoco: {case.name}: validating", file=sys.stderr, flush=True)
    res["validation"] = v = validate(case)
    if not v["same_mechanism"]:
        last = v["mujoco"][-1]
        res["error"] = (f"MuJoCo's model did not converge to the reference: error "
                        f"{last['error']:.3g} rad at dt = {last['dt']:.3g} s (threshold "
                        f"{SAME_MODEL_RAD:g}); it is not the same mechanism, no ratio reported")
        return res
    if scan:
        print(f"bench_mujoco: {case.name}: the solref scan", file=sys.stderr, flush=True)
        res["solref_scan_n_steps_at_1e-05"] = solref_scan(case)
    cells: dict = {}
    n_grid = int(round(case.t_end / GRID_DT))
    for tgt in TARGETS:
        print(f"bench_mujoco: {case.name}: settings at {tgt:g} rad", file=sys.stderr, flush=True)
        c = {"mujoco_single": largest_step(case, tgt),
             "bondleg_single": loosest_rtol(case, tgt),
             "mujoco_batch": largest_step(case, tgt, batch=True),
             "bondleg_batch": loosest_rtol(case, tgt, batch=True)}
        for k in range(1, 65):  # MuJoCo delivering the 1 ms grid: dt = 1 ms / k
            err, _ = mujoco_error(case, n_grid * k)
            if err <= tgt:
                c["mujoco_grid"] = {"n_steps": n_grid * k, "dt": case.t_end / (n_grid * k),
                                    "error": err}
                break
        else:
            raise RuntimeError(f"MuJoCo did not reach {tgt:g} rad with dt down to 1 ms / 64")
        te_mj = np.linspace(0.0, case.t_end, c["mujoco_single"]["n_steps"] + 1)
        c["bondleg_single_at_mujoco_steps_error"] = bondleg_error(
            case, c["bondleg_single"]["rtol"], grid=te_mj)[0]
        cells[f"{tgt:g}"] = c
    print(f"bench_mujoco: {case.name}: timing", file=sys.stderr, flush=True)
    times, checked = time_cells(case, cells, rounds, threads)
    for tgt, c in cells.items():
        t = times[tgt]
        c["timed_batch_corner_error_rad"] = checked[tgt]
        c["times_us"] = {k: x["best_us"] for k, x in t.items()}
        c["times_all_us"] = {k: x["all_us"] for k, x in t.items()}
        mj_single = min(t["mujoco_single"]["best_us"], t["mujoco_single_python_loop"]["best_us"])
        c["speedup_single"] = mj_single / t["bondleg_single"]["best_us"]
        c["speedup_batch"] = t["mujoco_batch"]["best_us"] / t["bondleg_batch"]["best_us"]
        c["speedup_single_1ms_grid"] = (t["mujoco_single_1ms_grid"]["best_us"]
                                        / t["bondleg_single"]["best_us"])
        c["speedup_single_same_points"] = (mj_single
                                           / t["bondleg_single_at_mujoco_steps"]["best_us"])
        c["speedup_single_prepared"] = mj_single / t["bondleg_single_prepared"]["best_us"]
        c["speedup_batch_prepared"] = (t["mujoco_batch"]["best_us"]
                                       / t["bondleg_batch_prepared"]["best_us"])
    res["cells"] = cells
    res["target_speedup_1e-05_ge_10"] = {"single": cells["1e-05"]["speedup_single"] >= 10,
                                         "batch": cells["1e-05"]["speedup_batch"] >= 10}
    return res


def bench(rounds: int = 7, threads: int = 2, models=MODELS, scan: bool = True) -> dict:
    """Every comparison of `models`; returns the results dict."""
    import mujoco

    load0 = os.getloadavg()
    res: dict = {"mujoco_version": mujoco.__version__, "models": {}}
    warned: list = []
    # the searches try steps too large for MuJoCo to stay stable (its error is then
    # infinite); its warnings about them are counted here rather than printed
    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warned.append)
    try:
        for name in models:
            res["models"][name] = bench_case(make_case(name), rounds, threads, scan)
    finally:
        mujoco.set_mju_user_warning(old)
    res["mujoco_instability_warnings"] = len(warned)
    res["settings"] = {"rounds": rounds, "threads": threads,
                       "numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
                       "bondleg": "CompiledModel.simulate, dopri5, atol = rtol, 1 ms output grid",
                       "mujoco": "RK4, rigid connects (solref tuned per model), affine-bias "
                                 "actuators, rollout"}
    res["load_average"] = {"start": list(load0), "end": list(os.getloadavg())}
    return res


def format_case(r) -> list:
    v = r["validation"]
    lines = [f"{r['title']}: {r['mujoco_setup']}"]
    lines.append("  same mechanism (MuJoCo vs the independent reference, max angle error):")
    for e in v["mujoco"]:
        lines.append(f"    dt {e['dt']:.3g} s ({e['n_steps']} steps): {e['error']:.2e} rad, "
                     f"loop {e['loop_gap']:.1e}")
    lines.append(f"    MuJoCo's default (compliant) equality at dt {v['mujoco_default_equality_dt']:.3g}"
                 f" s: {v['mujoco_default_equality_error_rad']:.2e} rad; bondleg at rtol 1e-12: "
                 f"{v['bondleg_rtol_1e-12_error_rad']:.1e} rad; MuJoCo's finest against it: "
                 f"{v['mujoco_finest_vs_bondleg_rtol_1e-12_rad']:.1e} rad")
    if "error" in r:
        lines.append("  NOT THE SAME MECHANISM: " + r["error"])
        return lines
    sc = r.get("solref_scan_n_steps_at_1e-05")
    if sc:
        lines.append("  MuJoCo's steps at 1e-5 rad by solref time constant (steps): "
                     + ", ".join(f"{k} dt: {n}" for k, n in sc.items()))
    lines.append(f"  {'target':>7s} {'':6s} {'MuJoCo dt':>10s} {'err':>8s} {'us':>9s}   "
                 f"{'bondleg rtol':>12s} {'err':>8s} {'us':>8s}   speed-up")
    for tgt, c in r["cells"].items():
        t = c["times_us"]
        for kind in ("single", "batch"):
            m, b = c[f"mujoco_{kind}"], c[f"bondleg_{kind}"]
            mt = (min(t["mujoco_single"], t["mujoco_single_python_loop"]) if kind == "single"
                  else t["mujoco_batch"])
            lines.append(f"  {tgt:>7s} {kind:6s} {m['dt']:10.3g} {m['error']:8.1e} {mt:9.1f}   "
                         f"{b['rtol']:12.3g} {b['error']:8.1e} {t[f'bondleg_{kind}']:8.1f}   "
                         f"{c[f'speedup_{kind}']:.2f}x")
        g = c["mujoco_grid"]
        extra = "".join(f"; {k[len('bondleg_'):]} {t[k]:.1f} us" for k in t
                        if k == "bondleg_simulate_phase")
        lines.append(f"  {'':7s} MuJoCo on the 1 ms grid: dt {g['dt']:.3g} s, {g['error']:.1e} "
                     f"rad, {t['mujoco_single_1ms_grid']:.0f} us "
                     f"({c['speedup_single_1ms_grid']:.1f}x); MuJoCo mj_step loop "
                     f"{t['mujoco_single_python_loop']:.1f} us{extra}")
        lines.append(f"  {'':7s} bondleg output only at MuJoCo's steps: "
                     f"{t['bondleg_single_at_mujoco_steps']:.1f} us, "
                     f"{c['bondleg_single_at_mujoco_steps_error']:.1e} rad "
                     f"({c['speedup_single_same_points']:.2f}x)")
        lines.append(f"  {'':7s} into buffers made once (prepare_run / prepare_batch): single "
                     f"{t['bondleg_single_prepared']:.1f} us ({c['speedup_single_prepared']:.2f}x),"
                     f" batch {t['bondleg_batch_prepared']:.1f} us "
                     f"({c['speedup_batch_prepared']:.2f}x)")
        ce = c["timed_batch_corner_error_rad"]
        lines.append(f"  {'':7s} the timed batches at the grid's corners: MuJoCo "
                     f"{ce['mujoco']:.1e}, bondleg {ce['bondleg']:.1e} rad")
    return lines


def format_table(r) -> str:
    lines = [f"against MuJoCo {r['mujoco_version']}"]
    for c in r["models"].values():
        lines.extend(format_case(c))
    s = r["settings"]
    lines.append(f"batches: 256 runs on {s['threads']} threads, us per run; best of "
                 f"{s['rounds']} rounds; speed-up = MuJoCo time / bondleg time")
    la = r["load_average"]
    lines.append(f"load average at start {la['start'][0]:.2f}, at end {la['end'][0]:.2f} "
                 f"({r['machine']['cores']} cores)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_mujoco",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2,
                    help="threads for the batches (numba and mujoco.rollout; default 2)")
    ap.add_argument("--models", default=",".join(MODELS),
                    help=f"comma-separated comparisons (default {','.join(MODELS)})")
    ap.add_argument("--no-scan", action="store_true", help="skip the solref scan")
    ap.add_argument("--out", default="results/bench_mujoco.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/mujoco_results.json")
    args = ap.parse_args(argv)
    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        print(f"bench_mujoco: unknown model(s) {', '.join(bad) or '(none)'}; models: "
              f"{', '.join(MODELS)}", file=sys.stderr)
        return 2
    try:
        import mujoco  # noqa: F401
        from mujoco import rollout  # noqa: F401
    except ImportError as err:
        print(f"bench_mujoco: skipped: MuJoCo is not installed ({err}); install the optional "
              "extra with `pip install -e '.[bench]'`")
        return 0
    if os.environ.get("NUMBA_NUM_THREADS") != str(args.threads):
        print(f"bench_mujoco: note: NUMBA_NUM_THREADS is "
              f"{os.environ.get('NUMBA_NUM_THREADS', 'unset')}, not {args.threads}; run as "
              "`python -m benchmarks.bench_mujoco` so the batch uses the asked threads",
              file=sys.stderr)
    r = bench(args.rounds, args.threads, models, scan=not args.no_scan)
    from .run import _machine, write_results

    r["machine"] = _machine()
    r["date"] = time.strftime("%Y-%m-%d")
    outs = write_results(r, args.out, "mujoco_results.json", args.update_committed)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0 if not any("error" in c for c in r["models"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
