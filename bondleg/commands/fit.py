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

from ._common import output_path, pairs


def register(sub) -> None:
    from .simulate import add_run_arguments

    p = sub.add_parser(
        "fit", help="fit parameters to measured outputs (least squares, compiled sensitivities)",
        description="Fit parameters of a model's phase to the columns of a target CSV by least "
        "squares, with the exact parameter sensitivities as the Jacobian.")
    add_run_arguments(p)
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

    from ._common import name_list, positive

    out = output_path(args.out, "--out", (".json",))
    spec = parse_fit_spec(args.fit)
    if args.strides or args.section is not None:
        raise ModelError("`--strides`/`--section` count crossings of a hybrid phase; fit takes "
                         "a smooth phase")
    options = pairs(args.options, "--option", numbers=False)
    if args.hip is not None:
        options["hip"] = args.hip
    sigma = pairs(args.sigma, "--sigma")
    model = load_model(args.model)
    res = model.fit(args.target, spec, args.phase, args.params,
                    zero=name_list(args.zero, "--zero"), overrides=pairs(args.sets, "--set"),
                    x0=pairs(args.x0, "--x0"), initial=args.initial, options=options or None,
                    rtol=positive(args.rtol, "--rtol"), atol=positive(args.atol, "--atol", zero=True),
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
