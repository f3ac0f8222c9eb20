"""Drawing bond graphs with matplotlib (Agg; no pyplot state).

A drawing shows, for a (frozen) bond graph:

- every element as a label ``kind:name`` (``I:thigh.J``, ``C:spring``); a
  junction as its symbol ``0`` or ``1`` with its name in small type below;
- every bond as a line from tail to head with the power half-arrow at the head
  (a short barb on the left side of the bond's direction);
- the causal stroke of every bond (from :func:`bondgraph.assign_causality`): a
  short bar across the bond at the end that receives effort;
- optionally some bonds in grey (the reduction's "reduced" bonds: kept bonds
  black, reduced bonds grey; an element whose bonds are all grey is greyed too)
  and some elements or bonds highlighted.

Layouts (``layout=``): ``"kamada"`` (Kamada-Kawai), ``"spring"``
(Fruchterman-Reingold with a fixed seed) and ``"dot-like"`` (layers along the
power direction, sources on the left, ordered by the barycentre heuristic). A
graph with submodels (names ``thigh.J``, ``tibia.w``) is laid out per
namespace: each submodel with the chosen layout, then the submodels and the
top-level elements as a graph of discs, each submodel turned to shorten the
bonds between submodels, and overlapping labels pushed apart. The figure size
grows with the drawing, so a 120-element leg stays legible.

The figure carries what was drawn (for tests and for the reduction's figures):
``fig.bondleg_counts`` (``elements``, ``bonds``, ``half_arrows``,
``causal_strokes``, ``grey_bonds``, ``highlighted``), ``fig.bondleg_artists``
(per bond index: its ``bond``, ``arrow`` and ``stroke`` Line2D) and
``fig.bondleg_labels`` (element name -> the label texts drawn) and
``fig.bondleg_positions`` (element name -> its (x, y) in data units).
"""

from __future__ import annotations

import difflib
import math
import textwrap
from pathlib import Path

import networkx as nx
import numpy as np

from bondgraph.errors import ModelError

__all__ = ["draw_bond_graph", "save_figure", "element_label", "LAYOUTS", "FORMATS"]

LAYOUTS = ("kamada", "spring", "dot-like")
FORMATS = (".png", ".svg")

_BLACK = "#111111"
_GREY = "#b4b4b4"
_HIGHLIGHT = "#c0392b"
# label background per element kind
_FACE = {
    "Se": "#dff3df", "Sf": "#dff3df",
    "I": "#dde9f7", "C": "#dde9f7",
    "R": "#fbe6d4",
    "TF": "#ece3f5", "MTF": "#ece3f5", "GY": "#f5e3ec", "MGY": "#f5e3ec",
    "0": "#ffffff", "1": "#ffffff",
}
_GROUP_FACE = ("#f3f6fb", "#f8f3ec", "#f1f7f1", "#f7f1f6", "#f5f5ee", "#eef6f7", "#f7efef")
_CHAR_W = 0.62  # mean glyph width / font size (DejaVu Sans, with margin)


def element_label(el) -> str:
    """``kind:name``, e.g. ``I:thigh.J``; a junction's symbol is its kind (``0``, ``1``)."""
    return f"{el.kind}:{el.name}"


# --------------------------------------------------------------------------- layout
def _undirected(fg, nodes=None) -> nx.Graph:
    G = nx.Graph()
    nodes = range(fg.n_elements) if nodes is None else nodes
    G.add_nodes_from(nodes)
    for t, h in fg.bonds:
        if t in G and h in G and t != h:
            G.add_edge(t, h)
    return G


def _normalise(pos: dict, G: nx.Graph) -> dict:
    """Centre on the origin and scale to a median edge length of 1."""
    if not pos:
        return pos
    P = np.array([pos[n] for n in pos], dtype=float)
    P -= P.mean(axis=0)
    lengths = [np.hypot(*(np.asarray(pos[a]) - pos[b])) for a, b in G.edges]
    lengths = [v for v in lengths if v > 1e-12]
    s = 1.0 / float(np.median(lengths)) if lengths else 1.0
    return {n: P[i] * s for i, n in enumerate(pos)}


