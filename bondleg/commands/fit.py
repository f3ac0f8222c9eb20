"""``bondleg fit --model MODEL [run flags] --target data.csv --fit k --fit b=0.1:2 --out fit.json``.

Least-squares fit of parameters of any model to a target CSV (a header row with
``t`` and any state or output columns), with the compiled sensitivities as the
Jacobian (``scipy.optimize.least_squares``, bounds ``NAME=LO:HI``). Prints the
parameters, their standard errors, the cost and the conditioning; ``--out``
writes them as JSON (``params``, ``stderr``, ``cost``, ``n_evals``, ...). The run
flags are those of ``bondleg simulate``.

Exit status: 0 converged, 1 the fit did not converge or a file not written, 2 bad input.
"""

from __future__ import annotations

import sys

from ._common import add_run_arguments, check_run_flags, name_list, output_path, pairs


def register(sub) -> None:
    p = sub.add_parser(
        "fit", help="fit parameters to measured outputs (least squares, compiled sensitivities)",
        description="Fit parameters of a model's phase to the columns of a target CSV by least "
        "squares, with the exact parameter sensitivities as the Jacobian.")
    add_run_arguments(p, hybrid=False)
    p.add_argument("--target", required=True, metavar="FILE.csv",
                   help="the data: a header row with t and state/output names, then numbers")
    p.add_argument("--fit", dest="fit", action="append", default=[], metavar="NAME[=LO:HI]",
                   help="a parameter to fit, with optional bounds (repeatable), e.g. --fit k "
                   "--fit b=0.1:2")
    p.add_argument("--sigma", dest="sigma", action="append", default=[], metavar="COLUMN=VALUE",
                   help="the noise scale of a column (repeatable; default 1): residuals are "
                   "divided by it")
    p.add_argument("--columns", default=None, metavar="A,B",
                   help="fit only these target columns (default: every state/output column)")
    p.add_argument("--out", default=None, help="write the result as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondgraph.errors import ModelError
    from bondleg.fit import parse_fit_spec, write_fit
    from bondleg.runtime import load_model

    out = output_path(args.out, "--out", (".json",))
    spec = parse_fit_spec(args.fit)
    f = check_run_flags(args)
    for flag, key in (("--t-end", "t_end"), ("--dt", "dt")):
        if f[key] is not None:
            raise ModelError(f"`{flag}`: fit runs at the times of the target's `t` column; "
                             f"drop {flag} (cut the target CSV to change the span)")
    sigma = pairs(args.sigma, "--sigma")
    model = load_model(args.model)
    res = model.fit(args.target, spec, args.phase, args.params,
                    zero=f["zero"], overrides=f["sets"],
                    x0=f["x0"], initial=args.initial, options=f["options"] or None,
                    rtol=f["rtol"], atol=f["atol"],
                    method=args.method, max_steps=args.max_steps, sigma=sigma or None,
                    columns=name_list(args.columns, "--columns") if args.columns else None)
    sys.stdout.write(res.to_text())
    if out is not None:
        try:
            write_fit(res, out)
        except OSError as err:
            print(f"bondleg fit: error: cannot write `--out {out}`: {err.strerror or err}",
                  file=sys.stderr)
            return 1
        print(f"fit -> {out}")
    if not res.success:
        print(f"bondleg fit: error: the fit did not converge: {res.message}", file=sys.stderr)
        return 1
    return 0
