"""The paper's study end to end, as a pipeline: setup, step 1, step 2, reduced graphs,
equivalent mechanisms, claims, report.

``run_study(StudyConfig(...))`` writes into ``out``:

- ``table4.csv``, ``table4.md``: the best subset per level, per case and phase (Table 4);
- ``ranking_<phase>_<case>.csv``: the step-2 ranking (importance, stage) at the analysed levels;
- ``equivalents.md``: the double pendulum (swing) and the SLIP (stance) against the leg, and
  the reduced graphs;
- ``claims.md``: the paper's ten claims, holds / does not hold / not evaluated, with the
  number behind each and its sensitivity to the reconstructed parameters;
- ``study.json``: a machine-readable summary, valid against ``docs/study.schema.json``;
- figures ``fig4_step.png`` ... ``fig11_slip.png``, analogues of the paper's Figs. 4-11.

Every finished part is stored under ``out/.parts/`` keyed by every input it depends on, so
an interrupted study resumes where it stopped and a changed input is recomputed.

Modules, in pipeline order: :mod:`.setup`, :mod:`.step1`, :mod:`.step2`, :mod:`.reduced`,
:mod:`.equivalents`, :mod:`.claims`, :mod:`.report` (and :mod:`.figures`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError
from leg_models import linkage_leg as LL

from . import claims as claims_mod
from . import equivalents, figures, reduced, report, step1, step2
from .html import write_html
from .setup import ANALYSED_LEVELS, Parts, Progress, StudyConfig, focus_case, resolve_cases

__all__ = ["StudyConfig", "Progress", "run_study", "validate_summary", "ANALYSED_LEVELS"]

validate_summary = report.validate_summary


def _base_key(cfg: StudyConfig) -> dict:
    """What every part depends on: the configuration, the leg model's source, the versions."""
    from bondleg import leg
    from codegen.generate import versions as _versions

    d = dataclasses.asdict(cfg)
    d.pop("out")
    d.pop("html")  # how the report is written, not what is computed
    d.pop("cases")  # each part carries its own case's values
    return {"config": d, "model": leg.leg_model().source_key(), "versions": _versions(),
            "study": 4}