def _layered(G: nx.Graph, D: nx.DiGraph, roots) -> dict:
    """Longest-path layers along D (cycles broken by DFS), barycentre ordering."""
    order = sorted(G.nodes, key=lambda n: (n not in roots, n))
    dag = nx.DiGraph()
    dag.add_nodes_from(G.nodes)
    state = {}

    for s in order:
        if s in state:
            continue
        stack = [(s, iter(sorted(D.successors(s))))]
        state[s] = 1
        while stack:
            v, it = stack[-1]
            w = next(it, None)
            if w is None:
                state[v] = 2
                stack.pop()
            elif w not in state:
                dag.add_edge(v, w)
                state[w] = 1
                stack.append((w, iter(sorted(D.successors(w)))))
            elif state[w] == 2:
                dag.add_edge(v, w)
            # state[w] == 1: a back edge, left out
    layer = {}
    for v in nx.topological_sort(dag):
        preds = list(dag.predecessors(v))
        layer[v] = 1 + max(layer[u] for u in preds) if preds else 0
    layers: dict[int, list] = {}
    for v in sorted(layer):
        layers.setdefault(layer[v], []).append(v)
    ks = sorted(layers)
    rank = {v: i for k in ks for i, v in enumerate(layers[k])}
    for sweep in range(8):
        seq = ks[1:] if sweep % 2 == 0 else ks[-2::-1]
        for k in seq:
            def bary(v, k=k):
                nb = [rank[u] for u in G.neighbors(v) if layer[u] != k]
                return (sum(nb) / len(nb)) if nb else rank[v]
            layers[k].sort(key=lambda v, bary=bary: (bary(v), rank[v]))
            for i, v in enumerate(layers[k]):
                rank[v] = i
    pos = {}
    for k in ks:
        n = len(layers[k])
        for i, v in enumerate(layers[k]):
            pos[v] = np.array([1.6 * k, -(i - (n - 1) / 2.0)])
    return pos


def _base_layout(fg, nodes, algo: str) -> dict:
    """Positions of `nodes` (element indices) with `algo`, component by component."""
    G = _undirected(fg, nodes)
    comps = sorted((sorted(c) for c in nx.connected_components(G)), key=lambda c: (-len(c), c[0]))
    placed: dict = {}
    x_off = 0.0
    for comp in comps:
        H = G.subgraph(comp)
        if len(comp) == 1:
            pos = {comp[0]: np.zeros(2)}
        elif algo == "spring":
            pos = nx.spring_layout(H, seed=20140132, iterations=200)
        elif algo == "dot-like":
            D = nx.DiGraph()
            D.add_nodes_from(comp)
            D.add_edges_from((t, h) for t, h in fg.bonds if t in H and h in H)
            roots = {v for v in comp if fg.elements[v].kind in ("Se", "Sf")}
            pos = _layered(H, D, roots)
        else:
            pos = nx.kamada_kawai_layout(H)
        pos = _normalise(pos, H)
        P = np.array([pos[v] for v in comp])
        lo = P.min(axis=0)
        hi = P.max(axis=0)
        for v in comp:
            placed[v] = pos[v] - [lo[0] - x_off, (lo[1] + hi[1]) / 2]
        x_off += (hi[0] - lo[0]) + 1.5
    return _normalise(placed, G) if len(comps) > 1 else placed


def _namespace(name: str) -> str | None:
    return name.split(".", 1)[0] if "." in name else None


def _rotations():
    for flip in (1.0, -1.0):
        for k in range(24):
            a = 2 * math.pi * k / 24
            c, s = math.cos(a), math.sin(a)
            yield np.array([[c, -s * flip], [s, c * flip]])


