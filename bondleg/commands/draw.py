"""``bondleg draw --model NAME --out graph.png|graph.svg``: draw a model's bond graph.

Elements as ``kind:name`` labels, bonds with power half-arrows and causal
strokes (``--no-causality`` leaves the strokes out), submodels laid out per
namespace. ``--grey BOND`` draws a bond grey (as the reduction does for reduced
bonds). See :mod:`bondleg.draw`.
"""

from __future__ import annotations

from ._common import flag_float


def register(sub) -> None:
    LAYOUTS = ("kamada", "spring", "dot-like")  # bondleg.draw.LAYOUTS (not imported: heavy)

    p = sub.add_parser(
        "draw",
        help="draw a model's bond graph (PNG or SVG)",
        description="Draw the bond graph of a model (a built-in model, a model file or a Python "
        "builder): elements labelled kind:name, bonds "
        "with power half-arrows at the head and causal strokes at the end that receives effort.",
    )
    from ._common import add_model_argument

    add_model_argument(p)
    p.add_argument("--out", required=True, help="output file, .png or .svg")
    p.add_argument("--no-causality", action="store_true", help="leave out the causal strokes")
    p.add_argument("--layout", choices=LAYOUTS, default="kamada", help="layout (default kamada)")
    p.add_argument("--grey", action="append", default=[], metavar="BOND",
                   help="draw this bond (name or index) grey; repeatable")
    p.add_argument("--highlight", action="append", default=[], metavar="NAME",
                   help="frame this element (or colour this bond) red; repeatable")
    p.add_argument("--dpi", type=flag_float, default=None, help="PNG resolution (default about 150)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from bondgraph.errors import ModelError
    from bondleg.draw import FORMATS, draw_bond_graph, save_figure
    from bondleg.runtime import load_model

    from ._common import output_path

    ext = Path(args.out).suffix.lower()
    if ext not in FORMATS:
        raise ModelError(
            f"`--out {args.out}`: unknown file extension {ext or '(none)'!r}; use "
            f"{' or '.join(FORMATS)}")
    output_path(args.out, "--out")
    if args.dpi is not None and not (args.dpi > 0 and args.dpi < 5000):
        raise ModelError(f"`--dpi {args.dpi}`: must be a positive number below 5000")
    grey = [int(g) if g.isdigit() else g for g in args.grey]
    try:
        fig = draw_bond_graph(load_model(args.model).graph(), causality=not args.no_causality,
                              grey=grey or None, highlight=args.highlight or None,
                              layout=args.layout)
    except ModelError as err:
        msg = str(err)
        for flag in ("grey", "highlight", "layout"):
            if msg.startswith(f"`{flag}`"):
                raise ModelError(f"`--{flag}`" + msg[len(flag) + 2:]) from err
        raise
    path = save_figure(fig, args.out, dpi=args.dpi, arg="--out")
    c = fig.bondleg_counts
    print(f"wrote {path} ({c['elements']} elements, {c['bonds']} bonds, "
          f"{c['causal_strokes']} causal strokes, {c['grey_bonds']} grey)")
    return 0
