"""The reduced bond graph: cut bonds, terminate their ends, tidy the junctions.

Rule for a removed bond
-----------------------
A removed bond is cut and each of its two ends is fed by a zero source, so the
bond carries no power. Which source, per end (``zero=None``, the default):

- at a 1-junction end: Se(0), zero effort. It drops out of the junction's
  effort sum and constrains nothing: the bond is simply deleted there.
- at a 0-junction end: Sf(0), zero flow. It drops out of the flow sum: the
  bond is deleted there too.
- at a one-port end (I, C, R, Se, Sf): the element has lost its only bond and
  is dropped.
- at a two-port end (TF, MTF, GY, MGY): the two-port is dropped and the cut
  goes on through its other bond, the zero source transmitted through it
  (TF/MTF pass Se(0) as Se(0) and Sf(0) as Sf(0); GY/MGY swap them). The kind
  entering the chain is chosen so it arrives neutral (as above) at the first
  junction behind the chain.

So with the default every end sees "zero effort at a 1-junction, zero flow at
a 0-junction": the removed bond and everything that only hung on it vanish,
and no new constraint is added. ``zero={"bond": "effort"}`` (or ``"flow"``)
instead feeds *both* ends with Se(0) (or Sf(0)): the limit of a vanishing
spring force or a rigid link. A zero source that is not neutral for the
junction it meets (Se(0) at a 0-junction, Sf(0) at a 1-junction) zeroes that
junction's common variable, so every other bond of the junction is fed the
same zero source and the junction is dropped (the cut propagates).

Tidying (only junctions that lost bonds)
-----------------------------------------
- no bond left: dropped.
- one bond left: a 1-junction with one bond imposes zero effort on it (its
  effort sum has one term), a 0-junction zero flow; it is dropped and its
  neighbour fed that zero source.
- two bonds, one in and one out: the junction is the identity; it is merged
  into one bond ``A -> B`` (named after a one-port at either end if there is
  one, else after the earlier of the two bonds).
- a junction a displacement or a probe refers to is never dropped or merged:
  it keeps a neutral zero source (named ``<junction>_zero``) instead.

One-port elements left without bonds are dropped; a displacement or probe of
a dropped element is dropped too, unless a remaining expression still uses it
(then :class:`ReductionError`).

The graph is rebuilt through the public builder API only (``param``,
``input``, ``add``, ``displacement``, ``flow_of``/``effort_of``, ``bond``)
from :meth:`BondGraph.freeze`; the original graph is not modified. Submodel
ports are not carried over (the bonds already name the elements).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import sympy as sp

from bondgraph import BondGraph, Se, Sf
from bondgraph.elements import JUNCTION_KINDS, ONE_PORT_KINDS, TWO_PORT_KINDS

from .errors import ReductionError

__all__ = ["reduce_graph", "plan_reduction", "copy_graph", "ReductionPlan"]

_NEUTRAL = {"1": "Se", "0": "Sf"}
_DUAL = {"Se": "Sf", "Sf": "Se"}


@dataclass(frozen=True)
class ReductionPlan:
    """What :func:`reduce_graph` did.

    Attributes
    ----------
    removed : tuple of str
        The bonds asked to be removed.
    cut : tuple of str
        Every bond deleted (the asked ones and those the cut propagated to).
    dropped : tuple of str
        Elements dropped.
    sources : tuple of (str, str, str)
        Zero sources inserted: (element name, ``"Se"`` or ``"Sf"``, junction it feeds).
    merged : tuple of (str, str, str, str)
        Junctions merged away: (junction, bond in, bond out, new bond).
    notes : tuple of str
        One line per decision, in order.
    """

    removed: tuple
    cut: tuple
    dropped: tuple
    sources: tuple
    merged: tuple
    notes: tuple

    def __repr__(self) -> str:
        return (f"ReductionPlan(removed={list(self.removed)}, cut={list(self.cut)}, "
                f"dropped={list(self.dropped)}, sources={[s[0] for s in self.sources]}, "
                f"merged={[m[0] for m in self.merged]})")


def _expr_symbols(el) -> set:
    out = set()
    for v in el.expressions().values():
        if isinstance(v, sp.Basic):
            out |= v.free_symbols
    return out


class _Work:
    def __init__(self, fg):
        self.fg = fg
        self.el = {e.name: e for e in fg.elements}
        self.order = [e.name for e in fg.elements]
        # bond name -> [tail, head], in declaration order
        self.bonds = {n: [fg.elements[t].name, fg.elements[h].name]
                      for n, (t, h) in zip(fg.bond_names, fg.bonds, strict=True)}
        self.bond_order = list(fg.bond_names)
        self.alive = set(self.order)
        self.pinned = {fg.elements[i].name for _, i, _ in fg.displacements}
        self.pinned |= {fg.elements[i].name for _, _, i in fg.probes}
        self.cut, self.dropped, self.sources, self.merged, self.notes = [], [], [], [], []
        self.touched: list[str] = []
        self.new_elements: dict[str, object] = {}   # name -> element inserted
        self.inserted_after: dict[str, str] = {}

    def kind(self, name):
        return self.el[name].kind

    def incident(self, name):
        return [b for b in self.bond_order if b in self.bonds and name in self.bonds[b]]

    def other(self, b, name):
        t, h = self.bonds[b]
        return h if t == name else t

    def delete_bond(self, b):
        if b in self.bonds:
            del self.bonds[b]
            self.cut.append(b)

    def drop(self, name, why):
        if name in self.alive:
            self.alive.discard(name)
            self.dropped.append(name)
            self.notes.append(f"drop {self.el[name].label}: {why}")
            for b in self.incident(name):
                self.delete_bond(b)

    def unique(self, base):
        name, k = base, 1
        while name in self.el or name in self.new_elements:
            k += 1
            name = f"{base}{k}"
        return name

    def add_source(self, junction, kind, why):
        name = self.unique(f"{junction}_zero")
        el = Se(name, 0) if kind == "Se" else Sf(name, 0)
        self.new_elements[name] = el
        self.inserted_after[name] = junction
        b = name
        self.bonds[b] = [name, junction]
        self.bond_order.append(b)
        self.sources.append((name, kind, junction))
        self.notes.append(f"insert {kind}(0) {name!r} on {self.el[junction].label}: {why}")

    def entry_kind(self, start, via):
        """The zero source to feed into two-port `start` (reached over deleted bond `via`)
        so that it arrives neutral at the first junction behind the chain."""
        flips, cur, came = 0, start, via
        seen = set()
        while cur in self.alive and self.kind(cur) in TWO_PORT_KINDS and cur not in seen:
            seen.add(cur)
            if self.kind(cur) in ("GY", "MGY"):
                flips += 1
            nxt = [b for b in self.incident(cur) if b != came]
            if not nxt:
                return "Se"
            came = nxt[0]
            cur = self.other(came, cur)
        if cur in self.alive and self.kind(cur) in JUNCTION_KINDS:
            want = _NEUTRAL[self.kind(cur)]
            return want if flips % 2 == 0 else _DUAL[want]
        return "Se"

    def feed(self, name, kind, via):
        """Element `name` is fed a zero source of `kind` on its (already deleted) bond `via`."""
        if name not in self.alive:
            return
        k = self.kind(name)
        if k in ONE_PORT_KINDS:
            clash = " (two sources of the same kind meet: dropped)" if k == kind else ""
            self.drop(name, f"fed {kind}(0) through bond {via!r}{clash}")
        elif k in TWO_PORT_KINDS:
            rest = [(b, self.other(b, name)) for b in self.incident(name)]
            passed = _DUAL[kind] if k in ("GY", "MGY") else kind
            self.drop(name, f"fed {kind}(0) through bond {via!r}; passes {passed}(0) on")
            for b, far in rest:
                self.feed(far, passed, b)
        elif k in JUNCTION_KINDS:
            if _NEUTRAL[k] == kind:
                self.notes.append(f"{self.el[name].label}: bond {via!r} dropped from its sum "
                                  f"({kind}(0) is neutral there)")
                self.touched.append(name)
            elif name in self.pinned:
                self.add_source(name, kind, f"fed {kind}(0) through bond {via!r}; kept "
                                            "(a displacement or probe refers to it)")
            else:
                rest = [(b, self.other(b, name)) for b in self.incident(name)]
                var = "effort" if kind == "Se" else "flow"
                self.drop(name, f"fed {kind}(0) through bond {via!r}: its common {var} is zero, "
                                f"so every other bond is fed {kind}(0)")
                for b, far in rest:
                    self.feed(far, kind, b)

    def remove(self, b, mode):
        t, h = self.bonds[b]
        self.delete_bond(b)
        for end in (t, h):
            if mode == "effort":
                kind = "Se"
            elif mode == "flow":
                kind = "Sf"
            elif self.kind(end) in JUNCTION_KINDS:
                kind = _NEUTRAL[self.kind(end)]
            elif self.kind(end) in TWO_PORT_KINDS:
                kind = self.entry_kind(end, b)
            else:
                self.drop(end, f"its only bond {b!r} was removed")
                continue
            self.feed(end, kind, b)

    def tidy(self):
        changed = True
        while changed:
            changed = False
            for j in list(dict.fromkeys(self.touched)):
                if j not in self.alive:
                    continue
                inc = self.incident(j)
                if j in self.pinned:
                    if len(inc) == 1:
                        self.add_source(j, _NEUTRAL[self.kind(j)],
                                        "left with one bond; kept (a displacement or probe "
                                        "refers to it)")
                        changed = True
                    elif len(inc) == 0:
                        self.drop(j, "no bonds left")
                    continue
                if len(inc) == 0:
                    self.drop(j, "no bonds left")
                    changed = True
                elif len(inc) == 1:
                    b = inc[0]
                    far = self.other(b, j)
                    kind = _NEUTRAL[self.kind(j)]
                    self.drop(j, f"left with one bond {b!r}: imposes zero "
                                 f"{'effort' if kind == 'Se' else 'flow'} on it")
                    self.feed(far, kind, b)
                    changed = True
                elif len(inc) == 2:
                    a, c = inc
                    if self.bonds[a][1] == j and self.bonds[c][0] == j:
                        b_in, b_out = a, c
                    elif self.bonds[c][1] == j and self.bonds[a][0] == j:
                        b_in, b_out = c, a
                    else:
                        continue
                    A, B = self.bonds[b_in][0], self.bonds[b_out][1]
                    if A == B:
                        continue
                    names = [n for n, end in ((b_out, B), (b_in, A))
                             if end in self.el and self.kind(end) in ONE_PORT_KINDS and n == end]
                    if names:
                        new = names[0]
                    else:
                        new = min((b_in, b_out), key=self.bond_order.index)
                    del self.bonds[b_in]
                    del self.bonds[b_out]
                    self.alive.discard(j)
                    self.dropped.append(j)
                    # the merged bond keeps the name (and the place) of one of the two
                    self.bonds[new] = [A, B]
                    self.merged.append((j, b_in, b_out, new))
                    gone = b_out if new == b_in else b_in
                    self.cut.append(gone)
                    self.notes.append(f"merge {self.el[j].label} (bonds {b_in!r} in, {b_out!r} "
                                      f"out) into bond {new!r}: {A!r} -> {B!r}")
                    changed = True


def _run(graph: BondGraph, remove, zero, simplify):
    if not isinstance(graph, BondGraph):
        raise ReductionError(f"expected a BondGraph (the builder), got {type(graph).__name__}")
    fg = graph.freeze()
    w = _Work(fg)
    remove = (remove,) if isinstance(remove, str) else tuple(remove)
    names = set(fg.bond_names)
    missing = [b for b in remove if b not in names]
    if missing:
        hints = []
        for m in missing:
            close = difflib.get_close_matches(m, list(names), n=3)
            hints.append(f"{m!r}" + (f" (did you mean {', '.join(repr(c) for c in close)}?)"
                                     if close else ""))
        raise ReductionError(f"graph {graph.name!r}: no bond {', '.join(hints)} to remove; its "
                             f"bonds are {list(fg.bond_names)}")
    if zero is None or isinstance(zero, str):
        modes = {b: zero for b in remove}
    elif isinstance(zero, dict):
        bad = [b for b in zero if b not in remove]
        if bad:
            raise ReductionError(f"`zero` names bonds {bad} that are not being removed")
        modes = {b: zero.get(b) for b in remove}
    else:
        raise ReductionError("`zero` must be None, 'effort', 'flow' or a dict {bond: mode}")
    for b, m in modes.items():
        if m not in (None, "effort", "flow"):
            raise ReductionError(f"`zero` for bond {b!r} is {m!r}; use None, 'effort' or 'flow'")
    for b in remove:
        if b in w.bonds:
            w.notes.append(f"remove bond {b!r} ({w.bonds[b][0]!r} -> {w.bonds[b][1]!r}), "
                           f"zero={modes[b] or 'neutral'}")
            w.remove(b, modes[b])
    if simplify:
        w.tidy()
    # one-ports left without bonds
    for n in w.order:
        if n in w.alive and w.kind(n) in ONE_PORT_KINDS and not w.incident(n):
            w.drop(n, "no bond left")
    plan = ReductionPlan(removed=remove, cut=tuple(dict.fromkeys(w.cut)),
                         dropped=tuple(w.dropped), sources=tuple(w.sources),
                         merged=tuple(w.merged), notes=tuple(w.notes))
    return fg, w, plan


def _build(fg, w, name):
    g = BondGraph(name, doc=f"reduced from {fg.name!r}")
    for p in fg.params:
        g.param(p.name, p.default, doc=p.doc, unit=p.unit)
    for s in fg.inputs:
        g.input(s.name)
    elements = []
    for n in w.order:
        if n in w.alive:
            elements.append(w.el[n])
        for s, after in w.inserted_after.items():
            if after == n:
                elements.append(w.new_elements[s])
    used = set()
    for el in elements:
        used |= _expr_symbols(el)
    if elements:
        g.add(*elements)
    for sym, i, dname in fg.displacements:
        el = fg.elements[i].name
        if el in w.alive:
            g.displacement(dname, of=el)
        elif sym in used:
            raise ReductionError(
                f"displacement {dname!r} integrates the flow of {fg.elements[i].label}, which "
                f"the reduction drops, but a remaining element still uses {sym}; keep a bond of "
                f"{el!r} or remove the elements that use it")
    for sym, var, i in fg.probes:
        el = fg.elements[i].name
        if el in w.alive:
            made = g.flow_of(el) if var == "f" else g.effort_of(el)
            if made != sym:  # pragma: no cover - names are derived the same way
                raise ReductionError(f"probe {sym} could not be rebuilt (got {made})")
        elif sym in used:
            raise ReductionError(
                f"{'flow' if var == 'f' else 'effort'}_of({el!r}) is used by a remaining element, "
                f"but the reduction drops {fg.elements[i].label}; keep it or remove its users")
    for b in w.bond_order:
        if b in w.bonds:
            t, h = w.bonds[b]
            g.bond(t, h, name=b)
    return g


def plan_reduction(graph: BondGraph, remove, *, zero=None, simplify: bool = True) -> ReductionPlan:
    """What :func:`reduce_graph` would cut, drop, insert and merge (the graph is not built)."""
    return _run(graph, remove, zero, simplify)[2]


def reduce_graph(graph: BondGraph, remove, *, zero=None, name: str | None = None,
                 simplify: bool = True, return_plan: bool = False):
    """A new bond graph with the bonds `remove` cut (see the module docstring for the rule).

    Parameters
    ----------
    graph : bondgraph.BondGraph
        The builder; it is frozen (validated) and left unchanged.
    remove : str or sequence of str
        Names of the bonds to remove (``system.bonds[i]["name"]``; a bond to a
        one-port is named after it).
    zero : None, "effort", "flow", or dict of bond -> mode
        None: the neutral zero source at each end; "effort"/"flow": that zero
        source at both ends.
    name : str, optional
        Name of the new graph (default ``<graph.name>-reduced``).
    simplify : bool
        Drop and merge junctions left with two bonds or fewer.
    return_plan : bool
        Also return the :class:`ReductionPlan`.

    Returns
    -------
    BondGraph, or (BondGraph, ReductionPlan)

    Raises
    ------
    ReductionError
        On unknown bonds or modes, or when a displacement or probe still in use
        would lose its element.

    Examples
    --------
    >>> from bondgraph.examples import msd
    >>> g2 = reduce_graph(msd(), ["damper"])
    >>> sorted(g2.elements)
    ['force', 'mass', 'spring', 'v']
    """
    fg, w, plan = _run(graph, remove, zero, simplify)
    g = _build(fg, w, name or f"{graph.name}-reduced")
    return (g, plan) if return_plan else g


def copy_graph(graph: BondGraph, name: str | None = None) -> BondGraph:
    """A copy of `graph` rebuilt through the public builder API (what a ``copy()`` would do)."""
    fg, w, _ = _run(graph, (), None, False)
    return _build(fg, w, name or graph.name)
