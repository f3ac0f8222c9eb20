"""Step 2: the energy-trajectory ranking of the bonds of the leg that step 1 left.

For the leg with the level's best subset zeroed, every analysed bond's energy
trajectory ``E_b(t) = integral |e_b f_b| dt`` forms the matrix ``E`` (time x
bonds); its thin SVD ``E = U S V^T`` gives each bond's importance
``I_b = sum_i s_i^2 |V_bi|``, sorted, with a new stage wherever
``I_(j) / I_(j+1) > r``. The MORA activity index ranks the same bonds as a
second opinion.
"""

from __future__ import annotations

__all__ = ["run", "valid", "bond_element"]


def run(case, phase: str, removed, cfg) -> dict:
    """The ranking of every (or every element's) bond for the leg with `removed` zeroed."""
    from bondleg import leg
    from reduction import activity_index, power_matrix, rank_by_energy

    run_ = leg.simulate_phase(case.pset, phase, zero=tuple(removed), outputs=True, dt=cfg.dt,
                              rtol=cfg.rtol, atol=cfg.atol)
    if not run_.success:
        return {"removed": list(removed), "status": run_.status, "message": run_.message}
    system = leg.leg_system()

    class _R:  # the shape power_matrix reads
        y = run_.y
        output_names = run_.output_names
        t = run_.t

    bonds = None
    if cfg.analyse == "elements":
        bonds = [b["name"] for b in system.bonds if b["name"] in (b["tail"], b["head"])]
    t, P, names = power_matrix(_R, system, bonds=bonds)
    rk = rank_by_energy(t, P, names, r=cfg.r, signed=cfg.signed)
    act = activity_index(t, P, names)
    act_rank = {b: i + 1 for i, b in enumerate(act.order)}
    rows = []
    for j, b in enumerate(rk.order):
        rows.append({"bond": b, "importance": float(rk.sorted_importance[j]),
                     "stage": int(rk.stage[b]), "kept": rk.stage[b] <= cfg.stages,
                     "activity_rank": act_rank.get(b), "element": bond_element(system, b)})
    meaningful = sum(1 for st in rk.stages()
                     if max(rk.importance[rk.bonds.index(b)] for b in st) >= 0.01)
    return {"removed": list(removed), "status": run_.status, "rows": rows,
            "n_stages": rk.n_stages, "meaningful_stages": meaningful,
            "singular_values": [float(s) for s in rk.singular_values[:6]],
            "kept": list(rk.kept(cfg.stages)), "reduced": list(rk.removed(cfg.stages)),
            "activity_kept": list(act.kept(0.99))}


def valid(part) -> bool:
    return isinstance(part, dict) and isinstance(part["removed"], list) and (
        "message" in part or (isinstance(part["rows"], list) and isinstance(part["kept"], list)))


def bond_element(system, bond: str) -> str:
    """The one-port element a bond is named after (``""`` for a junction-to-junction bond)."""
    for b in system.bonds:
        if b["name"] == bond and bond in (b["tail"], b["head"]):
            return bond
    return ""
