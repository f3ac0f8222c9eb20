"""Watching a mechanism move: movies, a self-contained HTML player and still frames.

``bondleg animate --model M [run flags] --out movie.mp4|.gif|.html|.png`` and
:meth:`bondleg.runtime.Run.animate` draw the model's geometry
(:attr:`bondgraph.model.ModelSpec.geometry`, a :class:`bondgraph.scene.Scene`
per run): bodies as the polygons of their points, revolute joints, ground pins,
contacts as spring-dampers to their anchors and the ground line, the traces of
chosen points (``--trace foot``: a point output pair ``foot_x, foot_y``, a
state pair such as ``hip_x, hip_y``, or a body point ``lower.S``), the time and
the phase.

- ``.mp4``: matplotlib's ffmpeg writer, with the ``ffmpeg`` on the PATH or else the one
  the optional package ``imageio-ffmpeg`` ships (``pip install 'bondleg[video]'``); with
  neither, the movie is written as GIF beside it (``movie.gif``), and the command says so;
- ``.gif``: Pillow;
- ``.html``: one file with the frames as numbers and a small JavaScript player
  (play, pause, a slider, the speed): nothing loaded from elsewhere;
- ``.png``: one frame (``--at T``, default the end) with the traces up to it.
"""

from __future__ import annotations

import difflib
import json
import shutil
from html import escape
from pathlib import Path

import numpy as np

from bondgraph.errors import ModelError

__all__ = ["scene_of", "animate", "frame_figure", "trace_points", "FORMATS", "frame_rows",
           "find_ffmpeg"]


def find_ffmpeg() -> str | None:
    """The ffmpeg executable: the one on the PATH, else imageio-ffmpeg's, else None."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (RuntimeError, OSError):
        return None
    return exe if exe and Path(exe).is_file() else None

FORMATS = (".mp4", ".gif", ".html", ".png")
#: the most frames a movie gets (longer runs are sampled more sparsely)
MAX_FRAMES = 600
_TRACE_COLORS = ("#d62728", "#9467bd", "#2ca02c", "#ff7f0e", "#17becf")


def _no_geometry(model) -> ModelError:
    return ModelError(
        f"model {model.name!r} has no geometry to draw: it is a bond graph without bodies, "
        "points or joints (nothing says where its elements are in space); `bondleg animate` "
        "draws mechanisms: model files (.toml), linkage-leg, double-pendulum, pendulum, slip. "
        "Plot its states over time with `bondleg simulate --plot run.png`")


def scene_of(run, model):
    """The :class:`~bondgraph.scene.Scene` of a run of `model` (a ModelError without geometry)."""
    geometry = getattr(model.spec, "geometry", None)
    if geometry is None:
        raise _no_geometry(model)
    return geometry(dict(run.values)).scene(run)


def trace_points(run, scene, names) -> dict:
    """``{name: (n, 2) array}`` of the points to trace, by output pair, state pair or point name."""
    out = {}
    for name in names:
        name = name.strip()
        if not name:
            continue
        cols = set(run.state_names) | set(run.output_names)
        if f"{name}_x" in cols and f"{name}_y" in cols:
            out[name] = np.stack([run.column(f"{name}_x"), run.column(f"{name}_y")], axis=-1)
        elif name in scene.points:
            out[name] = np.asarray(scene.points[name])
        else:
            pairs = sorted({c[:-2] for c in cols if c.endswith("_x") and f"{c[:-2]}_y" in cols})
            known = pairs + sorted(scene.points)
            close = difflib.get_close_matches(name, known, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ModelError(f"`--trace {name}`: no point {name!r} in model {run.model!r}{hint}; "
                             f"points: {', '.join(known) or '(none)'}")
    return out


def frame_rows(t: np.ndarray, fps: float, speed: float, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Row indices of the frames: one every ``speed / fps`` s of model time (at most `max_frames`)."""
    if len(t) == 0:
        return np.zeros(0, dtype=int)
    duration = float(t[-1] - t[0])
    n = int(duration * fps / speed) + 1
    n = max(2, min(n, max_frames, len(t)))
    want = np.linspace(t[0], t[-1], n)
    rows = np.clip(np.searchsorted(t, want), 0, len(t) - 1)
    return np.unique(rows)


def _style_axes(ax, scene, title):
    x0, x1, y0, y1 = scene.bounds()
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.25)
    if title:
        ax.set_title(title, fontsize="medium")


