"""The text and LaTeX forms of a derived system (``bondleg equations``).

:func:`format_system` writes ``M(x, p) xdot = F(x, u, p, t)`` and the outputs for a
reader. Small entries are shown simplified for reading; the simplification is a fixed
sequence of cheap rewrites (:func:`readable`: expand, fold ``sin^2 + cos^2 = 1``,
collect ``sin a cos b - cos a sin b`` into ``sin(a - b)`` and the like, pull common
factors out, keep the smallest form), milliseconds per entry where ``sympy.trigsimp``
took a tenth of a second, and it is bounded so that the text of any model is written
well within a second:

- only the entries of ``M`` and ``F`` up to :data:`SIMPLIFY_NODES` tree nodes, and
  outputs up to :data:`SIMPLIFY_OUTPUT_NODES`, are simplified, and an expansion that
  grows past :data:`EXPAND_NODES` is dropped (the entry is shown as derived);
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

__all__ = ["format_system", "readable", "SIMPLIFY_NODES", "SIMPLIFY_OUTPUT_NODES",
           "EXPAND_NODES", "SIMPLIFY_SECONDS", "LARGE_NODES"]

#: Entries of M and F up to this many tree nodes are simplified for display.
SIMPLIFY_NODES = 120
#: Outputs up to this many tree nodes are simplified for display.
SIMPLIFY_OUTPUT_NODES = 40
#: An entry whose expanded form has more tree nodes than this is shown as derived.
EXPAND_NODES = 600
#: CPU seconds of display simplification, after which entries are shown as derived.
SIMPLIFY_SECONDS = 0.4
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
        # each shared subexpression printed once, with the ones inside it printed as their
        # names (by the printer: rebuilding the expressions in the names cost as much again)
        # (the text; sympy's LaTeX printer looks at whole products, so the LaTeX form
        # prints each subexpression rebuilt in the names of those inside it)
        shared = name_shared(eqs + outs, system.names_in_use())
        lines.append(c + "shared subexpressions (each uses only those before it):")
        if latex:
            mapping, xcache = {}, Memo()
            for e, text in shared:
                body = e.func(*[memo_xreplace(a, mapping, xcache) for a in e.args])
                mapping[e] = sp.Symbol(text, real=True)
                lines.append(f"{_latex(mapping[e])} = {_latex(body)}")

            def show(e):
                return memo_xreplace(e, mapping, xcache)
        else:
            names: dict = {}
            printer = _named_printer(names)
            for e, text in shared:
                body = printer.body(e)
                names[e] = text
                lines.append(f"  {text} = {body}")

        def pr(e, limit=SIMPLIFY_NODES):
            return _latex(show(e)) if latex else printer.doprint(e)
    else:
        display = _Display(size)

        def pr(e, limit=SIMPLIFY_NODES):
            shown = display(e, limit)
            return _latex(shown) if latex else _str(shown)

    if latex:
        show = show if large else display
        lines.append(r"M = " + _latex(sp.Matrix(system.M).applyfunc(show)))
        lines.append(r"F = " + _latex(sp.Matrix(system.F).applyfunc(show)))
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


def _named_printer(names: dict):
    """sympy's text printer, in stored term order, that writes each expression found in
    `names` (expression -> name) as its name, an atom; ``body(e)`` prints `e` itself in
    full and its parts by name."""
    from sympy.printing.str import StrPrinter

    class Named(StrPrinter):
        root = None

        def _name(self, expr):
            if expr is self.root or not isinstance(expr, sp.Basic):
                return None
            return names.get(expr)

        def _print(self, expr, **kwargs):
            hit = self._name(expr)
            return hit if hit is not None else super()._print(expr, **kwargs)

        def parenthesize(self, item, level, strict=False):
            hit = self._name(item)
            return hit if hit is not None else super().parenthesize(item, level, strict)

        def body(self, e):
            self.root = e
            try:
                return self.doprint(e)
            finally:
                self.root = None

    return Named({"order": "none"})


def _str(e) -> str:
    """sympy's text form with the terms in their stored order (sorting them for print
    took half the time of writing the text of a large model)."""
    return sp.sstr(e, order="none")


def _latex(e) -> str:
    return sp.latex(e, order="none")


def readable(e, size: Memo | None = None):
    """A shorter form of a small expression for display, equal to it as a function.

    Expands `e` and folds, in one pass over the terms (:func:`_fold`, twice):
    ``r sin(a)^2 + r cos(a)^2 = r``; ``r (sin a cos b + cos a sin b) = r sin(a + b)``
    and the three other angle sums and differences; then pulls common factors out
    (``sympy.factor_terms``). Returns this or `e`, whichever has fewer tree nodes (the
    folded form on a tie), or `e` when the expansion has more than :data:`EXPAND_NODES`.
    Each step is an identity, so the result equals `e` for every value of its symbols.
    """
    size = Memo() if size is None else size
    x = sp.expand(e)
    if tree_size(x, size) > EXPAND_NODES:
        return e
    if x.is_Add and x.has(sp.sin, sp.cos):
        for _ in range(2):
            y = _fold(x)
            done = y == x
            x = y
            if done or not x.is_Add:
                break
    f = sp.factor_terms(x)
    return f if tree_size(f, size) <= tree_size(e, size) else e


def _trig(f):
    """``(kind, argument, power)`` of a factor ``sin(a)``, ``cos(a)`` or their squares."""
    p = 1
    if f.is_Pow and f.exp == 2:
        f, p = f.base, 2
    if isinstance(f, sp.sin):
        return "s", f.args[0], p
    if isinstance(f, sp.cos):
        return "c", f.args[0], p
    return None


def _fold(x):
    """One pass of the two trigonometric folds of :func:`readable` over the terms of an
    expanded sum `x` (linear in its terms: they are grouped by the rest of each product)."""
    keep, squares, pairs = [], {}, {}
    for t in x.args:
        c, r = t.as_coeff_Mul()
        fac = sp.Mul.make_args(r)
        trig = [(i, k) for i, k in enumerate(map(_trig, fac)) if k is not None]
        if len(trig) == 1 and trig[0][1][2] == 2:  # c rest sin(a)^2 or c rest cos(a)^2
            i, (kind, a, _) = trig[0]
            rest = sp.Mul(*fac[:i], *fac[i + 1:])
            squares.setdefault((rest, a), {}).setdefault(kind, []).append((c, t))
            continue
        if len(trig) == 2 and trig[0][1][2] == 1 and trig[1][1][2] == 1:
            (i, (k1, a1, _)), (j, (k2, a2, _)) = trig
            if a1 != a2:
                if a2.compare(a1) < 0:  # (a, b) in sympy's canonical order
                    k1, a1, k2, a2 = k2, a2, k1, a1
                rest = sp.Mul(*[f for m, f in enumerate(fac) if m not in (i, j)])
                pairs.setdefault((rest, a1, a2), {}).setdefault(k1 + k2, []).append((c, t))
                continue
        keep.append(t)
    for (rest, _a), kinds in squares.items():
        s, co = kinds.get("s", []), kinds.get("c", [])
        if len(s) == 1 and len(co) == 1 and s[0][0] == co[0][0]:
            keep.append(s[0][0] * rest)  # c r (sin^2 + cos^2)
        else:
            keep.extend(t for _, t in s + co)
    for (rest, a, b), kinds in pairs.items():
        one = {k: v[0][0] for k, v in kinds.items() if len(v) == 1}
        used = set()
        sc, cs, cc, ss = (one.get(k) for k in ("sc", "cs", "cc", "ss"))
        if sc is not None and cs is not None and sc in (cs, -cs):
            keep.append(sc * rest * (sp.sin(a + b) if sc == cs else sp.sin(a - b)))
            used |= {"sc", "cs"}
        if cc is not None and ss is not None and cc in (ss, -ss):
            keep.append(cc * rest * (sp.cos(a - b) if cc == ss else sp.cos(a + b)))
            used |= {"cc", "ss"}
        keep.extend(t for k, v in kinds.items() if k not in used for _, t in v)
    return sp.Add(*keep)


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
                    r = readable(e, self.size)
                except (TypeError, ValueError, RecursionError):
                    r = e
                self.spent += time.process_time() - t0
        self.memo[e] = r
        return r
