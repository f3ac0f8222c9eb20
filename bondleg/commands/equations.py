"""``bondleg equations --model MODEL [--format text|latex|json]``: the derived equations.

The text and LaTeX forms (:func:`bondgraph.text.format_system`) show a simplified display
form of the small entries (trigonometric identities such as ``sin^2 + cos^2 = 1`` applied,
within a bounded time); the JSON form and the compiled code keep the exact form the
derivation produced.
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
    from bondgraph.text import format_system  # imports sympy: only for this command
    from bondleg.runtime import load_model

    system = load_model(args.model).system()
    if args.format == "json":
        print(json.dumps(system.to_json_dict(), indent=2))
        return 0
    print(format_system(system, latex=args.format == "latex", outputs=not args.no_outputs))
    return 0
