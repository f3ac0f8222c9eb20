"""``bondleg demo``: the main job on the built-in defaults (``make demo``).

It runs ``bondleg study --out OUT --html`` through the study command's own parser, so every
flag the study gains has its default here too.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the full study on the defaults into results/ "
                       "(bondleg study --html)")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--quiet", action="store_true", help="no progress bars or status lines")
    p.set_defaults(func=run)


def study_args(out: str, quiet: bool = False):
    """The namespace of ``bondleg study --out OUT --html [--quiet]``, from the study's parser."""
    from bondleg.cli import build_parser

    argv = ["study", "--out", out, "--html"] + (["--quiet"] if quiet else [])
    return build_parser().parse_args(argv)


def run(args) -> int:
    from bondleg.commands import study

    rc = study.run(study_args(args.out, args.quiet))
    print(f"open {args.out}/report.html (or {args.out}/claims.md and {args.out}/table4.md) "
          "to read the results")
    return rc
