"""The paper's ten qualitative claims, decided on this study's numbers, and their sensitivity.

Each claim is "holds", "does not hold" or "not evaluated" (no simulation behind it), with
the numbers it was decided on. The sensitivity re-runs step 1 and the equivalent
mechanisms for the focus case with the reconstructed parameters perturbed, and says
which claims then hold.
"""

from __future__ import annotations

import dataclasses
import math

from leg_models import linkage_leg as LL

from . import step1
from .equivalents import double_pendulum_vs_leg, slip_vs_leg
from .setup import Case

__all__ = ["evaluate", "sensitivity", "SENSITIVITY_VARIANTS"]


def _g(v):
    return "n/a" if v is None else f"{v:.3g}"


def _best(summary, phase, case, level):
    for r in summary["table4"]:
        if r["phase"] == phase and r["case"] == case and r["level"] == level:
            return r
    return None


def _rms(cost, n):
    return math.sqrt(cost / max(n, 1)) if cost is not None else None


def evaluate(s: dict, cfg) -> list:
    """The paper's ten claims, each holds / does not hold / not evaluated, with its evidence.

    A claim is only decided on evidence: with no simulation behind it, it is
    ``None`` (not evaluated), never "holds".
    """
    S = set(LL.ELEMENTS)
    claims = []

    def add(cid, text, holds, evidence, sensitivity):
        claims.append({"id": cid, "claim": text, "holds": holds, "evidence": evidence,
                       "sensitivity": sensitivity})

    rows = [r for r in s["table4"] if r["removed"] is not None]
    cases = list(dict.fromkeys(r["case"] for r in s["table4"]))
    sens = s.get("sensitivity", {})

    def sens_line(cid):
        vals = [f"{name}: {'holds' if v.get(str(cid)) else 'does not hold'}" for name, v in sens.items()
                if str(cid) in v]
        return "; ".join(vals) if vals else "not re-checked"

    # 1 mrobot never removed
    bad = [(r["phase"], r["case"], r["level"]) for r in rows if "mrobot" in r["removed"] and r["level"] < 7]
    add(1, "mrobot is never removed, in any case or phase", (not bad) if rows else None,
        "mrobot removed at " + ", ".join(f"{p} {c} level {l}" for p, c, l in bad) if bad
        else (f"mrobot kept in all {len(rows)} best subsets (levels 0-6)" if rows else "no step-1 results"),
        sens_line(1))
    if "swing" in cfg.phases:
        # 2 lower levels differ between cases, higher agree
        def sets(level):
            return {c: tuple(sorted((_best(s, "swing", c, level) or {}).get("removed") or ())) for c in cases}
        low_differ = [lv for lv in (1, 2, 3) if len(set(sets(lv).values())) > 1]
        high_agree = [lv for lv in (4, 5, 6) if len(set(sets(lv).values())) == 1]
        holds2 = len(cases) > 1 and bool(low_differ) and len(high_agree) == 3
        add(2, "Swing: lower levels differ between cases; higher levels agree across cases", holds2 if len(cases) > 1 else None,
            f"levels 1-3 differing between cases: {low_differ or 'none'}; levels 4-6 agreeing: {high_agree}"
            + ("" if len(cases) > 1 else " (one case only: not testable)"), sens_line(2))
        # 3 level 4 keeps {m1, m3}; level 5 keeps {m2}
        ok3, ev3 = True, []
        for c in cases:
            k4 = S - set((_best(s, "swing", c, 4) or {}).get("removed") or S)
            k5 = S - set((_best(s, "swing", c, 5) or {}).get("removed") or S)
            ok3 &= (k4 - {"mrobot"} == {"m1", "m3"}) and (k5 - {"mrobot"} == {"m2"})
            ev3.append(f"{c}: level 4 keeps {sorted(k4)}, level 5 keeps {sorted(k5)}")
        add(3, "Swing: level 4 keeps {m1, m3}; level 5 keeps {m2}", ok3 if ev3 else None,
            "; ".join(ev3) or "no swing results", sens_line(3))
        # 4 levels 5, 6 deviate clearly; 4 stays close
        ev4, ok4 = [], True
        for c in cases:
            n = len(s["step1"][f"swing_{c}"]["trajectories"]["0"]["t"])
            rms = {lv: _rms((_best(s, "swing", c, lv) or {}).get("cost"), n) for lv in (4, 5, 6)}
            ok4 &= None not in rms.values() and rms[5] > 3 * rms[4] and rms[6] > 3 * rms[4]
            ev4.append(f"{c}: RMS deviation (deg) level 4 {_g(rms[4])}, 5 {_g(rms[5])}, 6 {_g(rms[6])}")
        add(4, "Swing: levels 5 and 6 deviate clearly from the original; level 4 stays close",
            ok4 if ev4 else None,
            "; ".join(ev4) + " (criterion: levels 5 and 6 over 3x the RMS deviation of level 4)", sens_line(4))
    if "stance" in cfg.phases:
        ev5, ok5 = [], True
        for c in cases:
            n = len(s["step1"][f"stance_{c}"]["trajectories"]["0"]["t"])
            rms = {lv: _rms((_best(s, "stance", c, lv) or {}).get("cost"), n) for lv in range(1, 7)}
            worst = max(rms, key=lambda k: rms[k] or 0)
            small = all((rms[lv] or 0) < 2.0 for lv in range(1, 6))
            ok5 &= small and worst == 6
            ev5.append(f"{c}: RMS (deg) " + ", ".join(f"L{k} {_g(v)}" for k, v in rms.items()))
        add(5, "Stance: nearly unchanged at every level; removing all leg elements deviates most",
            ok5 if ev5 else None,
            "; ".join(ev5) + " (criterion: levels 1-5 under 2 deg RMS, level 6 the largest)", sens_line(5))
    # 6 step 2 alone ranks all links as important
    ev6, ok6 = [], True
    for key, rk in s["step2"].items():
        if not key.endswith("_level0"):
            continue
        kept = set(rk.get("kept", []))
        links = {body: any(b.startswith(f"{body}.") and b.endswith((".mx", ".my", ".J")) for b in kept)
                 for body in ("thigh", "tibia", "foot", "tendon")}
        ok6 &= all(links.values())
        ev6.append(f"{key}: links with an inertia bond in the kept stages: "
                   f"{[b for b, v in links.items() if v]}")
    add(6, "Step 2 alone (without step 1) ranks all links as important", ok6 if ev6 else None,
        "; ".join(ev6) or "not run", "depends on the kept-stage count (here " + str(cfg.stages) + ")")
    # 7 level 4 -> DP with both links massive; level 5 -> massless first link
    ev7, ok7 = [], None
    dpk = s["equivalents"].get("double_pendulum", {})
    if dpk:
        ok7 = True
        for c in cases:
            a, b = dpk.get(f"{c}_level4"), dpk.get(f"{c}_level5")
            if not a or not b:
                continue
            ok7 &= a["structure"] == "both links massive" and b["structure"] == "massless first link"
            ev7.append(f"{c}: level 4 keeps {', '.join(a['kept'])} -> {a['structure']}; level 5 keeps "
                       f"{', '.join(b['kept'])} -> {b['structure']}")
    add(7, "Swing level 4 reduces to a double pendulum with both links massive; level 5 to one with a massless first link",
        ok7 if ev7 else None, "; ".join(ev7) or "not run (needs swing)", "follows claim 3: it holds exactly when level 4 keeps m1 and m3")
    # 8 DP within 10 % / 5 %
    dp = s["equivalents"].get("double_pendulum", {})
    if dp:
        ours = {k: v for k, v in dp.items() if k.endswith("_level4") and "paper" not in k}
        paper = {k: v for k, v in dp.items() if k.endswith("paper_level4")}
        ok8 = all(v["hip_max_diff_pct"] <= 10 and v["knee_max_diff_pct"] <= 5 for v in ours.values()) \
            if ours else None
        ev8 = "this study's level-4 leg: " + "; ".join(
            f"{k.rsplit('_', 1)[0]} (keeps {', '.join(v['kept'])}; {v['structure']}): hip {v['hip_max_diff_pct']:.3g} %, "
            f"knee {v['knee_max_diff_pct']:.3g} % of range" for k, v in ours.items())
        ev8 += ". The paper's level-4 leg ({m1, m3} kept): " + "; ".join(
            f"{k.rsplit('_paper', 1)[0]}: hip {v['hip_max_diff_pct']:.3g} %, knee {v['knee_max_diff_pct']:.3g} %"
            for k, v in paper.items())
        add(8, "The double pendulum is within 10 % (hip) and 5 % (knee) of the level-4 leg", ok8, ev8, sens_line(8))
    # 9 stance level 6 -> SLIP within 0.02 m
    sl = s["equivalents"].get("slip", {})
    r6 = next((v for k, v in s["step2"].items() if k.startswith("stance_") and k.endswith("_level6")
               and "kept" in v), None)
    if sl:
        kept = set(r6.get("kept", [])) if r6 else set()
        has = {"body": any(b.startswith("robot.m") for b in kept), "knee spring": "knee_spring" in kept,
               "ground": any(b.startswith("ground_") for b in kept)}
        d = {k: v["derived"]["max_diff_m"] for k, v in sl.items()}
        f = {k: v["fitted"]["max_diff_m"] for k, v in sl.items()}
        ok9 = all(has.values()) and all(v <= 0.02 for v in d.values())
        add(9, "Stance level 6 leaves body mass, knee spring and ground model: a SLIP within 0.02 m", ok9,
            f"kept stages hold {', '.join(k for k, v in has.items() if v) or 'none of them'}; SLIP body position "
            f"max difference with the derived stiffness: " + ", ".join(f"{k} {v:.3g} m" for k, v in d.items())
            + "; with a fitted stiffness: " + ", ".join(f"{k} {v:.3g} m" for k, v in f.items()), sens_line(9))
    # 10 r = 1.5 gives two or three meaningful stages
    ms = {k: v.get("meaningful_stages") for k, v in s["step2"].items() if "rows" in v and not k.endswith("_level0")}
    ok10 = all(v in (2, 3) for v in ms.values()) if ms else None
    add(10, "r = 1.5 yields two or three meaningful stages", ok10,
        ("stages with importance >= 1 % of the top: " + ", ".join(f"{k} {v}" for k, v in ms.items()))
        if ms else "no step-2 ranking at an analysed level",
        "depends on which bonds are analysed (here every bond) and on the 1 % reading of 'meaningful'")
    have = {c["id"] for c in claims}
    for cid, (text, needs) in CLAIMS.items():
        if cid not in have:
            add(cid, text, None, f"not evaluated: the study ran no {needs}", "not re-checked")
    claims.sort(key=lambda c: c["id"])
    return claims


