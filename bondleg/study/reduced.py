"""Reduced graphs: the leg with the bonds outside the kept stages cut, compiled on its own.

The one-port elements on reduced bonds (inertias, weights, springs, dampers)
are removed, each replaced by zero effort on its 1-junction (no force) or zero
flow on a 0-junction. The reduced bonds of the junction structure (joints,
moment arms, rotations) are drawn grey but kept: cutting a kinematic bond of
the closed four-bar changes the mechanism's constraints instead of removing a
negligible energy path. Never cut: the test elements (hip and knee rotation),
the hip motor, the robot body's translation.

Which bonds are reduced (``rule``):

- ``"energy"``: the step-2 energy ranking's stages beyond the kept ones (the paper's rule);
- ``"activity"``: the bonds outside the MORA activity index's 99 %;
- ``"energy+components"``: the energy ranking, but the x and y components of
  one physical element (a contact's two springs, a body's two translational
  inertias) are kept or removed together. A stiff contact carries large forces
  with small displacements, so its energy, and its rank, can be small in one
  direction only: removing that one component changes the mechanism.
"""

from __future__ import annotations

import re

import numpy as np

import codegen
from bondgraph.errors import BondGraphError
from leg_models import linkage_leg as LL

__all__ = ["PROTECTED", "RULES", "run", "reduced_bonds"]

#: elements no reduced graph cuts
PROTECTED = ("thigh.J", "tibia.J", "foot.J", "tendon.J", "hip_motor", "robot.mx", "robot.my")
RULES = ("energy", "activity", "energy+components")

_COMPONENT = re.compile(r"^(.*?)(x|y)$")


def _partner(name: str):
    m = _COMPONENT.match(name)
    if not m:
        return None
    return m.group(1) + ("y" if m.group(2) == "x" else "x")


def reduced_bonds(ranking: dict, rule: str, element_names) -> list:
    """The bonds a rule reduces, from a step-2 part (``reduced``, ``kept``, ``activity_kept``)."""
    if rule == "energy":
        return list(ranking.get("reduced", []))
    analysed = [r["bond"] for r in ranking.get("rows", [])]
    if rule == "activity":
        kept = set(ranking.get("activity_kept", []))
        return [b for b in analysed if b not in kept]
    if rule == "energy+components":
        kept = set(ranking.get("kept", []))
        names = set(element_names)
        for b in list(kept):
            other = _partner(b)
            if other is not None and other in names:
                kept.add(other)
        return [b for b in analysed if b not in kept]
    raise ValueError(f"unknown rule {rule!r}; rules: {', '.join(RULES)}")


def run(case, phase: str, removed, ranking: dict, cfg, rule: str = "energy") -> dict:
    """Cut the reduced bonds, compile the reduced graph, compare it with the leg at the same level."""
    from bondgraph import derive
    from bondleg import leg
    from reduction import reduce_graph

    g = LL.build()
    fg = g.freeze()
    names = {el.name: el for el in fg.elements}
    cut, zero = [], {}
    for b in reduced_bonds(ranking, rule, names):
        if b in PROTECTED or b not in names or names[b].is_junction:
            continue
        i = fg.index(b)
        (bi, _), = fg.incidence[i]
        other = fg.elements[fg.other_end(bi, i)]
        cut.append(b)
        zero[b] = "effort" if other.kind == "1" else "flow"
    info = {"rule": rule, "cut": len(cut), "cut_elements": cut,
            "kept": len(ranking.get("kept", [])),
            "grey_kinematic": len(ranking.get("reduced", [])) - len(cut),
            "protected": list(PROTECTED)}
    try:
        g2 = reduce_graph(g, cut, zero=zero, name=f"linkage-leg-{phase}-reduced")
        system = derive(g2)
        ev = [codegen.EventSpec("liftoff", LL.LIFTOFF, True, -1)] if (
            "e_ground_ky" in system.outputs and "e_ground_cy" in system.outputs) else []
        cm = codegen.compile_model(system, events=ev)
    except BondGraphError as err:
        info.update(status="failed", message=f"{type(err).__name__}: {err}")
        return info
    full = leg.simulate_phase(case.pset, phase, zero=tuple(removed), dt=cfg.dt, rtol=cfg.rtol,
                              atol=cfg.atol)
    pv, u = leg.phase_inputs(case.pset, phase, tuple(removed))
    pv = {k: v for k, v in pv.items() if k in cm.param_index}
    start = dict(zip(leg.compiled_leg().state_names,
                     LL.initial_state(case.lp, phase, leg.compiled_leg().state_names)))
    missing = [n for n in cm.state_names if n not in start]
    if missing:
        info.update(status="failed", message=f"the reduced graph has states {missing} the leg does not")
        return info
    x0 = [start[n] for n in cm.state_names]
    events = {"liftoff": {"terminal": True, "direction": -1}} if (phase == "stance" and ev) else False
    r = cm.simulate(x0, full.t, cm.params(**pv), u=u if cm.n_inputs else None, events=events,
                    rtol=cfg.rtol, atol=cfg.atol)
    info.update(states=list(cm.state_names), n_states=cm.n_states, status=int(r.status),
                message=r.message)
    if "thigh_theta" in cm.state_index and "tibia_theta" in cm.state_index:
        th1 = r.x[:, cm.state_index["thigh_theta"]]
        th2 = r.x[:, cm.state_index["tibia_theta"]] - th1
        n = min(len(th1), len(full.th1))
        info["max_diff_hip_deg"] = float(np.degrees(np.max(np.abs(th1[:n] - full.th1[:n]))))
        info["max_diff_knee_deg"] = float(np.degrees(np.max(np.abs(th2[:n] - full.th2[:n]))))
    if "hip_x" in cm.state_index:
        hx = r.x[:, [cm.state_index["hip_x"], cm.state_index["hip_y"]]]
        hx = hx - hx[0]
        n = min(len(hx), len(full.hip))
        info["max_diff_body_m"] = float(np.max(np.linalg.norm(hx[:n] - full.hip[:n], axis=1)))
    return info


def valid(part) -> bool:
    return isinstance(part, dict) and "cut" in part and "status" in part


def deviates(info: dict, limit_deg: float = 1.0) -> bool:
    """Whether a reduced graph strays from the leg by more than `limit_deg` at hip or knee."""
    return (info.get("status") == "failed"
            or max(info.get("max_diff_hip_deg", 0.0), info.get("max_diff_knee_deg", 0.0)) > limit_deg)
