"""``bondleg equations --model NAME [--format text|latex|json]``: the derived equations."""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser(
        "equations",
        help="print the causal equations M(x, p) xdot = F(x, u, p, t) of a model",
        description="Derive and print M(x, p) xdot = F(x, u, p, t) and every bond's effort, flow and power.",
    )
    p.add_argument("--model", required=True, help="a built-in model (see `bondleg models`)")
    p.add_argument("--format", choices=("text", "latex", "json"), default="text")
    p.add_argument("--no-outputs", action="store_true", help="text/latex: leave out the bond outputs")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondleg.models import get_model

    system = get_model(args.model)
    if args.format == "json":
        print(json.dumps(system.to_json_dict(), indent=2))
        return 0
    print(format_system(system, latex=args.format == "latex", outputs=not args.no_outputs))
    return 0


def format_system(system, latex: bool = False, outputs: bool = True) -> str:
    import sympy as sp

    lines = []
    n = system.n_states
    pr = sp.latex if latex else sp.sstr
    lines.append(f"% model {system.name}" if latex else f"model {system.name}")
    lines.append(("% " if latex else "") + f"states x = [{', '.join(system.state_names)}]")
    lines.append(("% " if latex else "") + f"params p = {dict(system.param_defaults)}")
    if system.inputs:
        lines.append(("% " if latex else "") + f"inputs u = [{', '.join(system.input_names)}]")
    if system.dependent:
        lines.append(("% " if latex else "") + f"dependent (derivative causality): {', '.join(system.dependent)}")
    if latex:
        lines.append(r"M = " + sp.latex(sp.Matrix(system.M)))
        lines.append(r"F = " + sp.latex(sp.Matrix(system.F)))
    else:
        lines.append("M(x, p) xdot = F(x, u, p, t):")
        for i in range(n):
            lhs = " + ".join(
                f"({sp.sstr(system.M[i, j])})*{system.rates[j]}" for j in range(n) if system.M[i, j] != 0
            ) or "0"
            lines.append(f"  {lhs} = {sp.sstr(system.F[i])}")
    if outputs:
        lines.append(("% " if latex else "") + "bond outputs:")
        for k, v in system.outputs.items():
            lines.append(f"  {k} = {pr(v)}" if not latex else f"{k} = {sp.latex(v)}")
    return "\n".join(lines)