#: claim id -> (text, what deciding it needs)
CLAIMS = {
    1: ("mrobot is never removed, in any case or phase", "step 1"),
    2: ("Swing: lower levels differ between cases; higher levels agree across cases", "swing"),
    3: ("Swing: level 4 keeps {m1, m3}; level 5 keeps {m2}", "swing"),
    4: ("Swing: levels 5 and 6 deviate clearly from the original; level 4 stays close", "swing"),
    5: ("Stance: nearly unchanged at every level; removing all leg elements deviates most", "stance"),
    6: ("Step 2 alone (without step 1) ranks all links as important", "step 2"),
    7: ("Swing level 4 reduces to a double pendulum with both links massive; level 5 to one "
        "with a massless first link", "swing"),
    8: ("The double pendulum is within 10 % (hip) and 5 % (knee) of the level-4 leg", "swing"),
    9: ("Stance level 6 leaves body mass, knee spring and ground model: a SLIP within 0.02 m",
        "stance"),
    10: ("r = 1.5 yields two or three meaningful stages", "step 2"),
}


SENSITIVITY_VARIANTS = {
    "masses +20%": lambda lp: dataclasses.replace(
        lp, **{k: 1.2 * getattr(lp, k) for k in ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4")}),
    "masses -20%": lambda lp: dataclasses.replace(
        lp, **{k: 0.8 * getattr(lp, k) for k in ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4")}),
    "x3 = 0.5 (m3 at O2)": lambda lp: dataclasses.replace(lp, x3=0.5),
    "mrobot 5 kg": lambda lp: dataclasses.replace(lp, mrobot=5.0),
}


def sensitivity(focus, cfg, progress=None) -> dict:
    """Claims 1, 3, 4, 5, 8, 9 re-checked on the focus case with perturbed reconstructed parameters."""

    out = {}
    for k, (name, fn) in enumerate(SENSITIVITY_VARIANTS.items()):
        if progress is not None:
            progress.note(f"sensitivity {k + 1}/{len(SENSITIVITY_VARIANTS)}: {focus.label}, {name}")
        lp = fn(focus.lp)
        case = Case(f"{focus.label} {name}", focus.ref, lp, LL.parameter_set(lp))
        res = {}
        if "swing" in cfg.phases:
            sw = step1.run(case, "swing", cfg)
            k4 = set(LL.ELEMENTS) - set(sw.best_subset(4) or ())
            k5 = set(LL.ELEMENTS) - set(sw.best_subset(5) or ())
            c = {lv: sw.costs[sw.best[lv]] if sw.best.get(lv) is not None else math.inf for lv in (4, 5, 6)}
            res["3"] = k4 - {"mrobot"} == {"m1", "m3"} and k5 - {"mrobot"} == {"m2"}
            res["4"] = bool(c[5] > 9 * c[4] and c[6] > 9 * c[4])
            res["1"] = all("mrobot" not in (sw.best_subset(lv) or ()) for lv in range(7))
            dp = double_pendulum_vs_leg(case, 4, sw.best_subset(4) or (), cfg)
            res["8"] = dp["hip_max_diff_pct"] <= 10 and dp["knee_max_diff_pct"] <= 5
            res["8_numbers"] = [dp["hip_max_diff_pct"], dp["knee_max_diff_pct"]]
        if "stance" in cfg.phases:
            st = step1.run(case, "stance", cfg)
            n = max(len(st.t), 1)
            rms = {lv: math.sqrt(st.costs[st.best[lv]] / n) if st.best.get(lv) is not None else math.inf
                   for lv in range(1, 7)}
            res["5"] = all(rms[lv] < 2.0 for lv in range(1, 6)) and max(rms, key=rms.get) == 6
            res["1"] = res.get("1", True) and all("mrobot" not in (st.best_subset(lv) or ()) for lv in range(7))
            sl = slip_vs_leg(case, st.best_subset(6) or (), cfg)
            res["9"] = sl["derived"]["max_diff_m"] <= 0.02
            res["9_numbers"] = [sl["derived"]["max_diff_m"], sl["fitted"]["max_diff_m"]]
        out[name] = res
    return out