def follow_window(scene):
    """``(centres (n,), width)`` of a camera that follows a mechanism travelling far, else None.

    When the run covers more than :data:`FOLLOW_RATIO` times its height in x (a runner, a
    walker), the frames show a window ``FOLLOW_RATIO`` heights wide centred on the moving
    parts' mean x at each frame; otherwise the whole run is in view.
    """
    x0, x1, y0, y1 = scene.bounds()
    height = y1 - y0
    if not (x1 - x0 > FOLLOW_RATIO * height) or not len(scene.t):
        return None
    parts = [lk.xy[:, :, 0] for lk in scene.links]
    parts += [np.asarray(v)[:, None, 0] for v in scene.masses.values()]
    parts += [c.point[:, None, 0] for c in scene.contacts]
    if not parts:
        return None
    xs = np.concatenate(parts, axis=1)
    with np.errstate(all="ignore"):
        centres = np.nanmean(np.where(np.isfinite(xs), xs, np.nan), axis=1)
    if not np.all(np.isfinite(centres)):
        return None
    return centres, FOLLOW_RATIO * height


#: x span / height above which the camera follows the mechanism (see :func:`follow_window`)
FOLLOW_RATIO = 2.5


class _Artist:
    """The matplotlib artists of a scene, updated frame by frame."""

    def __init__(self, ax, scene, traces: dict):
        self.scene, self.traces, self.ax = scene, traces, ax
        self.follow = follow_window(scene)
        x0, x1, y0, y1 = scene.bounds()
        if scene.ground_y is not None:
            ax.axhspan(y0 - 1.0, scene.ground_y, color="0.85", zorder=0)
            ax.axhline(scene.ground_y, color="0.35", lw=1.5, zorder=1)
        for a, b in scene.guides:
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.45", lw=3, alpha=0.5, zorder=1)
        span = max(x1 - x0, y1 - y0)
        self.r = 0.012 * span
        self.pins = []  # (first frame, its artists): a footprint shows from the frame it is placed
        for p, first in zip(np.asarray(scene.pins).reshape(-1, 2), scene.pins_from):
            tri = np.array([[0, 0], [-1.3, -2.0], [1.3, -2.0]]) * self.r + p
            arts = ax.fill(tri[:, 0], tri[:, 1], color="0.3", zorder=2)
            arts += ax.plot([p[0] - 2 * self.r, p[0] + 2 * self.r], [p[1] - 2 * self.r] * 2,
                            color="0.3", lw=2, zorder=2)
            self.pins.append((int(first), arts))
        self.trace_lines = {k: ax.plot([], [], lw=1.4, color=_TRACE_COLORS[i % 5], label=k,
                                       zorder=3)[0] for i, k in enumerate(traces)}
        self.links = []
        for i, lk in enumerate(scene.links):
            if lk.closed:
                from matplotlib.patches import Polygon

                patch = Polygon(lk.xy[0], closed=True, fc=f"C{i % 10}", ec="k", alpha=0.55,
                                lw=1.5, zorder=4)
                ax.add_patch(patch)
                self.links.append(("poly", patch))
            else:
                line, = ax.plot([], [], lw=4, color=f"C{i % 10}", solid_capstyle="round",
                                zorder=4)
                self.links.append(("line", line))
        self.springs = [ax.plot([], [], color="0.2", lw=1.2, zorder=3)[0]
                        for _ in (*scene.contacts, *scene.springs)]
        self.joints, = ax.plot([], [], "o", ms=6, mfc="white", mec="k", zorder=5)
        self.masses = {k: ax.plot([], [], "s" if k == "robot" else "o", ms=14, color="0.25",
                                  zorder=6)[0] for k in scene.masses}
        self.text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", ha="left",
                            fontsize="medium", family="monospace",
                            bbox=dict(fc="white", ec="0.7", alpha=0.85), zorder=7)
        if traces:
            ax.legend(loc="upper right", fontsize="small")

    @staticmethod
    def _zigzag(a, b, n=8):
        d = b - a
        L = float(np.hypot(*d))
        if L < 1e-12:
            return np.array([a, b])
        u, nrm = d / L, np.array([-d[1], d[0]]) / L
        s = np.linspace(0.2, 0.8, 2 * n + 1)
        amp = 0.08 * L * np.array([0] + [(-1) ** k for k in range(2 * n - 1)] + [0])
        pts = a + np.outer(s * L, u) + np.outer(amp, nrm)
        return np.vstack([a, pts, b])

    def update(self, i: int):
        sc = self.scene
        out = []
        for (kind, art), lk in zip(self.links, sc.links):
            if kind == "poly":
                art.set_xy(lk.xy[i])
            else:
                art.set_data(lk.xy[i][:, 0], lk.xy[i][:, 1])
            out.append(art)
        parts = [(c.anchor[i], c.point[i], bool(c.active[i])) for c in sc.contacts]
        parts += [(a[i], b[i], True) for _n, a, b in sc.springs]
        for line, (a, b, on) in zip(self.springs, parts):
            z = self._zigzag(np.asarray(a), np.asarray(b)) if on else np.zeros((0, 2))
            line.set_data(z[:, 0], z[:, 1])
            out.append(line)
        for first, arts in self.pins:
            for a in arts:
                a.set_visible(first <= i)
            out.extend(arts)
        j = sc.joints[i] if sc.joints.size else np.zeros((0, 2))
        self.joints.set_data(j[:, 0], j[:, 1])
        for k, m in self.masses.items():
            p = sc.masses[k][i]
            m.set_data([p[0]], [p[1]])
        for k, line in self.trace_lines.items():
            xy = self.traces[k][: i + 1]
            line.set_data(xy[:, 0], xy[:, 1])
        self.text.set_text(f"t = {sc.t[i]:7.3f} s\nphase: {sc.phase[i]}")
        if self.follow is not None:
            centres, width = self.follow
            self.ax.set_xlim(centres[i] - width / 2, centres[i] + width / 2)
        return out


