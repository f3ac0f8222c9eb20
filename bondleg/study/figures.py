"""The study's figures, analogues of the paper's Figs. 4-11, drawn from the numbers the study computed.

- ``fig4_step.png``: one full step, hip and knee angles with touchdown and lift-off,
  and the body (hip) height above the ground against its horizontal position.
- ``fig5_swing_levels.png``, ``fig6_stance_levels.png``: the best subset per level,
  each labelled with the elements it removes.
- ``fig7/8/9_*_graph.png``: the bond graph with the reduced bonds grey, the
  elements no reduction may cut framed red.
- ``fig10_double_pendulum.png``: the level-4 leg and its double pendulum.
- ``fig11_slip.png``: the level-6 leg and the SLIP with derived and fitted stiffness,
  and their differences from the leg.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from bondleg.plots import save_figure
from leg_models import linkage_leg as LL

from .reduced import PROTECTED

__all__ = ["write_all", "FIGURE_DPI", "GRAPH_DPI", "MIN_TEXT_PX"]

#: resolution of the plots, and of the bond-graph drawings: the Linkage Leg's graph has 100
#: elements in 7-point labels, which at 110 dpi were 11 px high (readable only zoomed in)
FIGURE_DPI = 110
GRAPH_DPI = 220
#: the smallest text height (px) a saved figure should have
MIN_TEXT_PX = 13


def _fig(ncols, size):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    ax = fig.subplots(1, ncols)
    return fig, np.atleast_1d(ax).ravel()


def step_figure(step, title: str):
    fig, ax = _fig(3, (15, 4.2))
    t, th1, th2, hip = step.t, np.degrees(step.th1), np.degrees(step.th2), step.hip
    st = step.in_stance
    i = step.stance.state_names.index("hip_y")
    height = np.concatenate([step.swing.x[:, i], step.stance.x[:, i]])
    for a, y, lab in ((ax[0], th1, "hip angle th1 (deg)"), (ax[1], th2, "knee angle th2 (deg)")):
        a.plot(t[~st], y[~st], color="C0", label="swing")
        a.plot(t[st], y[st], color="C3", label="stance")
        for tt, name in ((step.t_touchdown, "touchdown"), (step.t_liftoff, "lift-off")):
            a.axvline(tt, color="0.5", ls="--", lw=0.8)
            a.annotate(f"{name} {tt:.3f} s", (tt, 1.0), xycoords=("data", "axes fraction"),
                       fontsize="small", ha="right", va="top", rotation=90)
        a.set(xlabel="time (s)", ylabel=lab)
        a.grid(True, alpha=0.3)
    ax[2].plot(hip[~st, 0], height[~st], color="C0", label="swing")
    ax[2].plot(hip[st, 0], height[st], color="C3", label="stance")
    ax[2].axhline(0.0, color="k", lw=1.0)
    ax[2].annotate("ground", (0.02, 0.0), xycoords=("axes fraction", "data"), fontsize="small",
                   va="bottom")
    ax[2].set(xlabel="body x from its start (m)", ylabel="body (hip) height above the ground (m)")
    ax[2].grid(True, alpha=0.3)
    ax[0].legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def levels_figure(traj: dict, phase: str, case: str, num: int, window_note: str = ""):
    fig, ax = _fig(2, (12, 4.4))
    # the full leg last, bold, black and on top: levels 1-5 lie within a few degrees of it and
    # would hide it otherwise; the levels thin and slightly transparent
    order = sorted(traj.items(), key=lambda kv: (kv[0] == "0", int(kv[0])))
    for lv, d in order:
        removed = d.get("removed") or []
        lab = "no simplification" if lv == "0" else f"level {lv}: removes {', '.join(removed)}"
        style = (dict(color="k", lw=2.8, zorder=10) if lv == "0" else
                 dict(color=f"C{int(lv) - 1}", lw=1.1, alpha=0.85, zorder=3))
        ax[0].plot(d["t"], d["th1_deg"], label=lab, **style)
        ax[1].plot(d["t"], d["th2_deg"], label=lab, **style)
    ax[0].set(xlabel="time (s)", ylabel="hip angle th1 (deg)")
    ax[1].set(xlabel="time (s)", ylabel="knee angle th2 (deg)")
    ax[0].legend(fontsize="x-small", loc="best")
    for a in ax:
        a.grid(True, alpha=0.3)
    title = f"{phase}, {case}: best subset per simplification level (cf. Fig. {num})"
    if window_note:
        title += "\n" + textwrap.fill(window_note, 110)
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig


def dp_figure(dp: dict, case: str):
    fig, ax = _fig(2, (12, 4.2))
    lab_leg = f"leg, level 4 (keeps {', '.join(dp['kept'])})"
    lab_dp = f"double pendulum ({dp['structure']})"
    for a, k, ylab in ((ax[0], "th1", "hip angle th1 (deg)"), (ax[1], "th2", "knee angle th2 (deg)")):
        a.plot(dp["t"], dp[f"leg_{k}_deg"], label=lab_leg)
        a.plot(dp["t"], dp[f"dp_{k}_deg"], "--", label=lab_dp)
        a.set(xlabel="time (s)", ylabel=ylab)
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize="small")
    fig.suptitle(f"swing, {case}: the level-4 leg and its double pendulum (cf. Fig. 10); max "
                 f"difference hip {dp['hip_max_diff_pct']:.3g} %, knee {dp['knee_max_diff_pct']:.3g} % "
                 "of range", fontsize="medium")
    fig.tight_layout()
    return fig


def slip_figure(sl: dict, case: str, dt: float):
    fig, ax = _fig(3, (16, 4.4))
    x0, y0 = sl.get("body_start_m", (0.0, 0.0))
    tl = np.arange(len(sl["leg_x"])) * dt
    leg_xy = np.column_stack([sl["leg_x"], sl["leg_y"]]) + np.array([x0, y0])
    styles = {"derived": dict(color="C1", ls="--", lw=1.6), "fitted": dict(color="C2", ls=":", lw=2.2)}
    for i, (coord, lab) in enumerate((("x", "body x, toe anchor at 0 (m)"),
                                      ("y", "body (hip) height above the ground (m)"))):
        ax[i].plot(tl, leg_xy[:, i], color="C0", lw=2.5, alpha=0.6, label="leg, level 6")
        for name, st in styles.items():
            d = sl[name]
            ax[i].plot(d["t"], np.asarray(d[f"slip_{coord}"]) + (x0 if coord == "x" else y0),
                       label=f"SLIP, {name} k = {d['k']:.0f} N/m", **st)
        ax[i].set(xlabel="time (s)", ylabel=lab)
        ax[i].grid(True, alpha=0.3)
    for name, st in styles.items():
        d = sl[name]
        n = len(d["t"])
        diff = np.hypot(np.asarray(d["slip_x"]) + x0 - leg_xy[:n, 0],
                        np.asarray(d["slip_y"]) + y0 - leg_xy[:n, 1])
        ax[2].plot(d["t"], 1000 * diff, label=f"{name}: max {1000 * d['max_diff_m']:.2f} mm", **st)
    ax[2].set(xlabel="time (s)", ylabel="SLIP minus leg, body position (mm)")
    ax[2].grid(True, alpha=0.3)
    ax[2].legend(fontsize="small")
    ax[0].legend(fontsize="small")
    fig.suptitle(f"stance, {case}: the level-6 leg and the SLIP (cf. Fig. 11)")
    fig.tight_layout()
    return fig


def write_all(s: dict, out: Path, cfg, focus) -> list:
    """Every figure the summary has data for; returns the file names written."""
    from bondleg import leg
    from bondleg.draw import draw_bond_graph

    made = []

    def save(fig, name, dpi=FIGURE_DPI):
        save_figure(fig, out / name, dpi=dpi)
        made.append(name)

    step = leg.simulate_step(focus.pset)
    save(step_figure(step, f"Linkage Leg, {focus.label}: one step (cf. Fig. 4)"), "fig4_step.png")
    for phase, fig_name, num in (("swing", "fig5_swing_levels.png", 5),
                                 ("stance", "fig6_stance_levels.png", 6)):
        key = f"{phase}_{focus.label}"
        if key not in s["step1"]:
            continue
        note = ""
        if phase == "stance":
            tr = s["step1"][key]["trajectories"]["0"]["t"]
            note = (f"every subset on the full leg's stance window (to its lift-off at {tr[-1]:.3f} s), "
                    "the ground model holding the toe: a simplified leg is scored over the same "
                    "window even where it would lift off earlier")
        save(levels_figure(s["step1"][key]["trajectories"], phase, focus.label, num, note),
             fig_name)
    for level, phase, name, num in ((5, "swing", "fig7_swing_level5_graph.png", 7),
                                    (4, "swing", "fig8_swing_level4_graph.png", 8),
                                    (6, "stance", "fig9_stance_level6_graph.png", 9)):
        key = f"{phase}_{focus.label}_level{level}"
        rk = s["step2"].get(key)
        if not rk or "reduced" not in rk:
            continue
        grey = [b for b in rk["reduced"] if b not in PROTECTED]
        fig = draw_bond_graph(LL.build(), grey=grey, highlight=list(PROTECTED), causality=False,
                              title=f"{phase} level {level}, {focus.label}: kept bonds black, reduced "
                                    f"grey, never cut framed red (cf. Fig. {num})")
        save(fig, name, dpi=GRAPH_DPI)
    dp = s["equivalents"].get("double_pendulum", {}).get(f"{focus.label}_level4")
    if dp:
        save(dp_figure(dp, focus.label), "fig10_double_pendulum.png")
    sl = s["equivalents"].get("slip", {}).get(focus.label)
    if sl:
        save(slip_figure(sl, focus.label, cfg.dt), "fig11_slip.png")
    return made
