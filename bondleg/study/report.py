"""The study's reports: Table 4, rankings, equivalents, claims (markdown and CSV) and study.json.

``study.json`` is checked against the JSON Schema shipped as ``docs/study.schema.json``
(also in the package as ``bondleg/study/study.schema.json``) with the jsonschema
library, so other tools can check it too.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from bondgraph.errors import ModelError

from .setup import ANALYSED_LEVELS, atomic_write, json_default

__all__ = ["write", "schema", "validate_summary", "SCHEMA_PATH"]

SCHEMA_PATH = Path(__file__).with_name("study.schema.json")


def schema() -> dict:
    """The JSON Schema of ``study.json``."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


def validate_summary(data: dict) -> None:
    """Check a ``study.json`` document against :func:`schema`; a ModelError names the field."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    errors = sorted(validator.iter_errors(data), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = "$" + "".join(f"[{p!r}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ModelError(f"study.json: `{where}`: {e.message}{more}")


def _fmt(v, spec=".3g", none="n/a"):
    return none if v is None else format(v, spec)


def table4_md(rows, case_labels) -> str:
    out = ["# Table 4: element simplification results", "",
           "Best subset per level: the elements of S = {m1, m2, m3, m4, mrobot, I3, I4} removed, "
           "and the cost J in deg^2 on the common 1 ms grid (see study.json for the exact rule).", ""]
    for phase in ("swing", "stance"):
        pr = [r for r in rows if r["phase"] == phase]
        if not pr:
            continue
        cases = [c for c in case_labels if any(r["case"] == c for r in pr)]
        out += [f"## {phase}", "", "| level | " + " | ".join(f"{c}: removed (J)" for c in cases) + " |",
                "|---|" + "---|" * len(cases)]
        for lv in sorted({r["level"] for r in pr}):
            cells = []
            for c in cases:
                r = next((x for x in pr if x["case"] == c and x["level"] == lv), None)
                if r is None or r["removed"] is None:
                    cells.append("(all failed)")
                else:
                    cost = "0" if not r["cost"] else f"{r['cost']:.3g}"
                    cells.append(f"{', '.join(r['removed']) or '(none)'} ({cost})")
            out.append(f"| {lv} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def claims_md(claims, reduced: dict) -> str:
    out = ["# The paper's claims, reproduced", "",
           "Each claim of the paper with the number behind it. The Linkage Leg's geometry, masses, "
           "initial states and joint laws are a reconstruction (the paper lost its Tables 1-4; see "
           "docs/reconstruction.md); they were not tuned to make any claim pass. A claim with no "
           "simulation behind it is 'not evaluated'.", ""]
    for c in claims:
        verdict = {True: "holds", False: "does not hold", None: "not evaluated"}[c["holds"]]
        out += [f"## {c['id']}. {c['claim']}", "", f"**{verdict}.** {c['evidence']}", "",
                f"Sensitivity: {c['sensitivity']}", ""]
    finding = method_finding(reduced)
    if finding:
        out += ["## A finding about the method", "", finding, ""]
    return "\n".join(out)


def method_finding(reduced: dict) -> str:
    """What the reduced graphs say about the energy ranking (a stiff element ranked low)."""
    lines = []
    for key, variants in reduced.items():
        e = variants.get("energy", {})
        dev = max(e.get("max_diff_hip_deg", 0.0), e.get("max_diff_knee_deg", 0.0))
        if e.get("status") == "failed" or dev <= 1.0:
            continue
        ground = [b for b in e.get("cut_elements", []) if b.startswith("ground_")]
        parts = [f"The reduced graph of {key.replace('_', ' ')} cut by the energy ranking deviates "
                 f"from the leg by {_fmt(e.get('max_diff_hip_deg'))} deg at the hip and "
                 f"{_fmt(e.get('max_diff_knee_deg'))} deg at the knee."]
        if ground:
            parts.append(
                f"It removes {', '.join(ground)}: one direction of the toe-ground contact. A stiff "
                "contact holds the toe with large forces and small displacements, so it stores "
                "little energy in that direction and ranks low, although removing it lets the toe "
                "slide and changes the motion. Energy alone does not see force paths.")
        for rule in ("energy+components", "activity"):
            v = variants.get(rule)
            if not v:
                continue
            if v.get("status") == "failed":
                parts.append(f"With the {rule} rule the reduced graph fails: {v.get('message')}.")
            else:
                parts.append(
                    f"With the {rule} rule it removes {v['cut']} elements and deviates by "
                    f"{_fmt(v.get('max_diff_hip_deg'))} deg (hip) and "
                    f"{_fmt(v.get('max_diff_knee_deg'))} deg (knee).")
        lines.append(" ".join(parts))
    if lines:
        lines.append("The `energy+components` rule keeps the x and y components of one physical "
                     "element (a contact's two springs, a body's two inertias) together; the "
                     "`activity` rule keeps what the MORA activity index puts in its 99 %.")
    return "\n\n".join(lines)


def equivalents_md(eq: dict, reduced: dict, focus: str) -> str:
    out = ["# Equivalent mechanisms", ""]
    for k, v in eq.get("double_pendulum", {}).items():
        out += [f"## Double pendulum vs the leg, {k.replace('_', ' ')} (swing)", "",
                f"- removed: {', '.join(v['removed']) or '(none)'}; kept: {', '.join(v['kept'])}; "
                f"{v['structure']}",
                f"- hip max difference: {v['hip_max_diff_pct']:.3g} % of the leg's range "
                f"({v['hip_max_diff_deg']:.3g} deg)",
                f"- knee max difference: {v['knee_max_diff_pct']:.3g} % of the leg's range "
                f"({v['knee_max_diff_deg']:.3g} deg)",
                f"- touchdown angles (hip, knee), leg: {v['touchdown_leg_deg'][0]:.2f}, "
                f"{v['touchdown_leg_deg'][1]:.2f} deg; double pendulum: "
                f"{v['touchdown_dp_deg'][0]:.2f}, {v['touchdown_dp_deg'][1]:.2f} deg", ""]
    for k, v in eq.get("slip", {}).items():
        out += [f"## SLIP vs the leg at level 6, {k} (stance)", "",
                f"- rest length L0 = {v['L0']:.4f} m (hip to toe at touchdown), mass {v['mass']} kg",
                f"- stiffness rule: {v['stiffness_rule']}"]
        for lab in ("derived", "knee_only", "fitted"):
            lo = v[lab]["slip_liftoff_s"]
            lo_text = (f"SLIP lift-off at {lo:.4f} s" if lo is not None else
                       "the SLIP does not lift off within the leg's stance window")
            out.append(f"- {lab} k = {v[lab]['k']:.1f} N/m: body position max difference "
                       f"{v[lab]['max_diff_m']:.4f} m; {lo_text}")
        out += [f"- leg lift-off at {v['leg_liftoff_s']:.4f} s", ""]
    if reduced:
        out += ["", f"# Reduced graphs (step 2, {focus})", "",
                "One-port elements on reduced bonds removed (zero effort on their 1-junction); "
                "reduced bonds of the junction structure drawn grey but kept (cutting a kinematic "
                "bond of the closed four-bar changes its constraints). Compared with the leg at the "
                "same level.", ""]
        for key, variants in reduced.items():
            for rule, v in variants.items():
                label = f"{key} ({rule} rule)"
                if v.get("status") == "failed":
                    out.append(f"- {label}: failed: {v.get('message')}")
                    continue
                out.append(
                    f"- {label}: removed {v['cut']} elements ({', '.join(v.get('cut_elements', []))}); "
                    f"{v.get('grey_kinematic', 0)} kinematic bonds grey; {v.get('n_states')} states; "
                    f"max difference hip {_fmt(v.get('max_diff_hip_deg'))} deg, knee "
                    f"{_fmt(v.get('max_diff_knee_deg'))} deg, body {_fmt(v.get('max_diff_body_m'))} m")
        finding = method_finding(reduced)
        if finding:
            out += ["", "## Why the stance reduction strays, and the remedy", "", finding]
    return "\n".join(out) + "\n"


def write(s: dict, out: Path, cfg, case_labels) -> None:
    """Write every report of the summary `s` into `out` (atomically, file by file)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["phase", "case", "level", "removed", "kept", "cost_deg2", "dt_end_s", "status"])
    for r in s["table4"]:
        w.writerow([r["phase"], r["case"], r["level"], " ".join(r["removed"] or []),
                    " ".join(r["kept"] or []), "" if r["cost"] is None else f"{r['cost']:.10g}",
                    "" if r["dt_end"] is None else f"{r['dt_end']:.6g}", r["status"]])
    atomic_write(out / "table4.csv", buf.getvalue())
    atomic_write(out / "table4.md", table4_md(s["table4"], case_labels))
    for phase in cfg.phases:
        for case in case_labels:
            buf = io.StringIO()
            w = csv.writer(buf)
            w.writerow(["level", "removed", "rank", "bond", "importance", "stage", "kept",
                        "activity_rank"])
            for level in (0,) + ANALYSED_LEVELS[phase]:
                rk = s["step2"].get(f"{phase}_{case}_level{level}", {})
                for j, row in enumerate(rk.get("rows", [])):
                    w.writerow([level, " ".join(rk["removed"]), j + 1, row["bond"],
                                f"{row['importance']:.6g}", row["stage"], int(row["kept"]),
                                row["activity_rank"]])
            atomic_write(out / f"ranking_{phase}_{case}.csv", buf.getvalue())
    atomic_write(out / "equivalents.md", equivalents_md(s["equivalents"], s.get("reduced", {}),
                                                        s.get("focus", "")))
    atomic_write(out / "claims.md", claims_md(s["claims"], s.get("reduced", {})))
    slim = json.loads(json.dumps({k: v for k, v in s.items() if k not in ("step1", "step2")},
                                 default=json_default))
    slim["step1"] = {k: {kk: vv for kk, vv in v.items() if kk not in ("all", "trajectories")}
                     for k, v in s["step1"].items()}
    for eqk in ("double_pendulum", "slip"):
        for v in slim["equivalents"].get(eqk, {}).values():
            for key in [k for k in v if k in ("t", "leg_th1_deg", "leg_th2_deg", "dp_th1_deg",
                                               "dp_th2_deg", "leg_x", "leg_y")]:
                v.pop(key)
            for sub in ("derived", "knee_only", "fitted"):
                if sub in v:
                    for key in ("t", "slip_x", "slip_y"):
                        v[sub].pop(key, None)
    validate_summary(slim)
    atomic_write(out / "study.json", json.dumps(slim, indent=1, default=json_default))
