"""The ``bondleg`` command line.

Each subcommand lives in its own module under :mod:`bondleg.commands` and
exposes ``register(subparsers)``, which adds its parser and sets
``func(args) -> int`` as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

# subcommand modules, in the order `bondleg --help` lists them
COMMANDS = ("models", "equations", "compile", "simulate", "linearize", "fit", "animate", "sweep",
            "gait", "draw", "study", "robustness", "demo", "warmup")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``bondleg <command>: error: ...`` and exit status 2."""

    #: a negative number as a flag's value, with an exponent too (``--rtol -1e-6`` reaches the
    #: flag's own check; argparse's pattern has no exponent and read it as an unknown flag)
    _NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NEGATIVE

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, with arguments a command does not know reported by that command,
        with the nearest flag it does know (``--t-ned`` -> did you mean ``--t-end``?)."""
        ns, extra = self.parse_known_args(args, namespace)
        if extra:
            import difflib

            cmd = getattr(self, "commands", {}).get(getattr(ns, "command", None) or "", self)
            flags = [s for a in cmd._actions for s in a.option_strings if s.startswith("--")]
            hints = []
            for word in extra:
                close = difflib.get_close_matches(word.split("=")[0], flags, n=1) if \
                    word.startswith("--") else []
                if close:
                    hints.append(f"{word.split('=')[0]}: did you mean {close[0]}?")
            hint = f" ({'; '.join(hints)})" if hints else ""
            cmd.error(f"unrecognized arguments: {' '.join(extra)}{hint}")
        return ns


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    parser.commands = dict(sub.choices)  # name -> its parser, for errors in its own name
    return parser


def _one_line(err) -> str:
    text = str(err).strip() or type(err).__name__
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    out = ""
    for ln in lines:  # "2 problems:" then "- a", "- b" read "2 problems: - a; - b"
        out += (" " if out.endswith(":") else "; " if out else "") + ln
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the command line; every error ends in one line on stderr and an exit status.

    0 success; 1 a numerical failure (the run's message says why), an I/O failure or an
    unusable kernel cache;
    2 bad input (a model, file, parameter or option that is wrong, with what to do);
    130 interrupted (Ctrl-C). ``BONDLEG_DEBUG=1`` shows the traceback of an internal error.
    """
    from codegen import interrupt

    interrupt.install()  # Ctrl-C at every moment, compiles included (codegen.interrupt)
    try:
        return _main(argv)
    except KeyboardInterrupt:  # between two commands' own handlers (e.g. while printing)
        return _interrupted("bondleg")
    finally:
        interrupt.uninstall()


def _interrupted(cmd: str) -> int:
    """One line, exit status 130; a helper thread left running ends with the process."""
    import os

    from codegen import interrupt

    print(f"{cmd}: interrupted", file=sys.stderr, flush=True)
    if interrupt.abandoned():
        # a compile or a compiled run cannot be stopped from outside: end the process here
        # instead of waiting for it at interpreter exit (nothing it writes is half-written)
        sys.stdout.flush()
        os._exit(130)
    return 130


def _main(argv):
    import os

    from bondgraph.errors import BondGraphError
    from codegen import interrupt

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        return _interrupted("bondleg")
    except SystemExit as err:  # --help, or a malformed command line (already reported)
        return int(err.code or 0) if not isinstance(err.code, str) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    cmd = f"bondleg {args.command}"
    import warnings

    def one_line_warning(message, category, filename, lineno, file=None, line=None):
        print(f"{cmd}: warning: {_one_line(message)}", file=file or sys.stderr)

    saved = warnings.showwarning
    warnings.showwarning = one_line_warning
    from codegen.errors import CodegenCacheError

    try:
        code = int(args.func(args) or 0)
        if interrupt.interrupted():  # a Ctrl-C whose KeyboardInterrupt was swallowed on the way
            return _interrupted(cmd)
        return code
    except CodegenCacheError as err:  # the machine's set-up, not the input
        print(f"{cmd}: error: {_one_line(err)}", file=sys.stderr)
        return 1
    except BondGraphError as err:
        print(f"{cmd}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(cmd)
    except BrokenPipeError:  # e.g. `bondleg equations ... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        print(f"{cmd}: error: {err.strerror or err}{where}", file=sys.stderr)
        return 1
    except (RecursionError, MemoryError) as err:
        print(f"{cmd}: error: the input is too large or too deeply nested ({type(err).__name__})",
              file=sys.stderr)
        return 2
    except Exception as err:  # noqa: BLE001 - a bug: one line, the traceback on request
        if os.environ.get("BONDLEG_DEBUG"):
            raise
        print(f"{cmd}: internal error: {type(err).__name__}: {_one_line(err)} (a bug; rerun "
              "with BONDLEG_DEBUG=1 for the traceback and report it)", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = saved


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
