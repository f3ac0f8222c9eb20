"""Figures like the paper's: hip and knee angles over time, the body path (Figs. 4-6, 10, 11).

Every function returns a matplotlib Figure drawn with the Agg backend (no
global pyplot state), and ``save(fig, path)`` writes PNG or SVG.
"""

from __future__ import annotations

import numpy as np

__all__ = ["angles_figure", "step_figure", "save"]


def _figure(nrows=1, ncols=2, size=(10, 3.8)):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    axes = fig.subplots(nrows, ncols)
    return fig, np.atleast_1d(axes).ravel()


def angles_figure(runs, labels=None, title: str = "", body: bool = True):
    """Hip and knee angles (deg) of one or more runs, and the hip path.

    Parameters
    ----------
    runs : LegRun or list of LegRun
    labels : list of str, optional
    """
    runs = runs if isinstance(runs, (list, tuple)) else [runs]
    labels = labels or [", ".join(r.zero) or "no simplification" for r in runs]
    fig, ax = _figure(1, 3 if body else 2, (14 if body else 10, 3.8))
    for r, lab in zip(runs, labels):
        ax[0].plot(r.t, np.degrees(r.th1), label=lab)
        ax[1].plot(r.t, np.degrees(r.th2), label=lab)
        if body:
            ax[2].plot(r.hip[:, 0], r.hip[:, 1], label=lab)
    ax[0].set(xlabel="time (s)", ylabel="hip angle (deg)")
    ax[1].set(xlabel="time (s)", ylabel="knee angle (deg)")
    if body:
        ax[2].set(xlabel="body position x (m)", ylabel="body position y (m)")
        ax[2].set_aspect("equal", adjustable="datalim")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize="small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def step_figure(step, title: str = "Linkage Leg: one step"):
    """The full step of Fig. 4: hip and knee angles with touchdown and lift-off marked, and the hip path."""
    fig, ax = _figure(1, 3, (14, 3.8))
    t, th1, th2, hip = step.t, np.degrees(step.th1), np.degrees(step.th2), step.hip
    st = step.in_stance
    for a, y, lab in ((ax[0], th1, "hip angle (deg)"), (ax[1], th2, "knee angle (deg)")):
        a.plot(t[~st], y[~st], color="C0", label="swing")
        a.plot(t[st], y[st], color="C3", label="stance")
        for tt, name in ((step.t_touchdown, "touchdown"), (step.t_liftoff, "lift-off")):
            a.axvline(tt, color="0.5", ls="--", lw=0.8)
            a.annotate(name, (tt, a.get_ylim()[1]), fontsize="small", ha="right", va="top", rotation=90)
        a.set(xlabel="time (s)", ylabel=lab)
        a.grid(True, alpha=0.3)
    ax[2].plot(hip[~st, 0], hip[~st, 1], color="C0", label="swing")
    ax[2].plot(hip[st, 0], hip[st, 1], color="C3", label="stance")
    ax[2].set(xlabel="body position x (m)", ylabel="body position y (m)")
    ax[2].grid(True, alpha=0.3)
    ax[0].legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Write a figure to PNG or SVG (by the file extension)."""
    from bondgraph.errors import ModelError

    path = str(path)
    if not path.lower().endswith((".png", ".svg", ".pdf")):
        raise ModelError(f"`--plot {path}`: the file must end in .png, .svg or .pdf")
    fig.savefig(path, dpi=120)
