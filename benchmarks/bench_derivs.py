"""``python -m benchmarks.bench_derivs``: the cost of the compiled derivatives, against baselines
measured in the same process.

1. **Jacobian cost**: one evaluation of the Linkage Leg's ``dxdot/dx`` (kernel ``jac``) and of
   ``dxdot/d[x, u, p]`` (``jac_all``) per point, against one right-hand side, both through
   the same batched evaluator over the states of a stance and a swing run (target: ``jac``
   at most 3 right-hand sides; forward differences cost ``n + 1 = 14``).
2. **Implicit methods with the analytic Jacobian**: Radau IIA 5 and Rosenbrock 2(3) on the
   stiff leg cases, with the compiled Jacobian against their finite differences: the study's
   element sweep (case 3, both phases, every subset of S zeroed, its own set-up) and the
   same subsets made light (scaled by 1e-3), keeping the runs the explicit method finds
   stiff (Dormand-Prince at the sweep's tolerance needs more than :data:`STIFF` times the
   full leg's right-hand sides: the toe-ground contact against a light foot).
   Steps, right-hand sides, Jacobians, CPU time (one ``simulate_batch`` of those runs on one
   thread, the two Jacobians interleaved, the best of the rounds) and the
   error against a tight reference (Radau with differences at rtol 1e-12; max over the
   runs of the hip and knee angle error, rad), at rtol 1e-6 and 1e-8 (target: 2x faster at
   equal accuracy).
3. **Sensitivities**: the Linkage Leg swing (case 3) with its sensitivities to 10
   parameters (compiled variational system, ``Model.sensitivities``' kernel) against the
   plain run at the same tolerance (target: at most 4x), and against the cheapest
   difference alternative (11 runs, forward differences); with the default step-size
   control (``error_control="state"``: the state's steps) and with the sensitivities
   error-controlled too (``"all"``); and where the time goes (the ``sens`` kernel's cost
   per evaluation, the run without its output grid).
4. **Stride Jacobians**: the spring-mass runner's apex return map, one Jacobian and the
   whole fixed-point Newton, with the compiled stride Jacobian against gaits' differences.

Writes ``--out`` (default ``results/bench_derivs.json``); ``--update-committed`` also rewrites
``benchmarks/derivs_results.json``, which the README's table quotes.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import sys
import time

import numpy as np

#: a subset is stiff when Dormand-Prince needs this many times the full leg's right-hand sides
STIFF = 3.0
#: the parameters of the sensitivity benchmark (the masses, inertias, knee spring and the hip law)
SENS_PARAMS = ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4", "k_knee", "J_hip")


def _best(k, fn, *args, **kwargs):
    """(min CPU seconds of k calls of fn(*args, **kwargs), the last result). CPU time (of
    every thread of the process): the machine is shared, and wall time counts the others'
    work; a batch on two threads is charged for both."""
    best, out = np.inf, None
    for _ in range(k):
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        best = min(best, time.process_time() - t0)
    return best, out


def _leg():
    from bondleg import leg

    return leg.leg_model()  # the one the study's set-up compiles


def jacobian_cost(rounds: int = 7, points: int = 2000) -> dict:
    leg = _leg()
    cm = leg.compiled()
    d = leg.derivatives(("jac", "jac_all"))
    out = {"n_states": cm.n_states, "width": d.width, "phases": {}}
    for phase in ("stance", "swing"):
        run = leg.prepare(phase, 3, outputs=False)
        r = leg.simulate(phase, 3, dt=None)
        idx = np.linspace(0, len(r.t) - 1, points).astype(int)
        T = np.ascontiguousarray(r.t[idx])
        X = np.ascontiguousarray(r.x[idx])
        p, u = run["p"], run["u"]
        cm.rhs(T, X, p, u)
        d.evaluate("jac", T, X, p, u)
        d.evaluate("jac_all", T, X, p, u)
        t_rhs = _best(rounds, cm.rhs, T, X, p, u)[0] / points
        t_jac = _best(rounds, d.evaluate, "jac", T, X, p, u)[0] / points
        t_all = _best(rounds, d.evaluate, "jac_all", T, X, p, u)[0] / points
        out["phases"][phase] = {"points": points, "rhs_ns": t_rhs * 1e9, "jac_ns": t_jac * 1e9,
                                "jac_all_ns": t_all * 1e9, "jac_vs_rhs": t_jac / t_rhs,
                                "jac_all_vs_rhs": t_all / t_rhs,
                                "forward_differences_vs_rhs": cm.n_states + 1}
    worst = max(v["jac_vs_rhs"] for v in out["phases"].values())
    out.update(worst_jac_vs_rhs=worst, target=3.0, met=bool(worst <= 3.0))
    return out


def _stiff_rows(cm, rtol, atol):
    """The stiff runs of the leg's element sweep: (label, x0, te, P, u) per phase and kind."""
    from bondleg.study import step1
    from bondleg.study.setup import StudyConfig, resolve_cases
    from leg_models import linkage_leg as LL

    case = next(c for c in resolve_cases(StudyConfig(cases=("3",))))
    groups = []
    for phase in ("stance", "swing"):
        cm_, pv, u, x0, te, events, adjust = step1.phase_setup(case, phase, 1e-3)
        assert cm_ is cm
        base = cm.params(**pv)
        subs = [c for n in range(1, 7) for c in itertools.combinations(LL.ELEMENTS, n)]
        for how, scale in (("zeroed", 0.0), ("light x1e-3", 1e-3)):
            P = np.tile(base, (len(subs), 1))
            for i, c in enumerate(subs):
                for z in c:
                    P[i, cm.param_index[z]] *= scale
                if adjust:
                    adjust(c, P[i])
            b = cm.simulate_batch(x0, te, P, u=u, events=events, rtol=rtol, atol=atol,
                                  method="dopri5", max_steps=400_000)
            full = cm.simulate_batch(x0, te, base[None, :], u=u, events=events, rtol=rtol,
                                     atol=atol, method="dopri5")
            stiff = (b.n_rhs > STIFF * full.n_rhs[0]) & (b.status >= 0)
            if stiff.any():
                groups.append({"phase": phase, "subsets": how, "x0": x0, "te": te,
                               "P": np.ascontiguousarray(P[stiff]), "u": u,
                               "n": int(stiff.sum()), "of": len(subs),
                               "dopri5_rhs_mean": float(b.n_rhs[stiff].mean()),
                               "dopri5_rhs_full_leg": int(full.n_rhs[0])})
    return groups