def run_study(cfg: StudyConfig, progress: Progress | None = None) -> dict:
    """Run the whole study (see the module docstring); returns the ``study.json`` summary."""
    from bondleg import leg

    # ---- setup -----------------------------------------------------------------------------
    t_total = time.perf_counter()
    prog = progress or Progress(False)
    cfg.check()
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise ModelError(f"`--out {cfg.out}`: is a file, not a directory")
    cases = resolve_cases(cfg)
    focus = focus_case(cfg, cases)
    out.mkdir(parents=True, exist_ok=True)
    timings = {}
    t0 = time.perf_counter()
    prog.note("loading the compiled Linkage Leg (compiling it on the first run: about a minute)")
    cm = leg.compiled_leg()
    prog.note("warming the batch integrators")
    _warm(cm, cases[0])
    timings["compile_s"] = time.perf_counter() - t0
    parts = Parts(out, _base_key(cfg))
    summary: dict = {"format": "bondleg.study/4", "config": dataclasses.asdict(cfg),
                     "cases": [{"label": c.label, "source": c.lp.path} for c in cases],
                     "focus": focus.label, "step1": {}, "step2": {}, "equivalents": {},
                     "reduced": {}}

    # ---- step 1: the element sweep -----------------------------------------------------------
    step1_wall, n_sims = 0.0, 0
    for phase in cfg.phases:
        for case in cases:
            label = f"step 1: {phase}, {case.label}"

            def compute(case=case, phase=phase, label=label):
                res = step1.run(case, phase, cfg, progress=prog.bar(label, 127))
                return step1.summary(res, case, phase)

            part = parts.get(f"step1_{phase}_{case.label}", {"case": case.values_key()}, compute,
                             valid=step1.valid)
            summary["step1"][f"{phase}_{case.label}"] = part
            step1_wall += part["wall_time"]
            n_sims += part["n_simulations"]
    summary["table4"] = [r for k in summary["step1"] for r in summary["step1"][k]["rows"]]
    timings["step1_s"] = step1_wall
    timings["step1_simulations"] = n_sims

    # ---- step 2: energy rankings of the bonds that remain --------------------------------------
    t0 = time.perf_counter()
    jobs = [(ph, c, lv) for ph in cfg.phases for c in cases for lv in (0,) + ANALYSED_LEVELS[ph]]
    bar = prog.bar("step 2: energy rankings", len(jobs))
    for k, (phase, case, level) in enumerate(jobs):
        removed = step1.removed_at(summary["step1"][f"{phase}_{case.label}"], level) or []
        summary["step2"][f"{phase}_{case.label}_level{level}"] = parts.get(
            f"step2_{phase}_{case.label}_level{level}",
            {"case": case.values_key(), "removed": removed},
            lambda case=case, phase=phase, removed=removed: step2.run(case, phase, removed, cfg),
            valid=step2.valid)
        bar(k + 1, len(jobs))
    timings["step2_s"] = time.perf_counter() - t0
    summary["rankings"] = {k: {"removed": v.get("removed"), "n_stages": v.get("n_stages"),
                               "meaningful_stages": v.get("meaningful_stages"),
                               "kept": v.get("kept"), "rows": v.get("rows")}
                           for k, v in summary["step2"].items()}

    # ---- reduced graphs (focus case, analysed levels) ------------------------------------------
    t0 = time.perf_counter()
    if cfg.reduced:
        for phase in cfg.phases:
            for level in ANALYSED_LEVELS[phase]:
                key = f"{phase}_{focus.label}_level{level}"
                rk = summary["step2"][key]
                if "rows" not in rk:
                    continue
                variants = {}
                for rule in reduced.RULES:
                    if rule != "energy" and not reduced.deviates(variants["energy"]):
                        break  # the remedies are only needed where the energy rule strays
                    prog.note(f"reduced graph: {key} ({rule} rule)")
                    variants[rule] = parts.get(
                        f"reduced_{key}_{rule.replace('+', '_')}",
                        {"case": focus.values_key(), "ranking": rk},
                        lambda phase=phase, rk=rk, rule=rule: reduced.run(
                            focus, phase, rk["removed"], rk, cfg, rule),
                        valid=reduced.valid)
                summary["reduced"][key] = variants
    timings["reduced_s"] = time.perf_counter() - t0

    # ---- equivalent mechanisms ---------------------------------------------------------------
    t0 = time.perf_counter()
    eq = {"double_pendulum": {}, "slip": {}}
    for case in cases:
        vk = case.values_key()
        if "swing" in cfg.phases:
            for level in (4, 5):
                removed = step1.removed_at(summary["step1"][f"swing_{case.label}"], level) or []
                prog.note(f"double pendulum: swing, {case.label}, level {level}")
                eq["double_pendulum"][f"{case.label}_level{level}"] = parts.get(
                    f"dp_{case.label}_level{level}", {"case": vk, "removed": removed},
                    lambda case=case, level=level, removed=removed:
                        equivalents.double_pendulum_vs_leg(case, level, removed, cfg),
                    valid=equivalents.valid_dp)
            # the paper's level-4 leg ({m1, m3} kept), whatever this reproduction's step 1 found
            eq["double_pendulum"][f"{case.label}_paper_level4"] = parts.get(
                f"dp_{case.label}_paper_level4", {"case": vk},
                lambda case=case: equivalents.double_pendulum_vs_leg(
                    case, 4, ("m2", "m4", "I3", "I4"), cfg),
                valid=equivalents.valid_dp)
        if "stance" in cfg.phases:
            removed = step1.removed_at(summary["step1"][f"stance_{case.label}"], 6) or []
            prog.note(f"SLIP: stance, {case.label}")
            eq["slip"][case.label] = parts.get(
                f"slip_{case.label}", {"case": vk, "removed": removed},
                lambda case=case, removed=removed: equivalents.slip_vs_leg(case, removed, cfg),
                valid=equivalents.valid_slip)
    summary["equivalents"] = eq
    timings["equivalents_s"] = time.perf_counter() - t0

    # ---- claims, and how they move with the reconstructed parameters ----------------------------
    t0 = time.perf_counter()
    if cfg.sensitivity:
        summary["sensitivity"] = parts.get(
            "sensitivity", {"case": focus.values_key(), "focus": focus.label},
            lambda: claims_mod.sensitivity(focus, cfg, prog), valid=lambda v: isinstance(v, dict))
    timings["sensitivity_s"] = time.perf_counter() - t0
    summary["claims"] = claims_mod.evaluate(summary, cfg)

    # ---- report ------------------------------------------------------------------------------
    t0 = time.perf_counter()
    prog.note("figures and reports")
    summary["figures"] = figures.write_all(summary, out, cfg, focus)
    timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_total
    summary["timings"] = timings
    summary["parts"] = {"reused": parts.reused, "computed": parts.computed,
                        "rejected": parts.rejected}
    report.write(summary, out, cfg, [c.label for c in cases])
    if cfg.html:
        write_html(summary, out, cfg, [c.label for c in cases])
    return summary


def _warm(cm, case):
    """Load (or JIT-compile) the batch integrators, so step-1 timings are the simulations'."""
    from bondleg import leg

    x_w = LL.initial_state(case.lp, "stance", cm.state_names)[None, :]
    p_w = cm.params(**leg.phase_inputs(case.pset, "stance")[0])[None, :]
    for meth in ("dopri5", "rosenbrock23"):
        cm.simulate_batch(x_w, np.array([0.0, 1e-3]), p_w, events=False, method=meth)
