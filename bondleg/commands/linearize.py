"""``bondleg linearize --model MODEL [run flags] [--u NAME=VALUE] [--equilibrium | --trajectory]``.

A, B, C, D of any model about its phase's initial state (``--x0``, ``--initial``),
the equilibrium Newton finds from there (``--equilibrium``), or along the run the
flags describe (``--trajectory``, at every output time), with the eigenvalues,
natural frequencies and damping ratios. Text on stdout, or JSON (``--format
json``) to ``--out`` or stdout. The run flags are those of ``bondleg simulate``.

Exit status: 0 success, 1 no equilibrium found or a file not written, 2 bad input.
"""

from __future__ import annotations

import sys

from ._common import add_run_arguments, check_run_flags, flag_float, name_list, output_path, pairs


def register(sub) -> None:
    p = sub.add_parser(
        "linearize",
        help="A, B, C, D about an operating point, an equilibrium or along a run; eigenvalues, "
             "natural frequencies and damping ratios",
        description="Linearise a model (exact Jacobians compiled from its equations) about the "
        "phase's initial state, an equilibrium found by Newton, or along a trajectory.")
    add_run_arguments(p, hybrid=False)
    p.add_argument("--u", dest="u", action="append", default=[], metavar="INPUT=VALUE",
                   help="an input's value at the point (repeatable; default: the phase's input "
                   "at --t, else 0)")
    p.add_argument("--t", dest="t", type=flag_float, default=None,
                   help="the time of the point (default: the phase's start)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--equilibrium", action="store_true",
                   help="find the equilibrium (xdot = 0) by Newton from the initial state first")
    g.add_argument("--trajectory", action="store_true",
                   help="linearise along the run, at every output time (time-varying)")
    p.add_argument("--outputs", default="named", metavar="NAMES",
                   help="the outputs of C and D: named (the model's, default), all, or a "
                   "comma-separated list")
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("--out", default=None, help="write there instead of stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondgraph.errors import ModelError
    from bondleg.runtime import load_model

    out = output_path(args.out, "--out", (".json", ".txt"))
    f = check_run_flags(args)
    zero, options = f["zero"], f["options"]
    outputs = args.outputs
    if outputs not in ("named", "all"):
        outputs = name_list(outputs, "--outputs")
    model = load_model(args.model)
    try:
        lin = model.linearize(args.phase, args.params, zero=zero, overrides=f["sets"],
                              x0=f["x0"], initial=args.initial,
                              u=pairs(args.u, "--u"), t=args.t, equilibrium=args.equilibrium,
                              trajectory=args.trajectory, t_end=f["t_end"],
                              dt=f["dt"], rtol=f["rtol"], atol=f["atol"], method=args.method,
                              max_steps=args.max_steps, outputs=outputs,
                              options=options or None)
    except ModelError as err:
        if "found no equilibrium" in str(err):
            print(f"bondleg linearize: error: {err}", file=sys.stderr)
            return 1
        raise
    text = lin.to_json() if args.format == "json" else lin.to_text()
    if out is None:
        sys.stdout.write(text)
        return 0
    from bondgraph.files import atomic_output

    try:
        with atomic_output(out, "w") as fh:
            fh.write(text)
    except OSError as err:
        print(f"bondleg linearize: error: cannot write `--out {out}`: {err.strerror or err}",
              file=sys.stderr)
        return 1
    what = (f"{len(lin.t)} points" if args.trajectory else
            f"{len(lin.states)} states, {len(lin.inputs)} inputs, {len(lin.outputs)} outputs")
    print(f"linearisation of {lin.model}, phase {lin.phase} ({what}) -> {out}")
    return 0