def _grouped_layout(fg, algo: str, groups: dict, wid: dict, hei: dict) -> dict:
    """Each namespace laid out alone (a rigid unit), then the units placed and packed.

    1. every submodel gets its own layout, its labels pushed apart;
    2. the units (submodels and top-level elements) are placed by a Kamada-Kawai layout
       of the graph of units, with edge lengths the sum of their radii;
    3. each submodel is turned (and mirrored) to shorten the bonds that leave it;
    4. the units are packed: pulled along their external bonds, pushed apart where
       their label boxes overlap; then 3 and 4 once more.
    """
    inner: dict = {}
    for gname, members in groups.items():
        pos = _base_layout(fg, members, algo)
        pos = _separate(pos, wid, hei, pad=0.18)
        c = np.mean([pos[v] for v in members], axis=0)
        inner[gname] = {v: pos[v] - c for v in members}
    owner: dict = {}
    for gname, members in groups.items():
        for v in members:
            owner[v] = ("g", gname)
    for v in range(fg.n_elements):
        owner.setdefault(v, ("e", v))
        if owner[v][0] == "e":
            inner[("e", v)] = {v: np.zeros(2)}
    units = sorted(set(owner.values()), key=str)
    members_of = {u: (groups[u[1]] if u[0] == "g" else [u[1]]) for u in units}
    offs = {u: (inner[u[1]] if u[0] == "g" else inner[u]) for u in units}
    rot = {u: np.eye(2) for u in units}

    def extent(u):
        """Half-extents of unit u's label boxes about its centre, for its current turn."""
        P = np.array([rot[u] @ offs[u][v] for v in members_of[u]])
        w = np.array([wid[v] for v in members_of[u]]) / 2
        h = np.array([hei[v] for v in members_of[u]]) / 2
        top = 0.35 if u[0] == "g" else 0.0  # room for the submodel's name
        return np.array([(P[:, 0] - w).min(), (P[:, 1] - h).min(),
                         (P[:, 0] + w).max(), (P[:, 1] + h).max() + top])

    rad = {}
    for u in units:
        e = extent(u)
        rad[u] = 0.5 * math.hypot(e[2] - e[0], e[3] - e[1]) + 0.3
    Q = nx.Graph()
    Q.add_nodes_from(units)
    for t, h in fg.bonds:
        a, b = owner[t], owner[h]
        if a != b:
            Q.add_edge(a, b, length=rad[a] + rad[b] + 0.8)
    centre: dict = {}
    x_off = 0.0
    for comp in sorted((sorted(c, key=str) for c in nx.connected_components(Q)), key=lambda c: -len(c)):
        H = Q.subgraph(comp)
        if len(comp) == 1:
            pos = {comp[0]: np.zeros(2)}
        else:
            pos = nx.kamada_kawai_layout(H, weight="length")
            d = np.array([np.hypot(*(pos[a] - pos[b])) for a, b in H.edges])
            want = np.array([H.edges[e]["length"] for e in H.edges])
            s = float(d @ want / (d @ d)) if d @ d > 0 else 1.0
            pos = {n: np.asarray(pos[n]) * s for n in pos}
        lo = min(pos[n][0] - rad[n] for n in comp)
        hi = max(pos[n][0] + rad[n] for n in comp)
        for n in comp:
            centre[n] = pos[n] + np.array([x_off - lo, 0.0])
        x_off += hi - lo + 1.0
    external = [(owner[t], t, owner[h], h) for t, h in fg.bonds if owner[t] != owner[h]]

    def where(v):
        u = owner[v]
        return centre[u] + rot[u] @ offs[u][v]

    def turn():
        for u in units:
            if u[0] != "g":
                continue
            ext = [(t, h) for a, t, b, h in external if u in (a, b)]
            if not ext:
                continue
            best, best_cost = rot[u], math.inf
            for Rm in _rotations():
                cost = 0.0
                for t, h in ext:
                    pa = centre[u] + Rm @ offs[u][t] if owner[t] == u else where(t)
                    pb = centre[u] + Rm @ offs[u][h] if owner[h] == u else where(h)
                    cost += float(np.sum((pa - pb) ** 2))
                if cost < best_cost - 1e-12:
                    best, best_cost = Rm, cost
            rot[u] = best

    def pack(iters=250):
        gap = 0.9
        for it in range(iters):
            # pull along the external bonds (towards a bond length of about 1)
            move = {u: np.zeros(2) for u in units}
            count = {u: 0 for u in units}
            for a, t, b, h in external:
                d = where(h) - where(t)
                dist = math.hypot(*d)
                if dist > 1.0:
                    f = d * (1.0 - 1.0 / dist)
                    move[a] += f
                    move[b] -= f
                    count[a] += 1
                    count[b] += 1
            step = 0.25 if it < iters - 50 else 0.05
            for u in units:
                if count[u]:
                    centre[u] = centre[u] + step * move[u] / count[u]
            # push overlapping units apart (their label boxes, padded)
            ext = {u: extent(u) for u in units}
            for _ in range(3):
                moved = False
                for i, a in enumerate(units):
                    for b in units[i + 1:]:
                        ea, eb = ext[a], ext[b]
                        ca, cb = centre[a], centre[b]
                        ox = min(ca[0] + ea[2], cb[0] + eb[2]) - max(ca[0] + ea[0], cb[0] + eb[0]) + gap
                        oy = min(ca[1] + ea[3], cb[1] + eb[3]) - max(ca[1] + ea[1], cb[1] + eb[1]) + gap
                        if ox <= 0 or oy <= 0:
                            continue
                        moved = True
                        wa, wb = len(members_of[a]), len(members_of[b])
                        fa, fb = wb / (wa + wb), wa / (wa + wb)  # the smaller unit moves more
                        mid_a = ca + (ea[:2] + ea[2:]) / 2
                        mid_b = cb + (eb[:2] + eb[2:]) / 2
                        if ox < oy:
                            sgn = 1.0 if mid_a[0] >= mid_b[0] else -1.0
                            centre[a] = ca + [sgn * ox * fa, 0.0]
                            centre[b] = cb - [sgn * ox * fb, 0.0]
                        else:
                            sgn = 1.0 if mid_a[1] >= mid_b[1] else -1.0
                            centre[a] = ca + [0.0, sgn * oy * fa]
                            centre[b] = cb - [0.0, sgn * oy * fb]
                if not moved:
                    break

    turn()
    pack()
    turn()
    pack()
    return {v: where(v) for v in range(fg.n_elements)}


