"""The ``bondleg`` command line.

Each subcommand lives in its own module under :mod:`bondleg.commands` and
exposes ``register(subparsers)``, which adds its parser and sets
``func(args) -> int`` as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand modules, in the order `bondleg --help` lists them
COMMANDS = ("models", "equations", "compile", "simulate", "draw", "study", "demo", "warmup")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bondleg",
        description="Symbolic bond-graph model compiler for legged-robot mechanisms.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"bondleg.commands.{name}")
        except ModuleNotFoundError as err:
            if err.name == f"bondleg.commands.{name}":
                continue  # that subcommand is not part of this build
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from bondgraph.errors import BondGraphError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BondGraphError as err:
        print(f"bondleg {args.command}: error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. `bondleg equations ... | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
