"""What the subcommands share: the model argument, NAME=VALUE pairs, checked output paths."""

from __future__ import annotations

import math
import os
from pathlib import Path

from bondgraph.errors import ModelError

MODEL_HELP = ("a built-in model (`bondleg models` lists them), a model file (.toml), or a Python "
              "builder path/to/module.py:function")


def add_model_argument(p) -> None:
    p.add_argument("--model", required=True, metavar="MODEL", help=MODEL_HELP)


def number(text, what: str) -> float:
    """A finite float from a flag's text: ASCII digits only (Python's float() would take
    ``٤`` and ``1_000``), else a ModelError naming `what`."""
    t = str(text).strip()
    if not t.isascii():
        bad = next(ch for ch in t if not ch.isascii())
        raise ModelError(f"{what}: {t!r} is not a number: it has the non-ASCII character "
                         f"{bad!r} (U+{ord(bad):04X}); write numbers in ASCII digits")
    try:
        v = float(t.replace("_", "") if "_" in t else t)
    except ValueError:
        raise ModelError(f"{what}: {t!r} is not a number") from None
    if "_" in t:
        raise ModelError(f"{what}: {t!r} is not a plain number ('_' separators are not "
                         f"accepted); write {t.replace('_', '')}")
    if not math.isfinite(v):
        raise ModelError(f"{what}: the value must be finite")
    return v


def pairs(items, flag: str, *, numbers: bool = True) -> dict:
    """``["m=1.5", ...]`` -> ``{"m": 1.5}``; every value finite (or a word when not `numbers`)."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ModelError(f"`{flag} {item}`: expected NAME=VALUE, e.g. {flag} m=1.5")
        if name in out:
            raise ModelError(f"`{flag}`: {name!r} is given twice")
        if not numbers:
            out[name] = value.strip()
            continue
        out[name] = number(value, f"`{flag} {item}`")
    return out


def positive(value, flag: str, *, allow_none: bool = True, zero: bool = False):
    """A positive finite float (or None), else a ModelError naming the flag."""
    if value is None and allow_none:
        return None
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise ModelError(f"`{flag} {value}`: must be a {'non-negative' if zero else 'positive'} "
                         "finite number")
    return v


def output_path(path, flag: str, suffixes=None) -> Path | None:
    """Check, before any work is done, that `path` can be written (and has a known suffix)."""
    if path is None:
        return None
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise ModelError(f"`{flag} {path}`: unknown file type {p.suffix or '(none)'!r}; use "
                         f"{', '.join(suffixes)}")
    if p.exists() and p.is_dir():
        raise ModelError(f"`{flag} {path}`: is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        up = parent
        while str(up) not in ("", ".", "/") and not up.exists():
            up = up.parent
        if up.exists() and not up.is_dir():
            raise ModelError(f"`{flag} {path}`: {str(up)!r} is a file, not a directory; give a "
                             "path in a directory")
        raise ModelError(f"`{flag} {path}`: the directory {str(parent)!r} does not exist; create "
                         "it first")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ModelError(f"`{flag} {path}`: cannot write there (permission denied)")
    return p


def output_dir(path, flag: str) -> Path:
    """A directory to write into: created if missing; a clear error if it is a file or read-only."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ModelError(f"`{flag} {path}`: is a file, not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ModelError(f"`{flag} {path}`: cannot create the directory ({err.strerror})") from None
    if not os.access(p, os.W_OK):
        raise ModelError(f"`{flag} {path}`: cannot write there (permission denied)")
    return p


def flag_float(text) -> float:
    """argparse type: a float in ASCII (``float()`` alone takes ``٤`` and ``1_000``)."""
    import argparse

    t = str(text).strip()
    if not t.isascii() or "_" in t:
        raise argparse.ArgumentTypeError(f"{t!r} is not a plain number (ASCII digits, no '_')")
    try:
        return float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{t!r} is not a number") from None


def flag_int(text) -> int:
    """argparse type: a whole number in ASCII digits (``int()`` alone takes ``٤`` and ``1_0``)."""
    import argparse

    t = str(text).strip()
    body = t[1:] if t[:1] in "+-" else t
    if not (body.isascii() and body.isdigit()) or len(body) > 18:
        raise argparse.ArgumentTypeError(f"{t!r} is not a whole number (ASCII digits, at most "
                                         "18)")
    return int(t)