def _title(run) -> str:
    t = f"{run.model}: {run.phase}, parameters {run.parameter_set}"
    if run.zero:
        t += f", zero {', '.join(run.zero)}"
    return t


def frame_figure(run, scene, traces: dict, row: int | None = None, *, size=(7.0, 6.0)):
    """One frame as a matplotlib Figure (the last row by default), with the traces up to it."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    ax = fig.subplots()
    _style_axes(ax, scene, _title(run))
    art = _Artist(ax, scene, traces)
    art.update(len(scene.t) - 1 if row is None else int(row))
    fig.tight_layout()
    return fig


def _html(run, scene, traces, rows, fps, speed) -> str:
    def pack(a):
        return np.round(np.asarray(a)[rows], 5).tolist()

    data = {
        "title": _title(run), "t": np.round(scene.t[rows], 6).tolist(),
        "phase": [scene.phase[i] for i in rows], "bounds": list(scene.bounds()),
        "links": [{"name": lk.name, "closed": lk.closed, "xy": pack(lk.xy)} for lk in scene.links],
        "joints": pack(scene.joints) if scene.joints.size else [],
        "pins": np.round(np.asarray(scene.pins).reshape(-1, 2), 5).tolist(),
        # the first movie frame at or after each pin's first row (a footprint appears when placed)
        "pins_from": [int(np.searchsorted(rows, f)) for f in scene.pins_from],
        "masses": {k: pack(v) for k, v in scene.masses.items()},
        "springs": [{"a": pack(c.anchor), "b": pack(c.point),
                     "on": np.asarray(c.active)[rows].astype(int).tolist()} for c in scene.contacts]
        + [{"a": pack(a), "b": pack(b), "on": [1] * len(rows)} for _n, a, b in scene.springs],
        "guides": [np.round(np.array([a, b]), 5).tolist() for a, b in scene.guides],
        "ground": scene.ground_y,
        "traces": {k: pack(v) for k, v in traces.items()},
        "fps": fps, "speed": speed, "follow": None,
    }
    view = follow_window(scene)
    if view is not None:
        data["follow"] = {"cx": np.round(view[0][rows], 5).tolist(), "w": float(view[1])}
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return _HTML.replace("@TITLE@", escape(_title(run))).replace("@DATA@", payload)


_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@TITLE@</title>
<style>body{font-family:sans-serif;margin:16px;color:#222}canvas{border:1px solid #ccc;
background:#fff;max-width:100%}#bar{margin:8px 0;display:flex;gap:10px;align-items:center}
#slider{flex:1}</style></head><body>
<h3 id="title"></h3><canvas id="cv" width="720" height="600"></canvas>
<div id="bar"><button id="play">pause</button><input id="slider" type="range" min="0" value="0">
<label>speed <select id="speed"><option>0.1</option><option>0.25</option><option>0.5</option>
<option selected>1</option><option>2</option></select></label><span id="info"></span></div>
<script id="scene" type="application/json">@DATA@</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("scene").textContent);
const cv = document.getElementById("cv"), cx = cv.getContext("2d");
const slider = document.getElementById("slider"), info = document.getElementById("info");
const btn = document.getElementById("play"), sel = document.getElementById("speed");
document.getElementById("title").textContent = D.title;
const n = D.t.length; slider.max = n - 1;
let [x0, x1, y0, y1] = D.bounds;
if (D.follow) { x0 = D.follow.cx[0] - D.follow.w / 2; x1 = x0 + D.follow.w; }
const sc = Math.min(cv.width / (x1 - x0), cv.height / (y1 - y0));
cv.height = Math.ceil((y1 - y0) * sc);
const X = x => (x - x0) * sc, Y = y => cv.height - (y - y0) * sc;
const colors = ["#1f77b4","#ff7f0e","#2ca02c","#d62728","#9467bd","#8c564b","#e377c2","#7f7f7f",
                "#bcbd22","#17becf"];
const tcol = ["#d62728","#9467bd","#2ca02c","#ff7f0e","#17becf"];
function zig(a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1], L = Math.hypot(dx, dy);
  cx.beginPath(); cx.moveTo(X(a[0]), Y(a[1]));
  if (L > 1e-12) {
    const ux = dx / L, uy = dy / L, nx = -uy, ny = ux;
    for (let k = 0; k <= 16; k++) {
      const s = 0.2 + 0.6 * k / 16, amp = (k === 0 || k === 16) ? 0 : 0.08 * L * (k % 2 ? 1 : -1);
      cx.lineTo(X(a[0] + s * L * ux + amp * nx), Y(a[1] + s * L * uy + amp * ny));
    }
  }
  cx.lineTo(X(b[0]), Y(b[1])); cx.strokeStyle = "#333"; cx.lineWidth = 1.2; cx.stroke();
}
function draw(i) {
  if (D.follow) x0 = D.follow.cx[i] - D.follow.w / 2;  // the camera follows the mechanism
  cx.clearRect(0, 0, cv.width, cv.height);
  if (D.ground !== null) {
    cx.fillStyle = "#d9d9d9"; cx.fillRect(0, Y(D.ground), cv.width, cv.height - Y(D.ground));
    cx.strokeStyle = "#595959"; cx.lineWidth = 1.5; cx.beginPath();
    cx.moveTo(0, Y(D.ground)); cx.lineTo(cv.width, Y(D.ground)); cx.stroke();
  }
  for (const g of D.guides) {
    cx.strokeStyle = "rgba(110,110,110,0.5)"; cx.lineWidth = 5; cx.beginPath();
    cx.moveTo(X(g[0][0]), Y(g[0][1])); cx.lineTo(X(g[1][0]), Y(g[1][1])); cx.stroke();
  }
  for (let q = 0; q < D.pins.length; q++) {
    const p = D.pins[q];
    if (D.pins_from[q] > i) continue;  // not placed yet
    cx.fillStyle = "#4d4d4d"; cx.beginPath(); cx.moveTo(X(p[0]), Y(p[1]));
    cx.lineTo(X(p[0]) - 8, Y(p[1]) + 12); cx.lineTo(X(p[0]) + 8, Y(p[1]) + 12); cx.fill();
  }
  let k = 0;
  for (const [name, xy] of Object.entries(D.traces)) {
    cx.strokeStyle = tcol[k++ % 5]; cx.lineWidth = 1.5; cx.beginPath();
    for (let j = 0; j <= i; j++) { const q = xy[j]; j ? cx.lineTo(X(q[0]), Y(q[1])) : cx.moveTo(X(q[0]), Y(q[1])); }
    cx.stroke(); cx.fillStyle = cx.strokeStyle; cx.fillText(name, X(xy[i][0]) + 6, Y(xy[i][1]) - 6);
  }
  for (const s of D.springs) if (s.on[i]) zig(s.a[i], s.b[i]);
  D.links.forEach((lk, j) => {
    const P = lk.xy[i]; cx.beginPath(); cx.moveTo(X(P[0][0]), Y(P[0][1]));
    for (const q of P.slice(1)) cx.lineTo(X(q[0]), Y(q[1]));
    if (lk.closed) { cx.closePath(); cx.globalAlpha = 0.55; cx.fillStyle = colors[j % 10]; cx.fill();
      cx.globalAlpha = 1; cx.strokeStyle = "#000"; cx.lineWidth = 1.5; cx.stroke(); }
    else { cx.strokeStyle = colors[j % 10]; cx.lineWidth = 5; cx.lineCap = "round"; cx.stroke(); }
  });
  if (D.joints.length) for (const q of D.joints[i]) {
    cx.beginPath(); cx.arc(X(q[0]), Y(q[1]), 4, 0, 2 * Math.PI); cx.fillStyle = "#fff"; cx.fill();
    cx.strokeStyle = "#000"; cx.lineWidth = 1; cx.stroke();
  }
  for (const [name, xy] of Object.entries(D.masses)) {
    const q = xy[i]; cx.fillStyle = "#404040"; cx.beginPath();
    if (name === "robot") cx.rect(X(q[0]) - 9, Y(q[1]) - 9, 18, 18); else cx.arc(X(q[0]), Y(q[1]), 8, 0, 2 * Math.PI);
    cx.fill();
  }
  info.textContent = "t = " + D.t[i].toFixed(3) + " s, phase: " + D.phase[i];
}
let i = 0, playing = true, last = null, clock = D.t[0];
function tick(now) {
  if (playing && last !== null) {
    clock += (now - last) / 1000 * parseFloat(sel.value) * D.speed;
    if (clock > D.t[n - 1]) clock = D.t[0];
    while (i < n - 1 && D.t[i + 1] <= clock) i++;
    if (D.t[i] > clock) i = 0;
    slider.value = i; draw(i);
  }
  last = now; requestAnimationFrame(tick);
}
btn.onclick = () => { playing = !playing; btn.textContent = playing ? "pause" : "play"; };
slider.oninput = () => { i = +slider.value; clock = D.t[i]; draw(i); };
draw(0); requestAnimationFrame(tick);
</script></body></html>
"""