def _separate(pos: dict, w: dict, h: dict, pad: float, iters: int = 400) -> dict:
    """Push overlapping label boxes (width w, height h, data units) apart."""
    keys = list(pos)
    if len(keys) < 2:
        return pos
    X = np.array([pos[k] for k in keys], dtype=float)
    W = np.array([w[k] for k in keys])
    H = np.array([h[k] for k in keys])
    for _ in range(iters):
        dx = X[:, None, 0] - X[None, :, 0]
        dy = X[:, None, 1] - X[None, :, 1]
        ox = (W[:, None] + W[None, :]) / 2 + pad - np.abs(dx)
        oy = (H[:, None] + H[None, :]) / 2 + pad - np.abs(dy)
        hit = (ox > 0) & (oy > 0)
        np.fill_diagonal(hit, False)
        if not hit.any():
            break
        # move along the axis of least overlap, half each
        alongx = hit & (ox / (W[:, None] + W[None, :]) <= oy / (H[:, None] + H[None, :]))
        alongy = hit & ~alongx
        sx = np.where(dx >= 0, 1.0, -1.0)
        sy = np.where(dy >= 0, 1.0, -1.0)
        # break exact ties deterministically by index
        tie = np.sign(np.subtract.outer(np.arange(len(keys)), np.arange(len(keys))) + 0.5)
        sx = np.where(dx == 0, tie, sx)
        sy = np.where(dy == 0, tie, sy)
        X[:, 0] += 0.5 * np.sum(np.where(alongx, ox * sx, 0.0), axis=1) / 2 * 1.05
        X[:, 1] += 0.5 * np.sum(np.where(alongy, oy * sy, 0.0), axis=1) / 2 * 1.05
    return {k: X[i] for i, k in enumerate(keys)}


# --------------------------------------------------------------------------- drawing
def _as_frozen(graph):
    from bondgraph import BondGraph, FrozenGraph

    if isinstance(graph, FrozenGraph):
        return graph
    if isinstance(graph, BondGraph):
        return graph.freeze()
    raise ModelError(
        f"draw_bond_graph: `graph_or_frozen` must be a BondGraph or a FrozenGraph, got "
        f"{type(graph).__name__}")


def _bond_set(fg, names, what: str) -> set:
    """Bond indices of `names` (bond names or indices); unknown names raise ModelError."""
    if names is None:
        return set()
    if isinstance(names, (str, int)):
        names = [names]
    index = {n: i for i, n in enumerate(fg.bond_names)}
    out, bad = set(), []
    for n in names:
        if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 0 <= n < fg.n_bonds:
            out.add(int(n))
        elif n in index:
            out.add(index[n])
        else:
            bad.append(n)
    if bad:
        hint = difflib.get_close_matches(str(bad[0]), list(index), n=3)
        raise ModelError(
            f"`{what}`: no bond {', '.join(repr(b) for b in bad)} in graph {fg.name!r}"
            + (f" (did you mean {', '.join(repr(h) for h in hint)}?)" if hint else "")
            + f"; give bond names or indices 0..{fg.n_bonds - 1}")
    return out


