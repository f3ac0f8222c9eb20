"""``bondleg simulate --model NAME [--set p=v ...] --t-end T [--dt DT] --out traj.csv``.

Compiles the model (or loads it from the kernel cache), integrates
``M(x, p) xdot = F(x, u, p, t)`` from ``x0`` (zero unless ``--x0 name=value``)
and writes a CSV: a header row ``t,<states...>[,<outputs...>]`` and one row per
output time ``0, dt, 2 dt, ..., t_end``. ``--plot fig.png`` also draws the states.
"""

from __future__ import annotations

import sys


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a model and write its trajectory as CSV",
        description="Integrate a model with the compiled Dormand-Prince 5(4) (or Rosenbrock "
        "2(3), --method rosenbrock23) integrator and write t and the states per row.",
    )
    p.add_argument("--model", required=True, help="a built-in model (see `bondleg models`)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (repeatable)")
    p.add_argument("--x0", dest="x0", action="append", default=[], metavar="STATE=VALUE",
                   help="initial value of a state (repeatable; others start at 0)")
    p.add_argument("--t-end", type=float, default=None,
                   help="end time in s (required, except for the Linkage Leg's phases)")
    p.add_argument("--dt", type=float, default=None, help="output interval (default t_end/1000)")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--outputs", action="store_true", help="also write the model's outputs")
    p.add_argument("--plot", default=None, help="also save a plot of the states to this file")
    p.add_argument("--method", default="dopri5", choices=("dopri5", "rosenbrock23"))
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-9)
    p.add_argument("--max-steps", type=int, default=1_000_000)
    from bondleg.leg_cli import add_arguments

    add_arguments(p)
    p.set_defaults(func=run)


def _pairs(items, flag):
    from codegen import CodegenError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise CodegenError(f"`{flag} {item}`: expected NAME=VALUE, e.g. {flag} m=1.5")
        try:
            out[name.strip()] = float(value)
        except ValueError as err:
            raise CodegenError(f"`{flag} {item}`: {value!r} is not a number") from err
    return out


def run(args) -> int:
    import numpy as np

    from bondleg.leg_cli import LEG_MODELS, run_leg
    from bondleg.models import get_model
    from codegen import CodegenError, compile_model

    if args.model in LEG_MODELS:
        return run_leg(args)
    if args.t_end is None:
        raise CodegenError(f"`--t-end` is required for {args.model!r}")
    if not args.t_end > 0:
        raise CodegenError(f"`--t-end` must be positive; got {args.t_end}")
    dt = args.dt if args.dt is not None else args.t_end / 1000
    if not dt > 0:
        raise CodegenError(f"`--dt` must be positive; got {dt}")
    sets = _pairs(args.sets, "--set")
    x0s = _pairs(args.x0, "--x0")
    model = compile_model(get_model(args.model))
    p = model.params(**sets)
    unknown = [k for k in x0s if k not in model.state_index]
    if unknown:
        raise CodegenError(
            f"unknown state {', '.join(f'`{k}`' for k in unknown)} in --x0; states of "
            f"{args.model!r}: {', '.join(model.state_names)}")
    x0 = np.zeros(model.n_states)
    for k, v in x0s.items():
        x0[model.state_index[k]] = v
    n = int(np.floor(args.t_end / dt + 1e-9)) + 1
    t = np.arange(n) * dt
    if t[-1] < args.t_end * (1 - 1e-12):
        t = np.append(t, args.t_end)
    res = model.simulate(x0, t, p=p, outputs=args.outputs, method=args.method, rtol=args.rtol,
                         atol=args.atol, max_steps=args.max_steps)
    cols = ["t", *model.state_names]
    data = [res.t[:, None], res.x]
    if args.outputs:
        cols += list(model.output_names)
        data.append(res.y)
    table = np.hstack(data)
    np.savetxt(args.out, table, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    print(f"{args.model}: {res.message} {len(res.t)} rows -> {args.out} "
          f"({res.n_steps} steps, {res.n_rhs} rhs evaluations)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for i, name in enumerate(model.state_names):
            ax.plot(res.t, res.x[:, i], label=name)
        ax.set_xlabel("t [s]")
        ax.set_title(f"{args.model}: {', '.join(f'{k}={v:g}' for k, v in sets.items()) or 'defaults'}")
        ax.legend(loc="best", fontsize="small")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
        print(f"plot -> {args.plot}")
    if not res.success:
        print(f"bondleg simulate: {res.message}", file=sys.stderr)
        return 1
    return 0
