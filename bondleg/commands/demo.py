"""``bondleg demo``: the main job on the built-in defaults (``make demo``)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the full study on the defaults into results/")
    p.add_argument("--out", default="results")
    p.add_argument("--quiet", action="store_true", help="no progress bars or status lines")
    p.set_defaults(func=run)


def run(args) -> int:
    import argparse

    from bondleg.commands import study

    ns = argparse.Namespace(cases="1,2,3", phases="swing,stance", focus=None, out=args.out,
                            workers=None, r=1.5, stages=3, signed=False, analyse="all",
                            no_reduced=False, no_sensitivity=False, quiet=args.quiet)
    rc = study.run(ns)
    print(f"open {args.out}/claims.md and {args.out}/table4.md to read the results")
    return rc