def _exit(p, q, shape):
    """Where the segment p -> q leaves `shape` (a box (x0, y0, x1, y1) or a circle (cx, cy, r))."""
    if len(shape) == 3:
        c = np.array(shape[:2])
        d = q - p
        a = float(d @ d)
        if a == 0.0:
            return p
        w = p - c
        b = float(w @ d)
        disc = b * b - a * (float(w @ w) - shape[2] ** 2)
        t = (-b + math.sqrt(max(disc, 0.0))) / a
        return p + max(0.0, min(t, 1.0)) * d
    return _clip(p, q, shape)


def _inside(pt, shape) -> bool:
    if len(shape) == 3:
        return math.hypot(pt[0] - shape[0], pt[1] - shape[1]) < shape[2]
    return shape[0] < pt[0] < shape[2] and shape[1] < pt[1] < shape[3]


def _clip_rects(p, q, shapes):
    """Where the ray p -> q leaves the union of `shapes` (p inside the first), capped at q."""
    cur = _exit(p, q, shapes[0])
    for _ in range(len(shapes)):
        inside = [r for r in shapes[1:] if _inside(cur, r)]
        if not inside:
            break
        nxt = _exit(cur, q, inside[0])
        if np.allclose(nxt, cur):
            break
        cur = nxt
    return cur


def _clip(p, q, box):
    """The point where the segment p -> q leaves the box (x0, y0, x1, y1) around p."""
    x0, y0, x1, y1 = box
    d = q - p
    t = 1.0
    for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
        if d[k] > 1e-15:
            t = min(t, (hi - p[k]) / d[k])
        elif d[k] < -1e-15:
            t = min(t, (lo - p[k]) / d[k])
    return p + max(0.0, min(t, 1.0)) * d