def animate(run, model, out, *, trace=(), fps: float = 30.0, speed: float = 1.0,
            dpi: float = 100.0, at: float | None = None, progress=None) -> Path:
    """Write a movie, HTML player or still of a run; returns the file written.

    Parameters
    ----------
    run : bondleg.runtime.Run
    model : bondleg.runtime.Model
    out : str or Path
        ``.mp4`` (ffmpeg; GIF beside it without ffmpeg), ``.gif``, ``.html`` or ``.png``.
    trace : iterable of str
        Points to trace (see :func:`trace_points`).
    fps, speed : float
        Frames per second of the movie, and model seconds per second of it.
    at : float, optional
        For ``.png``: the time of the frame (default: the end).
    progress : callable (str) -> None, optional
        Told what is being written (stderr in the command line).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ModelError(f"`--out {out}`: unknown file type {out.suffix or '(none)'!r}; use "
                         f"{', '.join(FORMATS)}")
    if not (np.isfinite(fps) and fps > 0) or not (np.isfinite(speed) and speed > 0):
        raise ModelError("`--fps` and `--speed` must be positive numbers")
    if len(run.t) == 0:
        raise ModelError(f"run of {run.model!r} has no rows to draw")
    scene = scene_of(run, model)
    traces = trace_points(run, scene, list(trace))
    say = progress or (lambda s: None)
    if suffix == ".png":
        if at is not None and not (np.isfinite(at) and run.t[0] <= at <= run.t[-1]):
            raise ModelError(f"`--at {at:g}`: the run covers t = {run.t[0]:g} to {run.t[-1]:g} s; "
                             "give a time within it (or raise --t-end)")
        row = None if at is None else int(np.clip(np.searchsorted(run.t, at), 0, len(run.t) - 1))
        frame_figure(run, scene, traces, row).savefig(out, dpi=dpi)
        return out
    rows = frame_rows(run.t, fps, speed)
    if suffix == ".html":
        out.write_text(_html(run, scene, traces, rows, fps, speed), encoding="utf-8")
        return out
    from matplotlib import animation
    from matplotlib.figure import Figure

    ffmpeg = find_ffmpeg() if suffix == ".mp4" else None
    if suffix == ".mp4" and ffmpeg is None:
        gif = out.with_suffix(".gif")
        say(f"ffmpeg is not installed (neither on the PATH nor from the package imageio-ffmpeg, "
            f"`pip install 'bondleg[video]'`): writing {gif} (GIF, Pillow) instead of {out}")
        out, suffix = gif, ".gif"
    fig = Figure(figsize=(7.0, 6.0))
    ax = fig.subplots()
    _style_axes(ax, scene, _title(run))
    art = _Artist(ax, scene, traces)
    fig.tight_layout()
    if suffix == ".mp4":
        import matplotlib

        matplotlib.rcParams["animation.ffmpeg_path"] = ffmpeg
        # yuv420p: the pixel format every player decodes (ffmpeg keeps rgba otherwise)
        writer = animation.FFMpegWriter(fps=fps, bitrate=2400, extra_args=["-pix_fmt", "yuv420p"])
    else:
        writer = animation.PillowWriter(fps=fps)
    say(f"writing {len(rows)} frames to {out}")
    with writer.saving(fig, str(out), dpi=dpi):
        for i in rows:
            art.update(int(i))
            writer.grab_frame()
    return out
