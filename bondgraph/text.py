"""The text and LaTeX forms of a derived system (``bondleg equations``).

:func:`format_system` writes ``M(x, p) xdot = F(x, u, p, t)`` and the outputs for a
reader. Small entries are shown simplified for reading (trigonometric identities such
as ``sin^2 + cos^2 = 1`` applied); simplification is bounded so that the text of any
model is written in about a second:

- only the entries of ``M`` and ``F`` up to :data:`SIMPLIFY_NODES` tree nodes, and
  outputs up to :data:`SIMPLIFY_OUTPUT_NODES`, are simplified (``sympy.trigsimp``;
  ``sympy.simplify`` on top for entries up to :data:`FULL_SIMPLIFY_NODES`);
- after :data:`SIMPLIFY_SECONDS` of CPU time spent simplifying, the remaining
  entries are shown as derived (the text says so).

Large systems (over :data:`LARGE_NODES` tree nodes in all, e.g. a closed chain's
solved loop) show the subexpressions their entries share once, under names
(``cse0 = ...``), and the entries in those names: written out as trees they run
to megabytes. The JSON form (:meth:`DerivedSystem.to_json_dict`) and the compiled
code keep the exact form the derivation produced.
"""

from __future__ import annotations

import time

import sympy as sp

from ._symbolic import Memo, memo_xreplace, name_shared, tree_size

__all__ = ["format_system", "SIMPLIFY_NODES", "SIMPLIFY_OUTPUT_NODES", "FULL_SIMPLIFY_NODES",
           "SIMPLIFY_SECONDS", "LARGE_NODES"]

#: Entries of M and F up to this many tree nodes are simplified for display.
SIMPLIFY_NODES = 120
#: Outputs up to this many tree nodes are simplified for display.
SIMPLIFY_OUTPUT_NODES = 24
#: Entries up to this many nodes get ``sympy.simplify`` after ``trigsimp``.
FULL_SIMPLIFY_NODES = 30
#: CPU seconds of display simplification, after which entries are shown as derived.
SIMPLIFY_SECONDS = 1.0
#: Systems larger than this (tree nodes of all entries) name their shared subexpressions.
LARGE_NODES = 20_000


def format_system(system, latex: bool = False, outputs: bool = True) -> str:
    """The text (or LaTeX) form of a derived system.

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    latex : bool
        LaTeX instead of plain text.
    outputs : bool
        Also list the outputs (every bond's effort, flow and power).

    Returns
    -------
    str
    """
    lines = []
    n = system.n_states
    eqs = list(system.M) + list(system.F)
    outs = list(system.outputs.values()) if outputs else []
    size = Memo()
    large = sum(tree_size(e, size) for e in eqs + outs) > LARGE_NODES
    c = "% " if latex else ""
    lines.append(f"% model {system.name}" if latex else f"model {system.name}")
    lines.append(c + f"states x = [{', '.join(system.state_names)}]")
    lines.append(c + f"params p = {dict(system.param_defaults)}")
    if system.inputs:
        lines.append(c + f"inputs u = [{', '.join(system.input_names)}]")
    if system.dependent:
        lines.append(c + f"dependent (derivative causality): {', '.join(system.dependent)}")
    display = None
    if large:
        mapping, xcache = {}, Memo()
        lines.append(c + "shared subexpressions (each uses only those before it):")
        for e, text in name_shared(eqs + outs, system.names_in_use()):
            body = e.func(*[memo_xreplace(a, mapping, xcache) for a in e.args])
            name = sp.Symbol(text, real=True)
            lines.append(f"{name} = {sp.latex(body)}" if latex else f"  {name} = {sp.sstr(body)}")
            mapping[e] = name

        def show(e):
            return memo_xreplace(e, mapping, xcache)
    else:
        display = _Display(size)
        show = display

    def pr(e, limit=SIMPLIFY_NODES):
        shown = display(e, limit) if display is not None else show(e)
        return sp.latex(shown) if latex else sp.sstr(shown)

    if latex:
        lines.append(r"M = " + sp.latex(sp.Matrix(system.M).applyfunc(show)))
        lines.append(r"F = " + sp.latex(sp.Matrix(system.F).applyfunc(show)))
    else:
        lines.append("M(x, p) xdot = F(x, u, p, t):")
        for i in range(n):
            lhs = " + ".join(
                f"({pr(system.M[i, j])})*{system.rates[j]}" for j in range(n) if system.M[i, j] != 0
            ) or "0"
            lines.append(f"  {lhs} = {pr(system.F[i])}")
    if outputs:
        lines.append(c + "bond outputs:")
        for k, v in system.outputs.items():
            text = pr(v, SIMPLIFY_OUTPUT_NODES)
            lines.append(f"  {k} = {text}" if not latex else f"{k} = {text}")
    if display is not None and display.stopped:
        lines.append(c + f"(display simplification stopped after {SIMPLIFY_SECONDS:g} s of CPU "
                         "time: later entries are shown as derived)")
    return "\n".join(lines)


class _Display:
    """The display form of entries: simplified while small and while time remains."""

    def __init__(self, size: Memo):
        self.size = size
        self.memo: dict = {}
        self.spent = 0.0
        self.stopped = False

    def __call__(self, e, limit: int = SIMPLIFY_NODES):
        e = sp.sympify(e, strict=True)
        got = self.memo.get(e)
        if got is not None:
            return got
        r = e
        n = tree_size(e, self.size)
        if 1 < n <= limit:
            if self.spent >= SIMPLIFY_SECONDS:
                self.stopped = True
            else:
                t0 = time.process_time()
                try:
                    r = sp.trigsimp(e)
                    if n <= FULL_SIMPLIFY_NODES:
                        r = sp.simplify(r)
                except (TypeError, ValueError, RecursionError):
                    r = e
                self.spent += time.process_time() - t0
        self.memo[e] = r
        return r