def draw_bond_graph(graph_or_frozen, ax=None, causality=True, highlight=None, grey=None,
                    layout: str = "kamada", *, group: bool | None = None,
                    bond_numbers: bool | None = None, title: str | None = None,
                    legend: bool = True):
    """Draw a bond graph; return the matplotlib Figure.

    Parameters
    ----------
    graph_or_frozen : BondGraph or FrozenGraph
    ax : matplotlib Axes, optional
        Draw into this axes (its figure is returned). By default a new Figure
        (Agg canvas, no pyplot) sized to the drawing.
    causality : bool or Causality
        Draw the causal strokes: True computes them with
        :func:`bondgraph.assign_causality`; a :class:`~bondgraph.Causality` is
        used as given; False draws none.
    highlight : iterable of str, optional
        Element names (drawn with a red frame) and bond names (drawn red).
    grey : iterable of str or int, optional
        Bond names or indices drawn grey (reduced bonds); elements whose bonds
        are all grey are greyed as well.
    layout : {"kamada", "spring", "dot-like"}
    group : bool, optional
        Lay out per submodel namespace (default: when there are two or more).
    bond_numbers : bool, optional
        Write each bond's index beside it (default: graphs of up to 40 bonds).
    title : str, optional
        Default ``"<name>: n elements, m bonds"``.
    legend : bool
        A one-line key to the notation under the drawing.

    Returns
    -------
    matplotlib.figure.Figure
        With ``bondleg_counts``, ``bondleg_artists`` and ``bondleg_labels``.

    Raises
    ------
    ModelError
        For an unknown layout, bond or element name, or a graph that is not a bond graph.
    CausalityError
        If `causality` is True and the graph admits no causality (draw with
        ``causality=False``).

    Examples
    --------
    >>> from bondgraph.examples import rlc
    >>> fig = draw_bond_graph(rlc(), grey=["resistor"])
    >>> fig.bondleg_counts["causal_strokes"], fig.bondleg_counts["grey_bonds"]
    (4, 1)
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyBboxPatch

    from bondgraph import Causality, assign_causality

    fg = _as_frozen(graph_or_frozen)
    if layout not in LAYOUTS:
        raise ModelError(f"`layout` must be one of {', '.join(LAYOUTS)}; got {layout!r}")
    if causality is True:
        caus = assign_causality(fg)
    elif isinstance(causality, Causality):
        if len(causality.effort_in) != fg.n_bonds:
            raise ModelError(
                f"`causality` has {len(causality.effort_in)} bonds, graph {fg.name!r} has "
                f"{fg.n_bonds}; assign it on this graph")
        caus = causality
    elif causality is False or causality is None:
        caus = None
    else:
        raise ModelError(f"`causality` must be True, False or a Causality; got {causality!r}")
    grey_b = _bond_set(fg, grey, "grey")
    hl_el, hl_names = set(), []
    for n in ([highlight] if isinstance(highlight, str) else (highlight or ())):
        if n in fg._index:
            hl_el.add(fg._index[n])
        else:
            hl_names.append(n)
    hl_b = _bond_set(fg, hl_names, "highlight") if hl_names else set()

    n_el, n_b = fg.n_elements, fg.n_bonds
    big = n_el > 40
    fs = 7.0 if big else 9.0
    if bond_numbers is None:
        bond_numbers = n_b <= 40
    in_per_unit = 1.05 if big else 1.15

    groups: dict = {}
    for i, el in enumerate(fg.elements):
        ns = _namespace(el.name)
        if ns is not None:
            groups.setdefault(ns, []).append(i)
    if group is None:
        group = len(groups) >= 2

    # ---- label sizes (estimated, in data units)
    def text_w(s, size):
        return len(s) * _CHAR_W * size / 72.0 / in_per_unit

    wid, hei = {}, {}
    for i, el in enumerate(fg.elements):
        if el.is_junction:
            wid[i] = max(text_w(el.kind, fs + 3), text_w(el.name, fs - 1.5)) + 8 / 72 / in_per_unit
            hei[i] = ((fs + 3) * 1.35 + (fs - 1.5) * 1.3) / 72 / in_per_unit
        else:
            wid[i] = text_w(element_label(el), fs) + 8 / 72 / in_per_unit
            hei[i] = fs * 1.6 / 72 / in_per_unit
    # ---- positions, then labels pushed apart
    if group and groups:
        pos = _grouped_layout(fg, layout, groups, wid, hei)
    else:
        pos = _base_layout(fg, list(range(n_el)), layout)
    pos = _separate(pos, wid, hei, pad=0.18)
    P = np.array([pos[i] for i in range(n_el)])
    W = np.array([wid[i] for i in range(n_el)])
    Hh = np.array([hei[i] for i in range(n_el)])
    margin = 0.35
    xlo, xhi = (P[:, 0] - W / 2).min() - margin, (P[:, 0] + W / 2).max() + margin
    ylo, yhi = (P[:, 1] - Hh / 2).min() - margin, (P[:, 1] + Hh / 2).max() + margin
    if group and groups:
        xlo, xhi, ylo, yhi = xlo - 0.2, xhi + 0.2, ylo - 0.2, yhi + 0.45

    # ---- figure
    head_in, foot_in = 0.45, (0.5 if legend else 0.1)
    if ax is None:
        fw = max(3.5, (xhi - xlo) * in_per_unit)
        fh = max(2.5, (yhi - ylo) * in_per_unit + head_in + foot_in)
        fig = Figure(figsize=(fw, fh))
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(fig)
        ax = fig.add_axes([0.0, foot_in / fh, 1.0, 1.0 - (head_in + foot_in) / fh])
    else:
        fig = ax.figure
        if fig.canvas is None or not hasattr(fig.canvas, "get_renderer"):
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            FigureCanvasAgg(fig)
    ax.set_axis_off()
    ax.set_xlim(xlo, xhi)
    ax.set_ylim(ylo, yhi)
    ax.set_aspect("equal", adjustable="datalim")

    # ---- element labels
    el_grey = set()
    if grey_b:
        for i in range(n_el):
            bs = [b for b, _ in fg.incidence[i]]
            if bs and all(b in grey_b for b in bs):
                el_grey.add(i)
    labels: dict = {}
    patches: dict = {}
    for i, el in enumerate(fg.elements):
        x, y = pos[i]
        colour = _GREY if i in el_grey else _BLACK
        edge = _HIGHLIGHT if i in hl_el else ("#d0d0d0" if i in el_grey else "#7a7a7a")
        lw = 1.8 if i in hl_el else 0.6
        face = "#f6f6f6" if i in el_grey else _FACE.get(el.kind, "#ffffff")
        if el.is_junction:
            sym = ax.text(x, y + (fs - 1.5) * 0.62 / 72 / in_per_unit, el.kind, ha="center",
                          va="center", fontsize=fs + 3, fontweight="bold", color=colour, zorder=5,
                          gid=f"element:{el.name}",
                          bbox=dict(boxstyle="round,pad=0.12", fc=face, ec="none"))
            nm = ax.text(x, y - (fs + 3) * 0.55 / 72 / in_per_unit, el.name, ha="center",
                         va="center", fontsize=fs - 1.5, color="#555555" if i not in el_grey
                         else _GREY, zorder=5,
                         bbox=dict(boxstyle="round,pad=0.08", fc="white", ec="none", alpha=0.85))
            if i in hl_el:
                sym.get_bbox_patch().set(ec=_HIGHLIGHT, lw=lw)
            labels[el.name] = [sym, nm]
            patches[i] = [sym, nm]
        else:
            t = ax.text(x, y, element_label(el), ha="center", va="center", fontsize=fs,
                        color=colour, zorder=5, gid=f"element:{el.name}",
                        bbox=dict(boxstyle="round,pad=0.25", fc=face, ec=edge, lw=lw))
            labels[el.name] = [t]
            patches[i] = [t]

    # text extents in data coordinates (after the aspect is applied)
    fig.canvas.draw()  # places the label boxes and applies the aspect
    renderer = fig.canvas.get_renderer()
    inv = ax.transData.inverted()
    px_per_unit = abs(ax.transData.transform((1.0, 0.0))[0] - ax.transData.transform((0.0, 0.0))[0])
    rects = {}  # per element, its label boxes (data units), the main one first
    anchor = {}  # where its bonds aim: the centre of its main box
    for i, arts in patches.items():
        rects[i] = []
        for a in arts:
            bp = a.get_bbox_patch()
            e = (bp if bp is not None else a).get_window_extent(renderer)
            (x0, y0), (x1, y1) = inv.transform([[e.x0, e.y0], [e.x1, e.y1]])
            rects[i].append((x0 - 0.02, y0 - 0.02, x1 + 0.02, y1 + 0.02))
        r = rects[i][0]
        anchor[i] = np.array([(r[0] + r[2]) / 2, (r[1] + r[3]) / 2])
        if fg.elements[i].is_junction:
            # bonds meet a junction on a circle round its symbol, so their strokes spread out
            rad_j = max(0.5 * math.hypot(r[2] - r[0], r[3] - r[1]), 8.0 * fig.dpi / 72.0 / px_per_unit)
            rects[i][0] = (anchor[i][0], anchor[i][1], rad_j)
    boxes = {}
    for i, rs in rects.items():
        bx = [r if len(r) == 4 else (r[0] - r[2], r[1] - r[2], r[0] + r[2], r[1] + r[2]) for r in rs]
        boxes[i] = (min(r[0] for r in bx), min(r[1] for r in bx), max(r[2] for r in bx),
                    max(r[3] for r in bx))
    ax.set_autoscale_on(False)
    pt = fig.dpi / 72.0 / px_per_unit  # one point in data units
    barb = 7.0 * pt
    stroke = 4.5 * pt

    # ---- submodel backgrounds
    if group and groups:
        for k, (gname, members) in enumerate(sorted(groups.items())):
            B = np.array([boxes[v] for v in members])
            x0, y0 = B[:, 0].min() - 0.12, B[:, 1].min() - 0.12
            x1, y1 = B[:, 2].max() + 0.12, B[:, 3].max() + 0.12
            ax.add_patch(FancyBboxPatch((x0, y0), x1 - x0, y1 - y0,
                                        boxstyle="round,pad=0.05,rounding_size=0.25",
                                        fc=_GROUP_FACE[k % len(_GROUP_FACE)], ec="#9aa5b5",
                                        lw=0.8, ls="--", zorder=0))
            ax.text(x0 + 0.08, y1 + 0.04, gname, ha="left", va="bottom", fontsize=fs + 1,
                    fontstyle="italic", color="#44536a", zorder=1)

    # ---- bonds
    artists: dict = {}
    n_arrows = n_strokes = 0
    pair_count: dict = {}
    pair_seen: dict = {}
    for t, h in fg.bonds:
        key = (min(t, h), max(t, h))
        pair_count[key] = pair_count.get(key, 0) + 1
    for b, (t, h) in enumerate(fg.bonds):
        key = (min(t, h), max(t, h))
        k = pair_seen.get(key, 0)
        pair_seen[key] = k + 1
        pt_t, pt_h = anchor[t], anchor[h]
        d = pt_h - pt_t
        if np.hypot(*d) < 1e-12:
            d = np.array([1e-3, 0.0])
        u = d / np.hypot(*d)
        nrm = np.array([-u[1], u[0]])
        off = (k - (pair_count[key] - 1) / 2.0) * 9.0 * pt
        a0 = _clip_rects(pt_t + off * nrm, pt_h + off * nrm, rects[t])
        a1 = _clip_rects(pt_h + off * nrm, pt_t + off * nrm, rects[h])
        colour = _HIGHLIGHT if b in hl_b else (_GREY if b in grey_b else _BLACK)
        lw = 1.7 if b in hl_b else 1.05
        z = 2 if b in grey_b else 3
        line = Line2D([a0[0], a1[0]], [a0[1], a1[1]], color=colour, lw=lw, zorder=z,
                      solid_capstyle="butt", gid=f"bond:{fg.bond_names[b]}")
        ax.add_line(line)
        # power half-arrow: a barb on the left of the direction, at the head
        tip = a1 - u * barb + nrm * barb * 0.55
        arrow = Line2D([a1[0], tip[0]], [a1[1], tip[1]], color=colour, lw=lw, zorder=z,
                       solid_capstyle="round")
        ax.add_line(arrow)
        n_arrows += 1
        rec = {"bond": line, "arrow": arrow, "stroke": None}
        if caus is not None:
            end = a1 if caus.effort_in[b] == h else a0
            s0, s1 = end + nrm * stroke, end - nrm * stroke
            st = Line2D([s0[0], s1[0]], [s0[1], s1[1]], color=colour, lw=lw * 1.35, zorder=z,
                        solid_capstyle="butt")
            ax.add_line(st)
            rec["stroke"] = st
            n_strokes += 1
        if bond_numbers:
            mid = (a0 + a1) / 2 - nrm * 5.5 * pt
            ax.text(mid[0], mid[1], str(b), ha="center", va="center", fontsize=fs - 2.5,
                    color="#8a8a8a" if b not in grey_b else "#c8c8c8", zorder=4)
        artists[b] = rec

    if title is None:
        title = f"{fg.name}: {n_el} elements, {n_b} bonds"
    if title:
        fig.text(0.5, 1.0 - 0.12 / fig.get_figheight(), title, ha="center", va="top",
                 fontsize=fs + 3)
    if legend:
        key = "half-arrow: power direction (tail -> head)"
        if caus is not None:
            key += "   |   bar across a bond: causal stroke (the end that receives effort)"
        if grey_b:
            key += "   |   grey: reduced bonds"
        if bond_numbers:
            key += "   |   small numbers: bond indices"
        kfs = max(6.0, fs - 2.5)
        width = max(20, int(fig.get_figwidth() * 72 / (kfs * 0.54)) - 4)
        parts = key.split("   |   ")
        lines, cur = [], ""
        for part in parts:
            trial = f"{cur}   |   {part}" if cur else part
            if len(trial) > width and cur:
                lines.append(cur)
                cur = part
            else:
                cur = trial
        lines.append(cur)
        key = "\n".join(textwrap.fill(x, width) for x in lines)
        fig.text(0.5, 0.08 / fig.get_figheight(), key, ha="center", va="bottom",
                 fontsize=kfs, color="#555555", linespacing=1.3)

    fig.bondleg_counts = {
        "elements": n_el,
        "bonds": n_b,
        "half_arrows": n_arrows,
        "causal_strokes": n_strokes,
        "grey_bonds": len(grey_b),
        "highlighted": len(hl_el) + len(hl_b),
    }
    fig.bondleg_artists = artists
    fig.bondleg_labels = labels
    fig.bondleg_positions = {fg.elements[i].name: tuple(pos[i]) for i in range(n_el)}
    return fig


def save_figure(fig, path, dpi: float | None = None, arg: str = "path") -> Path:
    """Save `fig` as PNG or SVG by the extension of `path` (SVG text stays text).

    Raises
    ------
    ModelError
        On an extension other than ``.png`` or ``.svg`` (the message names `arg`).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise ModelError(
            f"`{arg}` {str(path)!r}: unknown file extension {ext or '(none)'!r}; "
            f"use {' or '.join(FORMATS)}")
    import matplotlib

    if dpi is None:
        # about 150 dpi, fewer for very large drawings (at most ~6000 px a side)
        dpi = min(150.0, 6000.0 / max(fig.get_figwidth(), fig.get_figheight()))
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        from .plots import save_figure

        save_figure(fig, path, dpi=dpi, format=ext[1:], facecolor="white")
    return path
