"""Statistics of the robustness study: fractions with Wilson intervals, indices, the Table 4 region.

For a claim that holds in ``k`` of ``n`` sets, the fraction ``p = k/n`` with
the Wilson score interval at ``z = 1.96`` (95 %)::

    centre = (p + z^2/(2n)) / (1 + z^2/n)
    half   = z sqrt(p(1-p)/n + z^2/(4n^2)) / (1 + z^2/n)

(a Latin hypercube is at least as accurate as independent draws for such
means, so the interval is conservative).

Which parameters decide a claim: first-order Sobol' indices ``S1_i =
Var(E[Y | x_i]) / Var(Y)`` of the claim's margin ``Y`` (positive exactly when
the claim holds, see :mod:`bondleg.robustness.core`), estimated by RBD-FAST
(SALib) from the same Latin hypercube sample, with bootstrap 95 % intervals.
A claim whose margin does not vary (or that holds everywhere or nowhere) has
no indices.

The Table 4 region: the sets where step 1 finds the paper's swing pattern
(level 4 keeps {m1, m3}, level 5 keeps {m2}) in every case (claim 3), and in
each case alone; its size is the fraction of the plausible box (with its
interval), and its shape the holding fraction along the deciding parameters.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from bondgraph.files import atomic_write
from bondleg.plots import save_figure

__all__ = ["wilson", "analyse", "write_report"]


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple:
    """``(p, low, high)``: the fraction k/n and its Wilson score interval."""
    if n <= 0:
        return (math.nan, math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (p, max(0.0, centre - half), min(1.0, centre + half))


def _indices(ranges, X, Y, seed=0):
    """RBD-FAST first-order indices of Y (None when Y does not vary)."""
    Y = np.asarray(Y, dtype=float)
    ok = np.isfinite(Y)
    if ok.sum() < 16 or np.std(Y[ok]) == 0:
        return None
    from SALib.analyze import rbd_fast

    problem = {"num_vars": len(ranges.names), "names": list(ranges.names), "bounds": ranges.bounds}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bootstrap resample without variance
        res = rbd_fast.analyze(problem, X[ok], Y[ok], M=min(10, max(1, (int(ok.sum()) - 1) // 4)),
                               num_resamples=100, conf_level=0.95, seed=seed)
    return {"S1": [float(v) for v in res["S1"]], "S1_conf": [float(v) for v in res["S1_conf"]]}


CLAIM_TEXT = {
    1: "mrobot is never removed, in any case or phase",
    2: "Swing: lower levels differ between cases; higher levels agree across cases",
    3: "Swing: level 4 keeps {m1, m3}; level 5 keeps {m2} (the paper's Table 4)",
    4: "Swing: levels 5 and 6 deviate clearly from the original; level 4 stays close",
    5: "Stance: nearly unchanged at every level; removing all leg elements deviates most",
}


def analyse(ranges, X, sets: list, seed: int = 0) -> dict:
    """Fractions, intervals, indices and the Table 4 region from the evaluated sets."""
    good = [i for i, s in enumerate(sets) if s.get("ok")]
    Xg = X[good]
    out = {"n_sets": len(sets), "n_evaluated": len(good),
           "failed_sets": [{"set": i, "error": s.get("error")} for i, s in enumerate(sets)
                           if not s.get("ok")],
           "n_simulations": int(sum(s.get("n_simulations", 0) for s in sets)),
           "failed_runs": int(sum(s.get("failed_runs", 0) for s in sets)),
           "parameters": [{"name": n, "low": float(a), "high": float(b), "why": w}
                          for n, a, b, w in zip(ranges.names, ranges.low, ranges.high, ranges.why)],
           "claims": []}
    for cid in CLAIM_TEXT:
        key = str(cid)
        vals = [sets[i]["holds"].get(key) for i in good]
        decided = [v for v in vals if v is not None]
        k = sum(1 for v in decided if v)
        p, lo, hi = wilson(k, len(decided))
        margins = np.array([sets[i]["margins"].get(key, np.nan) for i in good], dtype=float)
        ind = _indices(ranges, Xg, margins, seed) if len(good) else None
        top = []
        if ind is not None:
            order = np.argsort(ind["S1"])[::-1]
            top = [{"name": ranges.names[j], "S1": ind["S1"][j], "conf": ind["S1_conf"][j]}
                   for j in order[:5]]
        out["claims"].append({"id": cid, "claim": CLAIM_TEXT[cid], "holds": k, "decided": len(decided),
                              "fraction": p, "ci95": [lo, hi], "indices": ind, "top": top})
    # the Table 4 region
    hold3 = np.array([bool(sets[i]["holds"].get("3")) for i in good])
    region = {"all_cases": _region(ranges, Xg, hold3)}
    for case in ("case1", "case2", "case3"):
        h = np.array([bool(sets[i]["per_case_table4"].get(case)) for i in good])
        region[case] = _region(ranges, Xg, h)
    # how close the sets come: each level of the pattern on its own, and the best margin
    levels = {}
    for case in ("case1", "case2", "case3"):
        for lev in ("4", "5"):
            h = [bool(sets[i].get("per_level_table4", {}).get(case, {}).get(lev)) for i in good]
            p, lo, hi = wilson(sum(h), len(h))
            levels[f"{case}_level{lev}"] = {"holds": int(sum(h)), "n": len(h), "fraction": p,
                                            "ci95": [lo, hi]}
    region["by_level"] = levels
    m3 = [(sets[i]["margins"].get("3", -math.inf), i) for i in good]
    if m3:
        best_m, best_i = max(m3)
        region["closest"] = {"set": int(best_i), "margin": float(best_m),
                             "best_level4": {c: sets[best_i]["best"].get(f"swing_{c}_4")
                                             for c in ("case1", "case2", "case3")},
                             "best_level5": {c: sets[best_i]["best"].get(f"swing_{c}_5")
                                             for c in ("case1", "case2", "case3")},
                             "x": {n: float(X[best_i, j]) for j, n in enumerate(ranges.names)}}
    out["table4_region"] = region
    return out


def _region(ranges, X, holds):
    n, k = len(holds), int(np.sum(holds))
    p, lo, hi = wilson(k, n)
    r = {"holds": k, "n": n, "fraction": p, "ci95": [lo, hi], "box": {}, "by_quartile": {}}
    if k:
        for j, name in enumerate(ranges.names):
            xs = X[holds, j]
            r["box"][name] = [float(xs.min()), float(xs.max())]
    if n >= 8:
        for j, name in enumerate(ranges.names):
            q = np.quantile(X[:, j], [0.25, 0.5, 0.75])
            bins = np.digitize(X[:, j], q)
            r["by_quartile"][name] = [float(np.mean(holds[bins == b])) if np.any(bins == b) else None
                                      for b in range(4)]
    return r


def _fmt_ci(c):
    return f"{100 * c['fraction']:.1f} % [{100 * c['ci95'][0]:.1f}, {100 * c['ci95'][1]:.1f}]"


def write_report(result: dict, out, meta: dict) -> list:
    """``robustness.md``, ``robustness.png`` and ``table4_region.png`` into `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    files = []
    claims = result["claims"]
    # ---- figure: fraction holding per claim; the most important parameters
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1, 1.4]})
    ids = [c["id"] for c in claims]
    fr = np.array([c["fraction"] for c in claims], dtype=float)
    err = np.array([[c["fraction"] - c["ci95"][0], c["ci95"][1] - c["fraction"]] for c in claims]).T
    err = np.clip(np.nan_to_num(err), 0.0, None)
    fr = np.nan_to_num(fr)
    a1.bar([f"claim {i}" for i in ids], 100 * fr, yerr=100 * err, capsize=4, color="#4477aa")
    a1.set_ylim(0, 105)
    a1.set_ylabel("parameter sets where it holds (%)")
    a1.set_title(f"Claims decided by step 1 ({result['n_evaluated']} sets, 95 % Wilson)")
    names = []
    for c in claims:
        for t in c["top"][:3]:
            if t["name"] not in names:
                names.append(t["name"])
    if names:
        M = np.full((len(claims), len(names)), np.nan)
        for r, c in enumerate(claims):
            if c["indices"] is None:
                continue
            for j, n in enumerate(names):
                M[r, j] = c["indices"]["S1"][list(meta["names"]).index(n)]
        top = float(np.nanmax(M)) if np.any(np.isfinite(M)) else 1.0
        im = a2.imshow(np.clip(M, 0, 1), aspect="auto", cmap="viridis", vmin=0,
                       vmax=min(1.0, max(0.3, top)))
        a2.set_xticks(range(len(names)), names, rotation=45, ha="right")
        a2.set_yticks(range(len(claims)), [f"claim {i}" for i in ids])
        for r in range(M.shape[0]):
            for j in range(M.shape[1]):
                if np.isfinite(M[r, j]):
                    a2.text(j, r, f"{M[r, j]:.2f}", ha="center", va="center",
                            color="white" if M[r, j] < 0.6 * top else "black", fontsize=8)
        fig.colorbar(im, ax=a2, label="first-order Sobol' index S1 of the margin")
        a2.set_title("Which parameters decide each claim (RBD-FAST)")
    else:
        a2.text(0.5, 0.5, "no claim varies: no indices", ha="center", va="center")
        a2.set_axis_off()
    fig.tight_layout()
    p = out / "robustness.png"
    save_figure(fig, p, dpi=110)
    plt.close(fig)
    files.append(p)
    # ---- figure: the Table 4 region on the two parameters that decide claim 3 most
    X, margins3 = meta["X"], meta["margins3"]
    c3 = next(c for c in claims if c["id"] == 3)
    if c3["top"] and len(c3["top"]) >= 2:
        i, j = (list(meta["names"]).index(c3["top"][k]["name"]) for k in (0, 1))
        fig, ax = plt.subplots(figsize=(6, 4.6))
        m = np.asarray(margins3, dtype=float)
        sc = ax.scatter(X[:, i], X[:, j], c=np.clip(m, -3, 3), cmap="coolwarm_r", vmin=-3, vmax=3,
                        s=18, edgecolors=np.where(m > 0, "k", "none"))
        fig.colorbar(sc, ax=ax, label="claim 3 margin (> 0: Table 4 pattern in every case)")
        ax.set_xlabel(meta["names"][i])
        ax.set_ylabel(meta["names"][j])
        ax.set_title("Where the paper's Table 4 swing pattern appears")
        fig.tight_layout()
        p = out / "table4_region.png"
        save_figure(fig, p, dpi=110)
        plt.close(fig)
        files.append(p)
    # ---- markdown
    L = ["# Robustness of the paper's conclusions", "",
         f"{result['n_sets']} parameter sets of the Linkage Leg (a Latin hypercube, seed "
         f"{meta['seed']}) over the plausible ranges of `{meta['ranges']}`; each set is the three "
         f"cases of the paper. Step 1 of the study (127 subsets x {len(meta['phases'])} phases x 3 "
         f"cases) on each: {result['n_simulations']:,} simulations ({result['failed_runs']:,} runs "
         f"failed and were excluded from their level, as in the study), in {meta['wall']:.0f} s on "
         f"{meta['executor']}.", ""]
    if result["failed_sets"]:
        L += [f"{len(result['failed_sets'])} sets could not be evaluated: "
              + "; ".join(f"set {f['set']}: {f['error']}" for f in result["failed_sets"][:5]), ""]
    L += ["## How often each claim holds", "",
          "| claim | holds in | of | fraction [95 % Wilson] | deciding parameters (S1 of the margin) |",
          "|---|---|---|---|---|"]
    for c in claims:
        top = ", ".join(f"{t['name']} {t['S1']:.2f} ± {t['conf']:.2f}" for t in c["top"][:3]) or "none (no variation)"
        L.append(f"| {c['id']}. {c['claim']} | {c['holds']} | {c['decided']} | {_fmt_ci(c)} | {top} |")
    L += ["", "The criteria are the study's own (`bondleg/study/claims.py`). S1 is the first-order "
          "Sobol' index of the claim's margin (positive exactly where the claim holds), estimated by "
          "RBD-FAST from the same sample, ± its bootstrap 95 % half-width; an index whose interval "
          "reaches 0 is not distinguished from noise.", "", "## The paper's Table 4 pattern", ""]
    reg = result["table4_region"]
    a = reg["all_cases"]
    L.append(f"Step 1 finds level 4 keeping {{m1, m3}} and level 5 keeping {{m2}} in all three "
             f"cases in {a['holds']} of {a['n']} sets: {_fmt_ci(a)} of the plausible box.")
    for case in ("case1", "case2", "case3"):
        r = reg[case]
        L.append(f"- {case} alone: {r['holds']} of {r['n']} ({_fmt_ci(r)})")
    if a["holds"] and c3["top"]:
        L += ["", "Holding fraction by quartile of the deciding parameters (low to high):", ""]
        for t in c3["top"][:3]:
            q = a["by_quartile"].get(t["name"])
            if q:
                L.append(f"- `{t['name']}`: " + ", ".join("n/a" if v is None else f"{100 * v:.0f} %"
                                                          for v in q)
                         + f"; holding sets span {a['box'][t['name']][0]:.4g} .. "
                           f"{a['box'][t['name']][1]:.4g}")
    elif not a["holds"]:
        L += ["", "The pattern appears in no set: within these ranges, the reconstruction does not "
              "reach the paper's Table 4."]
    lv = reg.get("by_level", {})
    if lv:
        L += ["", "Each half of the pattern on its own (the level-4 best subset removes "
              "{m2, m4, I3, I4}; the level-5 best removes {m1, m3, m4, I3, I4}):", "",
              "| case | level 4 as the paper | level 5 as the paper |", "|---|---|---|"]
        for case in ("case1", "case2", "case3"):
            a4, a5 = lv[f"{case}_level4"], lv[f"{case}_level5"]
            L.append(f"| {case} | {a4['holds']} of {a4['n']} ({_fmt_ci(a4)}) | {a5['holds']} of "
                     f"{a5['n']} ({_fmt_ci(a5)}) |")
    cl = reg.get("closest")
    if cl:
        ratio = math.exp(-cl["margin"]) if cl["margin"] < 0 else None
        L += ["", f"Closest approach: set {cl['set']}, claim-3 margin {cl['margin']:.3g}"
              + (f" (the paper's subset costs {ratio:.3g}x the best one at its weakest level "
                 "and case)" if ratio else "") + "; its best level-4 subsets remove "
              + "; ".join(f"{c}: {{{', '.join(v or [])}}}" for c, v in cl["best_level4"].items())
              + "."]
    L += ["", "## The ranges", "", "| parameter | low | high | why |", "|---|---|---|---|"]
    for prm in result["parameters"]:
        L.append(f"| `{prm['name']}` | {prm['low']:g} | {prm['high']:g} | {prm['why']} |")
    L += ["", "Figures: `robustness.png` (fraction holding per claim; indices), "
          "`table4_region.png` (the claim-3 margin over its two deciding parameters). Per set: "
          "`robustness_sets.csv`."]
    p = out / "robustness.md"
    atomic_write(p, "\n".join(L) + "\n")
    files.append(p)
    return files
