"""The stability map as a figure, in the style of Seyfarth et al. (2002, Figs. 2 and 3).

Cells with a stable fixed point are coloured by the largest non-trivial multiplier modulus
(0: dead-beat, 1: the edge of stability), the stable region is outlined, cells whose fixed point
is unstable are light grey and cells without a converged fixed point white. Drawn on a
matplotlib ``Figure`` with the Agg canvas (no pyplot state); matplotlib is imported only here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import GaitError
from .grid import StabilityMap

__all__ = ["plot_stability_map"]


def _edges(v):
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _outline(mask, xe, ye) -> list:
    """The cell edges between stable and other cells (and the grid's border): the region's
    outline, exact at any resolution."""
    ny, nx = mask.shape
    pad = np.zeros((ny + 2, nx + 2), dtype=bool)
    pad[1:-1, 1:-1] = mask
    segs = []
    for i in range(ny):
        for j in range(nx):
            if not mask[i, j]:
                continue
            if not pad[i, j + 1]:       # below
                segs.append([(xe[j], ye[i]), (xe[j + 1], ye[i])])
            if not pad[i + 1, j + 2]:   # right
                segs.append([(xe[j + 1], ye[i]), (xe[j + 1], ye[i + 1])])
            if not pad[i + 2, j + 1]:   # above
                segs.append([(xe[j], ye[i + 1]), (xe[j + 1], ye[i + 1])])
            if not pad[i + 1, j]:       # left
                segs.append([(xe[j], ye[i]), (xe[j], ye[i + 1])])
    return segs


def plot_stability_map(smap: StabilityMap, path=None, *, x: str | None = None,
                       x_scale: float = 1.0, y_scale: float = 1.0,
                       x_label: str | None = None, y_label: str | None = None,
                       title: str | None = None, dpi: int = 150):
    """Draw `smap`; write it to `path` (PNG, SVG or PDF by suffix) when given.

    Parameters
    ----------
    smap : StabilityMap
    path : str or Path, optional
    x : str, optional
        The parameter on the horizontal axis (default the second varied one, e.g. ``alpha``
        over rows of ``k``).
    x_scale, y_scale : float
        Factors for the axis values (``180 / pi`` for degrees, ``1e-3`` for kN/m).
    x_label, y_label : str, optional
        Axis labels with units; default the parameter names.
    title : str, optional
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    names = smap.names
    x = names[1] if x is None else x
    if x not in names:
        raise GaitError(f"`x` must be one of the varied parameters {list(names)}, got `{x}`")
    transpose = x == names[0]
    yname = names[0] if not transpose else names[1]
    mu = smap.max_multiplier
    stable = smap.stable
    ok = smap.status == 0
    xs, ys = smap.values[1], smap.values[0]
    if transpose:
        mu, stable, ok = mu.T, stable.T, ok.T
        xs, ys = smap.values[0], smap.values[1]
    xs, ys = xs * x_scale, ys * y_scale
    fig = Figure(figsize=(6.4, 5.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    xe, ye = _edges(xs), _edges(ys)
    grey = np.where(ok & ~stable, 1.0, np.nan)
    ax.pcolormesh(xe, ye, grey, cmap=ListedColormap(["#d9d9d9"]), vmin=0, vmax=1,
                  shading="flat")
    shown = np.where(stable, mu, np.nan)
    m = ax.pcolormesh(xe, ye, shown, cmap="viridis", vmin=0.0, vmax=1.0, shading="flat")
    cb = fig.colorbar(m, ax=ax)
    cb.set_label("largest non-trivial |multiplier|")
    segs = _outline(stable, xe, ye)
    if segs:
        ax.add_collection(LineCollection(segs, colors="k", linewidths=1.4))
    ax.set_xlabel(x_label or x)
    ax.set_ylabel(y_label or yname)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    handles = [Patch(facecolor="#d9d9d9", edgecolor="none", label="unstable fixed point"),
               Patch(facecolor="white", edgecolor="0.5", label="no fixed point found"),
               Patch(facecolor="none", edgecolor="k", label="stable region")]
    # below the axes, so that it never covers a cell
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3,
              fontsize=8, frameon=False)
    n_st = int(stable.sum())
    ax.set_title(title or f"stable fixed points: {n_st} of {stable.size} cells")
    fig.tight_layout()
    if path is not None:
        p = Path(path)
        if p.parent and not p.parent.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=dpi)
    return fig
