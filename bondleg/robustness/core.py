"""Drawing parameter sets of the Linkage Leg and running step 1 of the study on each.

A draw ``x`` (one row of a Latin hypercube over the ranges of ``ranges.toml``)
gives the three cases of the paper at once: the shipped case files with the
drawn geometry, masses, springs, ground model and gains written in, read back
through :func:`leg_models.parameters.parse_parameters` (so every derived
quantity, the touchdown angle and the hip inertia among them, is recomputed
and every check of a parameter file applies). Then, per case and phase, the
study's own step 1 (:func:`bondleg.study.step1.run`: 127 subsets, the same
grid, tolerances, hip-torque replay and cost) and the study's own claim
criteria (:func:`bondleg.study.claims.evaluate`) decide claims 1-5.

Each claim also gets a continuous *margin*, positive exactly when it holds
(``log`` ratios of step-1 costs, ``eps = 1e-12``)::

    1  min over phase, case, level 1..6 of log(min J over subsets with mrobot
                                              / min J over subsets without it)
    2  +1 if it holds, -1 if not (a yes/no pattern across the cases)
    3  min over cases of log(min J of the other subsets / J(target)) at level 4
       (target: remove m2, m4, I3, I4) and level 5 (remove m1, m3, m4, I3, I4)
    4  min over cases of log(min(rms_5, rms_6) / (3 rms_4)),  rms_l = sqrt(J_best,l / n)
    5  min over cases of min(log(2 deg / max_{l<=5} rms_l), log(rms_6 / max_{l<=5} rms_l))
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError
from bondgraph.files import read_input
from leg_models import linkage_leg as LL
from leg_models.parameters import case_path, parse_parameters

__all__ = ["Ranges", "load_ranges", "DEFAULT_RANGES", "draw", "cases_for", "evaluate_set",
           "CLAIM_IDS", "RobustnessConfig"]

DEFAULT_RANGES = Path(__file__).resolve().parent / "ranges.toml"
RANGES_FORMAT = "bondleg.robustness_ranges/1"
#: the claims step 1 decides
CLAIM_IDS = (1, 2, 3, 4, 5)
_SHARED = ("a1", "a2", "a4", "a5", "x3", "mrobot", "k_knee", "k_ground", "c_ground", "kp", "kd")
_CASES = ("case1", "case2", "case3")
_EPS = 1e-12
_CLIP = 30.0


@dataclass(frozen=True)
class Ranges:
    """The plausible ranges: drawn parameters, ties and checked orderings."""

    names: tuple
    low: np.ndarray
    high: np.ndarray
    why: tuple
    ties: tuple  # ((name, equals, why), ...)
    orders: tuple  # ((heavier, lighter), ...)
    source: str
    digest: str

    @property
    def bounds(self) -> list:
        return [[float(a), float(b)] for a, b in zip(self.low, self.high)]

    def values(self, x) -> dict:
        """Drawn values by name, ties resolved."""
        v = {n: float(x[i]) for i, n in enumerate(self.names)}
        for name, eq, _ in self.ties:
            v[name] = v[eq]
        return v


def _allowed(name: str) -> bool:
    if name in _SHARED:
        return True
    case, _, m = name.partition(".")
    return case in _CASES and m in ("m1", "m2", "m3", "m4")


def load_ranges(path=None) -> Ranges:
    """Read and check a ranges file (default: the shipped ``ranges.toml``).

    Raises
    ------
    ModelError
        Naming the file and the entry: unknown names, empty ranges, ties to
        undrawn names, or orderings the ranges do not guarantee.
    """
    path = Path(path) if path is not None else DEFAULT_RANGES
    try:
        raw = read_input(path, "ranges file", binary=True)
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ModelError(f"ranges file {path}: not valid TOML ({err})") from None
    problems = []
    if data.get("format") != RANGES_FORMAT:
        problems.append(f"`format` must be {RANGES_FORMAT!r}, found {data.get('format')!r}")
    names, low, high, why = [], [], [], []
    for k, p in enumerate(data.get("parameter", [])):
        where = f"parameter #{k + 1}"
        if not isinstance(p, dict) or not isinstance(p.get("name"), str):
            problems.append(f"{where}: needs `name`, `low`, `high`, `why`")
            continue
        n = p["name"]
        where = f"parameter `{n}`"
        if not _allowed(n):
            problems.append(f"{where}: unknown; use {', '.join(_SHARED)} or case<1|2|3>.m<1..4>")
            continue
        if n in names:
            problems.append(f"{where}: given twice")
            continue
        lo, hi = p.get("low"), p.get("high")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   for v in (lo, hi)):
            problems.append(f"{where}: `low` and `high` must be finite numbers")
            continue
        if not lo < hi:
            problems.append(f"{where}: the range [{lo}, {hi}] is empty; `low` must be below `high`")
            continue
        if lo < 0:
            problems.append(f"{where}: `low` = {lo} is negative")
            continue
        if not isinstance(p.get("why"), str) or not p["why"].strip():
            problems.append(f"{where}: give a `why` (the justification of the range)")
            continue
        names.append(n)
        low.append(float(lo))
        high.append(float(hi))
        why.append(p["why"].strip())
    ties = []
    for t in data.get("tie", []):
        n, eq = t.get("name"), t.get("equals")
        if not (isinstance(n, str) and _allowed(n) and isinstance(eq, str) and eq in names):
            problems.append(f"tie `{n}` = `{eq}`: both must be masses, `equals` a drawn parameter")
            continue
        if n in names:
            problems.append(f"tie `{n}`: is also drawn; a tied parameter is not drawn")
            continue
        ties.append((n, eq, str(t.get("why", ""))))
    span = {n: (lo, hi) for n, lo, hi in zip(names, low, high)}
    for n, eq, _ in ties:
        span[n] = span[eq]
    orders = []
    for o in data.get("order", []):
        a, b = o.get("heavier"), o.get("lighter")
        if a not in span or b not in span:
            problems.append(f"order `{a}` > `{b}`: both must be drawn or tied parameters")
            continue
        if not span[a][0] > span[b][1]:
            problems.append(f"order `{a}` > `{b}`: not guaranteed by the ranges ({a} can be "
                            f"{span[a][0]:g}, {b} can be {span[b][1]:g}); make them disjoint")
            continue
        orders.append((a, b))
    if not names:
        problems.append("no [[parameter]] to draw")
    if problems:
        n = len(problems)
        raise ModelError(f"ranges file {path}: {n} problem{'s' if n != 1 else ''}:\n"
                         + "\n".join(f"  - {p}" for p in problems))
    return Ranges(tuple(names), np.array(low), np.array(high), tuple(why), tuple(ties),
                  tuple(orders), str(path), hashlib.sha256(raw).hexdigest())


def draw(ranges: Ranges, n: int, seed: int = 0) -> np.ndarray:
    """`n` parameter sets: a scrambled Latin hypercube over the ranges, shape (n, D)."""
    from scipy.stats import qmc

    if n < 1:
        raise ModelError(f"`--n {n}`: draw at least one parameter set")
    u = qmc.LatinHypercube(len(ranges.names), seed=seed).random(n)
    return ranges.low + u * (ranges.high - ranges.low)


def _case_data(case: str) -> dict:
    return json.loads(case_path(case).read_text(encoding="utf-8"))


def cases_for(ranges: Ranges, x, label: str = "draw"):
    """The three :class:`bondleg.study.setup.Case` objects of one draw (checked on reading)."""

    from ..study.setup import Case

    v = ranges.values(x)
    out = []
    for case in _CASES:
        d = copy.deepcopy(_case_data(case))
        geo, mas, ine = d["geometry"], d["masses"], d["inertias"]
        if "a1" in v:
            geo["a1_m"] = v["a1"]
        if "a2" in v:
            geo["a2_m"] = v["a2"]
        if "a4" in v:
            geo["a4_m"] = v["a4"]
        if "a5" in v:
            geo["a5_m"] = v["a5"]
        # the parallelogram
        geo["a3_m"] = geo["a1_m"] - geo["a2_m"]
        geo["a6_m"] = geo["a2_m"]
        geo["a7_m"] = geo["a5_m"] + geo["a6_m"]
        geo["a8_m"] = geo["a4_m"]
        if "x3" in v:
            geo["x3_m"] = v["x3"]
        if "mrobot" in v:
            mas["mrobot_kg"] = v["mrobot"]
        for k in ("m1", "m2", "m3", "m4"):
            if f"{case}.{k}" in v:
                mas[f"{k}_kg"] = v[f"{case}.{k}"]
        lengths = {"1": geo["a1_m"], "2": geo["a4_m"], "3": geo["a7_m"], "4": geo["a8_m"]}
        for k, length in lengths.items():
            ine[f"l{k}_m"] = length
            ine[f"I{k}_kg_m2"] = mas[f"m{k}_kg"] * length**2 / 12.0
        st = d["stance"]
        for name, field_ in (("k_knee", "knee_spring_N_m_per_deg"), ("k_ground", "ground_k_N_per_m"),
                             ("c_ground", "ground_c_N_s_per_m")):
            if name in v:
                st[field_] = v[name]
        # the stance toe offset keeps its direction and takes the new leg's reach
        ist = st["initial_state"]
        th2 = math.radians(ist["th2_deg"])
        reach = abs((geo["a1_m"] + geo["a5_m"]) + geo["a4_m"] * complex(math.cos(th2), math.sin(th2)))
        tx, ty = ist["toe_from_hip_m"]
        r0 = math.hypot(tx, ty)
        ist["toe_from_hip_m"] = [tx * reach / r0, ty * reach / r0]
        law = d["swing"]["hip_torque_law"]
        if "kp" in v or "kd" in v:
            kp = v.get("kp", law.get("kp_per_s2"))
            kd = v.get("kd", law.get("kd_per_s"))
            for k in ("omega_n_rad_s", "zeta"):
                law.pop(k, None)
            law["kp_per_s2"], law["kd_per_s"] = kp, kd
        lp = parse_parameters(d, source=f"{label} ({case})")
        out.append(Case(case, f"{label}:{case}", lp, LL.parameter_set(lp)))
    return out


@dataclass(frozen=True)
class RobustnessConfig:
    """What the robustness study runs.

    Attributes
    ----------
    n : int
        Parameter sets drawn.
    seed : int
    dt, rtol, atol : float
        Step 1's grid and tolerances (the study's defaults).
    phases : tuple of str
    """

    n: int = 128
    seed: int = 0
    dt: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-10
    phases: tuple = ("swing", "stance")


def _margin_claim1(results) -> float:
    m = math.inf
    for res in results:
        for lev in range(1, 7):
            with_r = [res.costs[i] for i in range(res.n_subsets)
                      if res.level[i] == lev and "mrobot" in res.subsets[i] and res.status[i] >= 0]
            without = [res.costs[i] for i in range(res.n_subsets)
                       if res.level[i] == lev and "mrobot" not in res.subsets[i]
                       and res.status[i] >= 0]
            if not without:
                return -_CLIP
            if not with_r:
                continue
            m = min(m, math.log((min(with_r) + _EPS) / (min(without) + _EPS)))
    return float(np.clip(m, -_CLIP, _CLIP))


_T4 = ("m2", "m4", "I3", "I4")
_T5 = ("m1", "m3", "m4", "I3", "I4")


def _margin_claim3(swing: dict) -> float:
    m = math.inf
    for res in swing.values():
        for lev, target in ((4, _T4), (5, _T5)):
            ti = res.index(target)
            others = [res.costs[i] for i in range(res.n_subsets)
                      if res.level[i] == lev and i != ti and res.status[i] >= 0]
            if res.status[ti] < 0:
                return -_CLIP
            if others:
                m = min(m, math.log((min(others) + _EPS) / (res.costs[ti] + _EPS)))
    return float(np.clip(m, -_CLIP, _CLIP))


def _rms(res, lev):
    b = res.best.get(lev)
    if b is None:
        return math.inf
    return math.sqrt(res.costs[b] / max(int(res.n_common[0]), 1))


def _margin_claim4(swing: dict) -> float:
    m = math.inf
    for res in swing.values():
        r4, r5, r6 = (_rms(res, lv) for lv in (4, 5, 6))
        m = min(m, math.log((min(r5, r6) + _EPS) / (3 * r4 + _EPS)))
    return float(np.clip(m, -_CLIP, _CLIP))


def _margin_claim5(stance: dict) -> float:
    m = math.inf
    for res in stance.values():
        r = [_rms(res, lv) for lv in range(1, 7)]
        top = max(r[:5])
        m = min(m, math.log((2.0 + _EPS) / (top + _EPS)), math.log((r[5] + _EPS) / (top + _EPS)))
    return float(np.clip(m, -_CLIP, _CLIP))


def evaluate_set(ranges: Ranges, x, cfg: RobustnessConfig, label: str = "draw") -> dict:
    """Step 1 of the study on the three cases of one draw, and claims 1-5 (JSON-ready).

    Returns
    -------
    dict
        ``ok`` (False: the set could not be built or its reference run failed,
        ``error`` says why), ``holds`` {claim id: bool or None}, ``margins``,
        ``best`` (the best subset per phase, case and level), ``per_case_table4``
        (whether each case alone shows the paper's Table 4 swing pattern),
        ``n_simulations``, ``failed_runs``.
    """
    from reduction.errors import ReductionError

    from ..study import claims as claims_mod
    from ..study import step1
    from ..study.setup import StudyConfig

    scfg = StudyConfig(phases=tuple(cfg.phases), dt=cfg.dt, rtol=cfg.rtol, atol=cfg.atol,
                       reduced=False, sensitivity=False)
    try:
        cases = cases_for(ranges, x, label)
    except ModelError as err:
        return {"ok": False, "error": " ".join(str(err).split())}
    summary = {"table4": [], "step1": {}, "step2": {}, "equivalents": {}}
    results = {ph: {} for ph in cfg.phases}
    n_sims = failed = 0
    for phase in cfg.phases:
        for case in cases:
            try:
                res = step1.run(case, phase, scfg)
            except (ReductionError, ModelError) as err:
                return {"ok": False, "error": f"{phase}, {case.label}: {' '.join(str(err).split())}"}
            results[phase][case.label] = res
            part = step1.summary(res, case, phase)
            summary["step1"][f"{phase}_{case.label}"] = part
            summary["table4"].extend(part["rows"])
            n_sims += res.n_simulations
            failed += int(np.sum(res.status < 0))
    claims = {c["id"]: c["holds"] for c in claims_mod.evaluate(summary, scfg)}
    holds = {str(k): claims.get(k) for k in CLAIM_IDS}
    margins = {}
    allres = [r for ph in results.values() for r in ph.values()]
    margins["1"] = _margin_claim1(allres)
    if "swing" in results:
        margins["2"] = 1.0 if holds["2"] else -1.0
        margins["3"] = _margin_claim3(results["swing"])
        margins["4"] = _margin_claim4(results["swing"])
    if "stance" in results:
        margins["5"] = _margin_claim5(results["stance"])
    best = {f"{ph}_{c}_{lv}": list(r.best_subset(lv) or ["(failed)"]) for ph, d in results.items()
            for c, r in d.items() for lv in r.levels}
    per_case, per_level = {}, {}
    for c, r in results.get("swing", {}).items():
        k4, k5 = set(r.best_subset(4) or ()), set(r.best_subset(5) or ())
        per_case[c] = k4 == set(_T4) and k5 == set(_T5)
        per_level[c] = {"4": k4 == set(_T4), "5": k5 == set(_T5)}
    return {"ok": True, "holds": holds, "margins": margins, "best": best,
            "per_case_table4": per_case, "per_level_table4": per_level,
            "n_simulations": int(n_sims), "failed_runs": int(failed)}


@dataclass(frozen=True)
class _Task:
    ranges: Ranges
    cfg: RobustnessConfig


def _chunk(task: _Task, chunk) -> list:
    """Worker: evaluate the sets of one chunk (indices and their draws)."""
    idx, X = chunk
    return [evaluate_set(task.ranges, x, task.cfg, label=f"draw {int(i)}") for i, x in zip(idx, X)]
