"""The figure of a gait continuation: the fixed point and its largest multiplier along a parameter.

Two panels over the varied parameter: the reduced coordinates of the fixed point (stable points
filled, unstable ones open), and the largest non-trivial multiplier modulus with the unit circle
(``|mu| = 1``) drawn and the stable ranges shaded. Angles (``alpha``, ``gamma``) are drawn in
degrees.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["branch_figure", "scale_and_label"]

#: parameter names drawn in degrees
ANGLES = ("alpha", "gamma", "angle", "slope")


def scale_and_label(name: str):
    """``(factor, axis label)`` of a parameter: degrees for angles, kN/m for ``k``."""
    if name in ANGLES:
        return 180.0 / math.pi, f"{name} (deg)"
    if name == "k":
        return 1e-3, "k (kN/m)"
    return 1.0, name


def branch_figure(res, path=None, *, dpi: int = 150):
    """Draw a :class:`bondleg.gait.GaitResult` of kind ``"continuation"``; save to `path`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    name = res.varied[0]
    f, label = scale_and_label(name)
    pts = res.points
    v = np.array([fp.value(name) for fp in pts]) * f
    ok = np.array([fp.ok for fp in pts])
    st = np.array([fp.stable for fp in pts])
    fig = Figure(figsize=(6.4, 5.6))
    FigureCanvasAgg(fig)
    ax1 = fig.add_subplot(2, 1, 1)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax1)
    reduced = pts[0].reduced_names
    for nm in reduced:
        y = np.array([fp.value(nm) if fp.ok else np.nan for fp in pts])
        line, = ax1.plot(v, y, "-", lw=1, label=nm)
        ax1.plot(v[st], y[st], "o", color=line.get_color(), ms=4)
        ax1.plot(v[ok & ~st], y[ok & ~st], "o", mfc="none", color=line.get_color(), ms=4)
    ax1.set_ylabel("fixed point")
    ax1.legend(fontsize=8, frameon=False)
    mu = np.array([fp.max_multiplier if fp.ok else np.nan for fp in pts])
    ax2.plot(v, mu, "k-", lw=1)
    ax2.plot(v[st], mu[st], "ko", ms=4, label="stable")
    ax2.plot(v[ok & ~st], mu[ok & ~st], "ko", mfc="none", ms=4, label="unstable")
    ax2.axhline(1.0, color="0.5", lw=0.8, ls="--")
    for lo, hi in res.stable_ranges():
        for ax in (ax1, ax2):
            ax.axvspan(lo * f, hi * f, color="#cfe8cf", zorder=0)
    ax2.set_ylabel("largest non-trivial |multiplier|")
    ax2.set_xlabel(label)
    ax2.legend(fontsize=8, frameon=False)
    s = res.setup
    ax1.set_title(f"{s.model.name}: fixed points on the section {s.section}")
    fig.tight_layout()
    if path is not None:
        from .plots import save_figure

        save_figure(fig, path, dpi=dpi)
    return fig
