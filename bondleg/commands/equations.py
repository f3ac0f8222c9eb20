"""``bondleg equations --model MODEL [--format text|latex|json]``: the derived equations.

The text and LaTeX forms show a simplified display form of each entry (trigonometric
identities such as ``sin^2 + cos^2 = 1`` applied, for models small enough); the JSON form
and the compiled code keep the exact form the derivation produced.
"""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser(
        "equations",
        help="print the causal equations M(x, p) xdot = F(x, u, p, t) of a model",
        description="Derive and print M(x, p) xdot = F(x, u, p, t) and every bond's effort, flow and power.",
    )
    from ._common import add_model_argument

    add_model_argument(p)
    p.add_argument("--format", choices=("text", "latex", "json"), default="text")
    p.add_argument("--no-outputs", action="store_true", help="text/latex: leave out the bond outputs")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondleg.runtime import load_model

    system = load_model(args.model).system()
    if args.format == "json":
        print(json.dumps(system.to_json_dict(), indent=2))
        return 0
    print(format_system(system, latex=args.format == "latex", outputs=not args.no_outputs))
    return 0


def format_system(system, latex: bool = False, outputs: bool = True) -> str:
    """The text or LaTeX form of a derived system.

    Small models show each entry simplified for reading. Large ones (over 20,000 tree
    nodes in all, a closed chain's solved loop) show the subexpressions their entries share
    once, under names (``cse0 = ...``), and the entries in those names, as derived:
    written out as trees they would run to megabytes and take minutes to simplify.
    """
    import sympy as sp

    from bondgraph._symbolic import Memo, memo_xreplace, name_shared, tree_size

    lines = []
    n = system.n_states
    exprs = list(system.M) + list(system.F) + (list(system.outputs.values()) if outputs else [])
    size = Memo()
    large = sum(tree_size(e, size) for e in exprs) > 20_000
    c = "% " if latex else ""
    lines.append(f"% model {system.name}" if latex else f"model {system.name}")
    lines.append(c + f"states x = [{', '.join(system.state_names)}]")
    lines.append(c + f"params p = {dict(system.param_defaults)}")
    if system.inputs:
        lines.append(c + f"inputs u = [{', '.join(system.input_names)}]")
    if system.dependent:
        lines.append(c + f"dependent (derivative causality): {', '.join(system.dependent)}")
    if large:
        mapping, xcache = {}, Memo()
        lines.append(c + "shared subexpressions (each uses only those before it):")
        for e, text in name_shared(exprs, system.names_in_use()):
            body = e.func(*[memo_xreplace(a, mapping, xcache) for a in e.args])
            name = sp.Symbol(text, real=True)
            lines.append(f"{name} = {sp.latex(body)}" if latex else f"  {name} = {sp.sstr(body)}")
            mapping[e] = name

        def show(e):
            return memo_xreplace(e, mapping, xcache)
    else:
        show = _display_form(system)

    def pr(e):
        return sp.latex(show(e)) if latex else sp.sstr(show(e))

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
            lines.append(f"  {k} = {pr(v)}" if not latex else f"{k} = {pr(v)}")
    return "\n".join(lines)


#: entries larger than this (tree nodes) are shown as derived: simplifying them takes too long
_SIMPLIFY_LIMIT = 400


def _display_form(system):
    """A function giving the display form of an entry: simplified when it is small."""
    import sympy as sp

    from bondgraph._symbolic import Memo, tree_size

    cache = Memo()
    memo = {}

    def show(e):
        e = sp.sympify(e, strict=True)
        if e in memo:
            return memo[e]
        r = e
        if tree_size(e, cache) <= _SIMPLIFY_LIMIT:
            try:
                r = sp.simplify(sp.trigsimp(e))
            except (TypeError, ValueError, RecursionError):
                r = e
        memo[e] = r
        return r

    return show