def _angle_error(cm, b, ref):
    i1, i2 = cm.state_index["thigh_theta"], cm.state_index["tibia_theta"]
    ok = (b.status >= 0) & (ref.status >= 0)
    m = min(b.x.shape[1], ref.x.shape[1])
    e1 = np.abs(b.x[ok, :m, i1] - ref.x[ok, :m, i1])
    e2 = np.abs((b.x[ok, :m, i2] - b.x[ok, :m, i1]) - (ref.x[ok, :m, i2] - ref.x[ok, :m, i1]))
    return float(np.nanmax(np.maximum(e1, e2))) if ok.any() else float("nan")


def implicit(rounds: int = 3, tols=(1e-6, 1e-8)) -> dict:
    """One thread per batch (``BONDLEG_THREADS=1`` while it runs), so that the CPU time is
    the runs' alone."""
    old = os.environ.get("BONDLEG_THREADS")
    os.environ["BONDLEG_THREADS"] = "1"
    try:
        return _implicit(rounds, tols)
    finally:
        if old is None:
            os.environ.pop("BONDLEG_THREADS", None)
        else:
            os.environ["BONDLEG_THREADS"] = old


def _implicit(rounds, tols) -> dict:
    leg = _leg()
    cm = leg.compiled()
    d = leg.derivatives(("jac",))
    groups = _stiff_rows(cm, 1e-8, 1e-10)
    out = {"groups": [], "tolerances": list(tols)}
    totals = {}
    for g in groups:
        x0, te, P, u = g["x0"], g["te"], g["P"], g["u"]
        ref = cm.simulate_batch(x0, te, P, u=u, events=False, rtol=1e-12, atol=1e-14,
                                method="radau5", max_steps=2_000_000, jacobian=False)
        row = {k: g[k] for k in ("phase", "subsets", "n", "of", "dopri5_rhs_mean",
                                 "dopri5_rhs_full_leg")}
        for rtol in tols:
            atol = rtol * 1e-2
            for meth in ("radau5", "rosenbrock23"):
                cell = {}
                pair = (("fd", False), ("analytic", d))
                for _label, jac in pair:
                    cm.simulate_batch(x0, te, P[:1], u=u, events=False, rtol=rtol, atol=atol,
                                      method=meth, jacobian=jac)
                best = {}
                for _ in range(rounds):  # the two interleaved, the best of each
                    for label, jac in pair:
                        s, b = _best(1, cm.simulate_batch, x0, te, P, u=u, events=False,
                                     rtol=rtol, atol=atol, method=meth, max_steps=1_000_000,
                                     jacobian=jac)
                        if s < best.get(label, (np.inf,))[0]:
                            best[label] = (s, b)
                for label, (s, b) in best.items():
                    cell[label] = {"s": s, "steps": int(b.n_steps.sum()),
                                   "rhs": int(b.n_rhs.sum()), "jac": int(b.n_jac.sum()),
                                   "failed": int(np.sum(b.status < 0)),
                                   "max_angle_err": _angle_error(cm, b, ref)}
                    t = totals.setdefault(f"{meth} {rtol:g}",
                                          {"fd": 0.0, "analytic": 0.0, "steps": 0, "jac": 0,
                                           "rhs_fd": 0, "rhs_analytic": 0})
                    t[label] += s
                    t[f"rhs_{label}"] += cell[label]["rhs"]
                    if label == "fd":
                        t["steps"] += cell[label]["steps"]
                        t["jac"] += cell[label]["jac"]
                cell["speedup"] = cell["fd"]["s"] / cell["analytic"]["s"]
                row[f"{meth} {rtol:g}"] = cell
        out["groups"].append(row)
    # how much the differences can cost: the share of the right-hand sides they take (the
    # analytic run spends the others too), and the speedup bound if those were all the time
    out["totals"] = {k: {**v, "speedup": v["fd"] / v["analytic"],
                         "steps_per_jacobian": v["steps"] / max(v["jac"], 1),
                         "fd_share_of_rhs": 1 - v["rhs_analytic"] / v["rhs_fd"],
                         "bound_if_rhs_were_all": v["rhs_fd"] / v["rhs_analytic"]}
                     for k, v in totals.items()}
    best = max((v["speedup"] for v in out["totals"].values()), default=float("nan"))
    out.update(target=2.0, best_speedup=best, met=bool(best >= 2.0))
    return out


