"""Figures like the paper's: hip and knee angles over time, the body path (Figs. 4-6, 10, 11).

Every function returns a matplotlib Figure drawn with the Agg backend (no
global pyplot state), and ``save(fig, path)`` writes PNG or SVG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["angles_figure", "step_figure", "run_figure", "save", "guess_unit", "point_pairs"]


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
    path = str(path)
    if not path.lower().endswith((".png", ".svg", ".pdf")):
        raise ModelError(f"`--plot {path}`: the file must end in .png, .svg or .pdf")
    save_figure(fig, path, dpi=120)


def save_figure(fig, path, **kw) -> None:
    """``fig.savefig`` through a temporary file renamed over `path` on success
    (:func:`bondgraph.files.atomic_path`); the format is the extension's."""
    from bondgraph.files import atomic_path

    path = Path(path)
    kw.setdefault("format", path.suffix.lstrip(".").lower() or "png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kw)


_QUANTITY = {"rad": "angle (rad)", "rad/s": "angular rate (rad/s)", "deg": "angle (deg)",
             "deg/s": "angular rate (deg/s)", "m": "position (m)",
             "m/s": "velocity (m/s)", "W": "power (W)", "N": "force (N)", "N m": "torque (N m)",
             "A": "current (A)", "C": "charge (C)"}


def guess_unit(name: str, units: dict) -> str:
    """The unit of a state or output: the model's own, else from the naming conventions."""
    if name in units:
        return units[name]
    if name.endswith("theta") or name in ("th1", "th2"):
        return "rad"
    if name.endswith("omega"):
        return "rad/s"
    if name.startswith("P_"):
        return "W"
    if name.endswith(("_vx", "_vy")) or name.startswith("v_"):
        return "m/s"
    if name in ("x", "y") or name.endswith(("_x", "_y")):
        return "m"
    return ""


def point_pairs(run, spec=None) -> list:
    """The declared points of a run: ``[(name, x column, y column), ...]``.

    A point is a pair ``<p>_x``, ``<p>_y`` among the model's named outputs and plot
    columns (``toe_x, toe_y``; a mechanism file's ``foot_x, foot_y``), when the run
    has both columns.
    """
    declared = list(getattr(spec, "outputs", {}) or {}) + list(getattr(spec, "plot", ()) or ())
    have = set(run.state_names) | set(run.output_names)
    out, seen = [], set()
    for c in declared:
        if c.endswith("_x"):
            base = c[:-2]
            if base not in seen and f"{base}_y" in have and c in have:
                seen.add(base)
                out.append((base, c, f"{base}_y"))
    return out


_DEGREES = {"rad": ("deg", np.degrees), "rad/s": ("deg/s", np.degrees)}


def run_figure(run, spec=None, *, modified: bool = False, columns=None, paths: bool = True):
    """A run's states and named outputs over time, one panel per unit, and its point paths.

    Angles are drawn in degrees (deg, deg/s), like the study's figures. With
    `paths`, every declared point (:func:`point_pairs`) gets a panel of its own:
    its path, y against x, at equal scale.

    Parameters
    ----------
    run : bondleg.runtime.Run
    spec : bondgraph.model.ModelSpec, optional
        Gives the default columns (``spec.plot``, else every state) and the units.
    modified : bool
        Say in the title that parameters or the initial state were changed.
    columns : list of str, optional
    paths : bool
    """
    units = dict(getattr(spec, "units", {}) or {})
    if columns is None:
        columns = list(getattr(spec, "plot", ()) or ()) or list(run.state_names)
    groups: dict = {}
    for c in columns:
        groups.setdefault(guess_unit(c, units), []).append(c)
    pairs = point_pairs(run, spec) if paths else []
    n = len(groups) + len(pairs)
    fig, ax = _figure(1, n, (max(5.0, 4.6 * n), 3.8))
    bounds = []
    if len(run.segments) > 1:
        for k in range(1, len(run.segments)):
            i = int(np.argmax(run.segment == k))
            bounds.append((run.t[i], run.segments[k]))
    for a, (unit, cols) in zip(ax, groups.items()):
        shown, conv = _DEGREES.get(unit, (unit, None))
        for c in cols:
            y = run.column(c)
            a.plot(run.t, conv(y) if conv else y, label=c)
        for tb, name in bounds:
            a.axvline(tb, color="0.5", ls="--", lw=0.8)
            a.annotate(f"{name} from here", (tb, 1.0), xycoords=("data", "axes fraction"),
                       fontsize="small", ha="right", va="top", rotation=90)
        label = _QUANTITY.get(shown, f"({shown})" if shown else "value")
        a.set(xlabel="time (s)", ylabel=label)
        a.grid(True, alpha=0.3)
        a.legend(fontsize="small", loc="best")
    for a, (name, cx, cy) in zip(ax[len(groups):], pairs):
        x, y = run.column(cx), run.column(cy)
        if len(run.segments) > 1:
            for k, ph in enumerate(run.segments):
                m = run.segment == k
                a.plot(x[m], y[m], label=ph, color=f"C{k}")
            a.legend(fontsize="small", loc="best")
        else:
            a.plot(x, y, color="C0")
        if len(x):
            a.plot(x[:1], y[:1], "o", color="k", ms=4)
        ux, uy = guess_unit(cx, units) or "m", guess_unit(cy, units) or "m"
        a.set(xlabel=f"{cx} ({ux})", ylabel=f"{cy} ({uy})", title=f"path of {name}")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(True, alpha=0.3)
    title = f"{run.model}: {run.phase}, parameters {run.parameter_set}"
    if run.zero:
        title += f", zero {', '.join(run.zero)}"
    if modified:
        title += " (modified by --set/--x0/--option)"
    if not run.success:
        title += f"\nstopped: {run.message[:80]}"
    fig.suptitle(title)
    fig.tight_layout()
    return fig