def name_list(text, flag: str) -> tuple:
    """``"a,b"`` -> ``("a", "b")``; ``""`` -> ``()``; an empty item (``a,,b``, ``a,``) is an
    error naming the flag, not silently dropped."""
    if text is None or not str(text).strip():
        return ()
    items = [x.strip() for x in str(text).split(",")]
    if any(not x for x in items):
        raise ModelError(f"`{flag} {text}`: an empty item in the list (two commas, or one at an "
                         "end); give each name once, e.g. a,b")
    return tuple(items)


#: the flags of one run of a model, shared by every command that runs one (simulate, animate,
#: sweep, gait, linearize, fit): the same names, meanings, defaults and checks everywhere
RUN_FLAGS = ("--model", "--phase", "--params", "--set", "--x0", "--initial", "--zero",
             "--option", "--t-end", "--dt", "--method", "--rtol", "--atol", "--max-steps")
#: the integration methods of the compiled integrators
METHODS = ("dopri5", "radau5", "rosenbrock23")


def add_run_arguments(p, *, hybrid: bool = True) -> None:
    """The flags of one run of a model (:data:`RUN_FLAGS`; with `hybrid`, also ``--strides``
    and ``--section`` for a hybrid phase). Check them with :func:`check_run_flags`."""
    add_model_argument(p)
    p.add_argument("--phase", default=None, help="the phase to run (default: the model's first; "
                   "`bondleg models --model M` lists them)")
    p.add_argument("--params", dest="params", default=None, metavar="SET",
                   help="parameter set: a name, a name the model abbreviates (e.g. a number), "
                   "or a parameter file")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable); checked like a parameter file")
    p.add_argument("--x0", dest="x0", action="append", default=[], metavar="STATE=VALUE",
                   help="initial value of a state (repeatable), over the phase's initial state; "
                   "a closed chain is assembled around the values given")
    p.add_argument("--initial", default=None, metavar="NAME",
                   help="start from this named initial state of the parameter set")
    p.add_argument("--zero", default="", metavar="A,B",
                   help="comma-separated removable elements to set to 0 (e.g. m1,I3)")
    p.add_argument("--option", dest="options", action="append", default=[], metavar="NAME=VALUE",
                   help="a phase option (repeatable); `bondleg models --model M` lists them")
    p.add_argument("--t-end", type=flag_float, default=None,
                   help="duration in s (default: the phase's)")
    p.add_argument("--dt", type=flag_float, default=None,
                   help="output step in s (default: the phase's, else t_end/1000)")
    p.add_argument("--method", default="dopri5", choices=METHODS,
                   help="integration method (default dopri5; radau5 and rosenbrock23 are stiff)")
    p.add_argument("--rtol", type=flag_float, default=None,
                   help="relative tolerance (default: the model's)")
    p.add_argument("--atol", type=flag_float, default=None,
                   help="absolute tolerance (default: the model's)")
    p.add_argument("--max-steps", type=flag_int, default=1_000_000,
                   help="cap on accepted steps per run (default 1000000)")
    if hybrid:
        p.add_argument("--strides", type=flag_int, default=0, metavar="N",
                       help="a hybrid phase: end at the N-th crossing of its section (e.g. apex)")
        p.add_argument("--section", default=None, metavar="NAME",
                       help="a hybrid phase: the Poincare section (a section the model declares, "
                       "e.g. apex, or one of its events) that --strides counts and gait maps "
                       "(default: the phase's)")


def check_run_flags(args) -> dict:
    """The checked values of the run flags: ``t_end``, ``dt``, ``rtol``, ``atol``, ``zero``
    (tuple), ``sets``, ``x0``, ``options`` (dicts)."""
    if args.max_steps < 1:
        raise ModelError(f"`--max-steps {args.max_steps}`: must be at least 1")
    rtol = positive(args.rtol, "--rtol")
    if rtol is not None and rtol >= 1.0:
        raise ModelError(f"`--rtol {args.rtol}`: must be below 1 (it is a relative error: 1 "
                         "allows 100 %); typical values are 1e-3 to 1e-10")
    return {"t_end": positive(args.t_end, "--t-end"), "dt": positive(args.dt, "--dt"),
            "rtol": rtol,
            "atol": positive(args.atol, "--atol", zero=True),
            "zero": name_list(args.zero, "--zero"), "sets": pairs(args.sets, "--set"),
            "x0": pairs(args.x0, "--x0"), "options": pairs(args.options, "--option",
                                                          numbers=False)}
