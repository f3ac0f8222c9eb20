"""``python -m benchmarks.bench_stiff``: the compiled Radau IIA 5 against scipy's Radau.

In one process, for each problem and tolerance: the compiled ``radau5`` and
``rosenbrock23`` (``CompiledModel.simulate``) against ``scipy.integrate.solve_ivp(
method="Radau")`` (finite-difference Jacobian, the same method and controller), each
scored by the max error against a tight reference (scipy Radau with the analytic
Jacobian at rtol 1e-12):

* Van der Pol, mu = 1000, t in [0, 3000];
* Robertson's kinetics on [0, 1e5];
* the Linkage Leg sweep (case 3, both phases, every subset of S zeroed and, as light
  masses, scaled by 1e-3): how many subsets the explicit method finds stiff (more than
  20,000 rhs evaluations), the largest cost, and the implicit methods' totals.

Writes ``results/bench_stiff.json`` (or ``--out``) and prints a table.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np


def _time(k, fn, *args, **kwargs):
    """(mean seconds of k calls of fn(*args, **kwargs), the last result)."""
    t0 = time.perf_counter()
    for _ in range(k):
        out = fn(*args, **kwargs)
    return (time.perf_counter() - t0) / k, out


def _problems():
    import sympy as sp

    from bondgraph.system import DerivedSystem, StateInfo
    from codegen import compile_model

    def system(name, states, params, defaults, F):
        return DerivedSystem(
            name=name, states=states, state_info=tuple(StateInfo(s.name, "flow", name)
                                                       for s in states),
            rates=tuple(sp.Symbol(f"{s.name}_dot") for s in states), inputs=(),
            params=params, param_defaults=defaults, t=sp.Symbol("t"),
            M=sp.eye(len(states)), F=sp.Matrix(F), outputs={})

    x, y = sp.symbols("x y")
    mu = sp.Symbol("mu")
    vdp = compile_model(system("vdp", (x, y), (mu,), {"mu": 1000.0},
                               [y, mu * (1 - x**2) * y - x]))
    a, b, c = sp.symbols("a b c")
    k1, k2, k3 = sp.symbols("k1 k2 k3")
    rob = compile_model(system("robertson", (a, b, c), (k1, k2, k3),
                               {"k1": 0.04, "k2": 3e7, "k3": 1e4},
                               [-k1 * a + k3 * b * c, k1 * a - k3 * b * c - k2 * b**2,
                                k2 * b**2]))
    m = 1000.0

    def f_vdp(t, z):
        return [z[1], m * (1 - z[0] ** 2) * z[1] - z[0]]

    def j_vdp(t, z):
        return [[0.0, 1.0], [-2 * m * z[0] * z[1] - 1.0, m * (1 - z[0] ** 2)]]

    def f_rob(t, z):
        return [-0.04 * z[0] + 1e4 * z[1] * z[2], 0.04 * z[0] - 1e4 * z[1] * z[2]
                - 3e7 * z[1] ** 2, 3e7 * z[1] ** 2]

    def j_rob(t, z):
        return [[-0.04, 1e4 * z[2], 1e4 * z[1]],
                [0.04, -1e4 * z[2] - 6e7 * z[1], -1e4 * z[1]], [0.0, 6e7 * z[1], 0.0]]

    return [
        ("Van der Pol mu=1000", vdp, f_vdp, j_vdp, [2.0, 0.0], np.linspace(0, 3000, 301),
         lambda rtol: rtol),
        ("Robertson", rob, f_rob, j_rob, [1.0, 0.0, 0.0],
         np.concatenate([[0.0], np.logspace(-5, 5, 41)]), lambda rtol: rtol * 1e-4),
    ]


def classic(tols=(1e-4, 1e-6, 1e-8, 1e-10)) -> list:
    from scipy.integrate import solve_ivp

    rows = []
    for name, model, f, jac, x0, te, atol_of in _problems():
        ref = solve_ivp(f, (te[0], te[-1]), x0, method="Radau", t_eval=te, rtol=1e-12,
                        atol=1e-16 if name == "Robertson" else 1e-12, jac=jac)
        mag = np.abs(ref.y.T).max(axis=0)
        model.simulate(x0, te, rtol=1e-3, atol=1e-6, method="radau5")  # load
        for rtol in tols:
            atol = atol_of(rtol)
            row = {"problem": name, "rtol": rtol}
            for meth in ("radau5", "rosenbrock23"):
                k = 20 if meth == "radau5" else 3
                s, r = _time(k, model.simulate, x0, te, rtol=rtol, atol=atol, method=meth)
                row[meth] = {"ms": s * 1e3, "status": r.status, "n_rhs": r.n_rhs,
                             "n_jac": r.n_jac, "rel_err": float(
                                 (np.abs(r.x - ref.y.T[: len(r.t)]) / mag).max())}
            s, sc = _time(1, solve_ivp, f, (te[0], te[-1]), x0, method="Radau", t_eval=te,
                          rtol=rtol, atol=atol)
            row["scipy_radau"] = {"ms": s * 1e3, "status": sc.status, "n_rhs": int(sc.nfev),
                                  "n_jac": int(sc.njev), "rel_err": float(
                                      (np.abs(sc.y.T - ref.y.T) / mag).max())}
            rows.append(row)
    return rows


def leg_sweep(rtol=1e-8, atol=1e-10) -> list:
    from bondleg import study
    from bondleg.study.setup import resolve_cases
    from bondleg.study.step1 import phase_setup
    from leg_models import linkage_leg as LL

    cfg = study.StudyConfig(rtol=rtol, atol=atol, cases=("case3",))
    (case,) = resolve_cases(cfg)
    rows = []
    for phase in ("swing", "stance"):
        cm, pv, u, x0, te, events, adjust = phase_setup(case, phase, cfg.dt)
        base = cm.params(**pv)
        subs = [c for n in range(1, 7) for c in itertools.combinations(LL.ELEMENTS, n)]
        for how, scale in (("zeroed", 0.0), ("light, x1e-3", 1e-3)):
            P = np.tile(base, (len(subs), 1))
            for i, c in enumerate(subs):
                for z in c:
                    P[i, cm.param_index[z]] *= scale
                if adjust:
                    adjust(c, P[i])
            row = {"phase": phase, "subsets": how, "n": len(subs)}
            for meth in ("dopri5", "radau5", "rosenbrock23"):
                cm.simulate_batch(x0, te, P[:2], u=u, events=events, rtol=rtol, atol=atol,
                                  method=meth)
                s, b = _time(1, cm.simulate_batch, x0, te, P, u=u, events=events, rtol=rtol,
                             atol=atol, method=meth, max_steps=200_000)
                row[meth] = {"s": s, "n_rhs_total": int(b.n_rhs.sum()),
                             "n_rhs_max": int(b.n_rhs.max()),
                             "failed": int(np.sum(b.status < 0)),
                             "stiff_for_dopri5": int(np.sum(b.n_rhs > 20_000))}
            rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_stiff",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="results/bench_stiff.json")
    args = ap.parse_args(argv)
    res = {"classic": classic(), "leg_sweep": leg_sweep()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"{'problem':22s} {'rtol':>7s} | {'radau5 ms':>9s} {'err':>8s} {'n_rhs':>7s} | "
          f"{'scipy Radau ms':>14s} {'err':>8s} {'n_rhs':>7s} | ratio | {'ros23 ms':>8s} {'err':>8s}")
    for r in res["classic"]:
        a, s, q = r["radau5"], r["scipy_radau"], r["rosenbrock23"]
        print(f"{r['problem']:22s} {r['rtol']:7.0e} | {a['ms']:9.2f} {a['rel_err']:8.1e} "
              f"{a['n_rhs']:7d} | {s['ms']:14.1f} {s['rel_err']:8.1e} {s['n_rhs']:7d} | "
              f"{s['ms'] / a['ms']:5.0f}x | {q['ms']:8.1f} {q['rel_err']:8.1e}")
    print("\nLinkage Leg sweep, case 3, rtol 1e-8 (126 subsets per row)")
    for r in res["leg_sweep"]:
        d = r["dopri5"]
        print(f"  {r['phase']:7s} {r['subsets']:13s} dopri5 {d['s']:.2f} s, max {d['n_rhs_max']} "
              f"rhs/run, {d['stiff_for_dopri5']} stiff, {d['failed']} failed | radau5 "
              f"{r['radau5']['s']:.2f} s, {r['radau5']['failed']} failed | rosenbrock23 "
              f"{r['rosenbrock23']['s']:.2f} s, {r['rosenbrock23']['failed']} failed")
    print(f"results -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