def sensitivities(rounds: int = 7) -> dict:
    from codegen.sensitivity import simulate_sensitivities

    leg = _leg()
    cm = leg.compiled()
    d = leg.derivatives(("sens",), sens_params=SENS_PARAMS)
    out = {"params": list(SENS_PARAMS), "cells": {}}
    for rtol, atol in ((1e-6, 1e-8), (1e-8, 1e-10)):
        run = leg.prepare("swing", 3, rtol=rtol, atol=atol, outputs=False)
        x0, te, p, u = run["x0"], run["t_eval"], run["p"], run["u"]
        S0 = np.zeros((cm.n_states, len(SENS_PARAMS)))
        kw = dict(u=u, events=run["events"], rtol=run["rtol"], atol=run["atol"])
        cm.simulate(x0, te, p, outputs=False, **kw)
        simulate_sensitivities(d, x0, te, p, S0=S0, **kw)
        simulate_sensitivities(d, x0, te, p, S0=S0, error_control="all", **kw)
        t_plain, r = _best(rounds, cm.simulate, x0, te, p, outputs=False, **kw)
        t_sens, s = _best(rounds, simulate_sensitivities, d, x0, te, p, S0=S0, **kw)
        t_all, s_all = _best(rounds, simulate_sensitivities, d, x0, te, p, S0=S0,
                             error_control="all", **kw)
        # where the time goes: the sens kernel alone at the run's output states, and the
        # run without its output grid (start and end only)
        Z = np.hstack([s.x, s.S.reshape(len(s.t), -1)])
        t_kern = _best(rounds, d.evaluate, "sens", s.t, Z, p, u)[0] / len(s.t)
        te2 = np.array([te[0], te[-1]])
        t_ends = _best(rounds, simulate_sensitivities, d, x0, te2, p, S0=S0, **kw)[0]

        t_fd, _ = _best(max(2, rounds // 3), _differences, cm, x0, te, p, kw)
        out["cells"][f"{rtol:g}"] = {
            "plain_us": t_plain * 1e6, "sens_us": t_sens * 1e6, "ratio": t_sens / t_plain,
            "forward_differences_us": (t_fd + t_plain) * 1e6,
            "differences_vs_sens": (t_fd + t_plain) / t_sens,
            "plain_steps": int(r.n_steps), "sens_steps": int(s.n_steps),
            "plain_rhs": int(r.n_rhs), "sens_rhs": int(s.n_rhs), "status": int(s.status),
            "error_control": "state",
            "all": {"sens_us": t_all * 1e6, "ratio": t_all / t_plain,
                    "sens_steps": int(s_all.n_steps), "sens_rhs": int(s_all.n_rhs)},
            "sens_kernel_ns": t_kern * 1e9,
            "sens_kernels_us": t_kern * int(s.n_rhs) * 1e6,
            "kernels_vs_plain": t_kern * int(s.n_rhs) / t_plain,
            "no_output_grid_us": t_ends * 1e6, "output_points": len(te)}
    worst = max(v["ratio"] for v in out["cells"].values())
    out.update(worst_ratio=worst, target=4.0, met=bool(worst <= 4.0))
    return out


def stride(rounds: int = 5) -> dict:
    """The spring-mass runner's apex return map (held energy, k = 20 kN/m, alpha = 68 deg):
    one Jacobian of the map and the whole fixed-point Newton, with the compiled stride
    Jacobian (variational equations with saltation, :func:`codegen.hybrid_jacobian.
    stride_jacobian`) against gaits' central differences of whole strides (``2 n + 1``
    strides per Jacobian), and the multipliers each finds."""
    import math
    from dataclasses import replace

    from bondleg.gait import setup_gait
    from bondleg.runtime import load_model
    from codegen.hybrid_jacobian import stride_jacobian
    from gaits import find_fixed_point
    from gaits.jacobians import evaluate_with_jacobian

    name = "slip-runner"
    model = load_model(name)
    setup = setup_gait(model, hold=[("energy", None)], overrides={"alpha": 68 * math.pi / 180})
    fd = setup.rmap
    hs = setup.stride
    jac = stride_jacobian(hs.hybrid, model.system(), events=model.event_specs(),
                          section=hs.section, rtol=hs.rtol, atol=hs.atol)
    an = replace(fd, jacobian=jac)
    fp = find_fixed_point(fd)
    z = np.asarray(fp.z, dtype=float)[None, :]
    out = {"model": name, "rtol": hs.rtol,
           "n_states": len(fd.state_names), "reduced": int(z.shape[1])}
    for label, rmap in (("differences", fd), ("stride_jacobian", an)):
        evaluate_with_jacobian(rmap, z)
        t_j, je = _best(rounds, evaluate_with_jacobian, rmap, z)
        t_n, sol = _best(rounds, find_fixed_point, rmap)
        out[label] = {"jacobian_ms": t_j * 1e3, "newton_ms": t_n * 1e3,
                      "iterations": int(sol.iterations),
                      "multipliers": [[float(m.real), float(m.imag)] for m in sol.multipliers],
                      "J": je.jacobian[0].tolist()}
    # the reference multiplier: the stride Jacobian with strides at rtol 1e-12 (it agrees with
    # itself at 1e-10 to about 4e-9; differences of strides to about 1e-6)
    tight = setup_gait(model, hold=[("energy", None)], overrides={"alpha": 68 * math.pi / 180},
                       rtol=1e-12, atol=1e-14)
    ts = tight.stride
    ref_map = replace(tight.rmap, jacobian=stride_jacobian(
        ts.hybrid, model.system(), events=model.event_specs(), section=ts.section,
        rtol=ts.rtol, atol=ts.atol))
    ref = float(np.linalg.eigvals(evaluate_with_jacobian(ref_map, z).jacobian[0])[0].real)
    out["reference_multiplier"] = ref
    for label in ("differences", "stride_jacobian"):
        out[label]["multiplier_rel_err"] = abs(out[label]["multipliers"][0][0] / ref - 1)
    out["jacobian_speedup"] = out["differences"]["jacobian_ms"] / out["stride_jacobian"][
        "jacobian_ms"]
    out["newton_speedup"] = out["differences"]["newton_ms"] / out["stride_jacobian"]["newton_ms"]
    return out


def _differences(cm, x0, te, p, kw):
    """The runs forward differences of the swing to SENS_PARAMS need (besides the plain one)."""
    for j in SENS_PARAMS:
        q = p.copy()
        q[cm.param_index[j]] *= 1 + 1e-6
        cm.simulate(x0, te, q, outputs=False, **kw)


#: the parts of the benchmark, in the order they run
PARTS = ("jacobian_cost", "sensitivities", "implicit", "stride")


def bench(rounds: int = 7, parts=PARTS, base=None) -> dict:
    """The results of `parts` (over `base`, the results of an earlier run, for the others)."""
    import numba
    import scipy

    out = dict(base or {})
    out.update({
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "scipy": scipy.__version__,
                    "numba": numba.__version__, "load": list(os.getloadavg())},
        "date": time.strftime("%Y-%m-%d")})
    run = {"jacobian_cost": lambda: jacobian_cost(rounds),
           "sensitivities": lambda: sensitivities(rounds),
           "implicit": lambda: implicit(max(1, rounds // 2)), "stride": lambda: stride(rounds)}
    for part in parts:
        out[part] = run[part]()
    return out


def format_table(r: dict) -> str:
    jc, se, im = r["jacobian_cost"], r["sensitivities"], r["implicit"]
    lines = ["Linkage Leg Jacobian per point (batched evaluator):"]
    for ph, v in jc["phases"].items():
        lines.append(f"  {ph:7s} rhs {v['rhs_ns']:7.0f} ns, jac {v['jac_ns']:7.0f} ns "
                     f"({v['jac_vs_rhs']:.2f}x; target <= 3), jac_all {v['jac_all_ns']:7.0f} ns "
                     f"({v['jac_all_vs_rhs']:.2f}x); differences {v['forward_differences_vs_rhs']}x")
    lines.append(f"Linkage Leg swing with sensitivities to {len(se['params'])} parameters:")
    for tol, v in se["cells"].items():
        lines.append(f"  rtol {tol:>5s}: plain {v['plain_us']:7.0f} us ({v['plain_steps']} steps), "
                     f"with sensitivities {v['sens_us']:7.0f} us ({v['sens_steps']} steps): "
                     f"{v['ratio']:.2f}x (target <= 4); forward differences "
                     f"{v['forward_differences_us']:.0f} us")
        if "all" in v:
            a = v["all"]
            lines.append(f"    error_control='all': {a['sens_us']:7.0f} us ({a['sens_steps']} "
                         f"steps), {a['ratio']:.2f}x; the sens kernel {v['sens_kernel_ns']:.0f} "
                         f"ns x {v['sens_rhs']} = {v['kernels_vs_plain']:.2f}x the plain run; "
                         f"without the {v['output_points']}-point output grid "
                         f"{v['no_output_grid_us']:.0f} us")
    lines.append("stiff leg cases, implicit methods, analytic Jacobian vs differences:")
    for g in im["groups"]:
        lines.append(f"  {g['phase']} {g['subsets']}: {g['n']} of {g['of']} subsets stiff "
                     f"(dopri5 {g['dopri5_rhs_mean']:.0f} rhs/run; the full leg "
                     f"{g['dopri5_rhs_full_leg']})")
        for tol in im["tolerances"]:
            for meth in ("radau5", "rosenbrock23"):
                c = g[f"{meth} {tol:g}"]
                a, f = c["analytic"], c["fd"]
                lines.append(
                    f"    {meth:12s} rtol {tol:g}: fd {f['s'] * 1e3:8.1f} ms {f['rhs']:8d} rhs "
                    f"{f['jac']:6d} jac err {f['max_angle_err']:.1e} | analytic "
                    f"{a['s'] * 1e3:8.1f} ms {a['rhs']:8d} rhs {a['jac']:6d} jac err "
                    f"{a['max_angle_err']:.1e} | {c['speedup']:.2f}x")
    for k, v in im["totals"].items():
        extra = ""
        if "steps_per_jacobian" in v:
            extra = (f"; a Jacobian every {v['steps_per_jacobian']:.1f} steps, differences "
                     f"{100 * v['fd_share_of_rhs']:.1f} % of the rhs (bound "
                     f"{v['bound_if_rhs_were_all']:.2f}x)")
        lines.append(f"  all groups, {k}: {v['speedup']:.2f}x (target >= 2){extra}")
    st = r["stride"]
    lines.append(f"{st['model']} apex map ({st['reduced']} reduced coordinate(s)), rtol "
                 f"{st['rtol']:g}:")
    for label in ("differences", "stride_jacobian"):
        v = st[label]
        lines.append(f"  {label:16s} one Jacobian {v['jacobian_ms']:7.2f} ms, the fixed point "
                     f"{v['newton_ms']:7.1f} ms ({v['iterations']} iterations), multiplier "
                     f"{v['multipliers'][0][0]:.9f} (off by {v['multiplier_rel_err']:.1e})")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_derivs",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--out", default="results/bench_derivs.json")
    ap.add_argument("--update-committed", action="store_true",
                    help="also rewrite the committed benchmarks/derivs_results.json")
    ap.add_argument("--parts", default=",".join(PARTS),
                    help=f"comma-separated parts to run (default all: {','.join(PARTS)}); the "
                    "others are kept from the committed results")
    args = ap.parse_args(argv)
    from .run import HERE, write_results

    parts = tuple(x.strip() for x in args.parts.split(",") if x.strip())
    bad = [x for x in parts if x not in PARTS]
    if bad:
        ap.error(f"unknown part {bad[0]!r}; parts: {', '.join(PARTS)}")
    base = None
    committed = HERE / "derivs_results.json"
    if set(parts) != set(PARTS) and committed.is_file():
        import json

        base = json.loads(committed.read_text())
    r = bench(args.rounds, parts, base)
    outs = write_results(r, args.out, "derivs_results.json", args.update_committed, indent=1)
    print(format_table(r))
    print(f"results -> {', '.join(map(str, outs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
