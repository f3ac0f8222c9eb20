"""``bondleg simulate --model MODEL [--phase P] [--params SET] ... --out run.csv [--plot run.png]``.

Any model (built-in, model file, Python builder) and any of its phases, with
the same meaning of every flag for every model. The CSV has a header row and
one row per output time: ``t``, ``phase`` (for a phase sequence), every state,
the model's named outputs, and with ``--outputs`` every output (``--bonds``:
every bond's power ``P_<bond>``). Rows are at ``t = k dt``. For a hybrid phase,
``phase`` is the index of the mode of each row (the order of the phase's modes),
and ``--strides N`` ends the run at the N-th crossing of its section.

Exit status: 0 success, 1 the integration failed (the message says why) or a
file could not be written, 2 bad input.
"""

from __future__ import annotations

import sys

from ._common import (  # add_run_arguments: re-exported, other commands import it here
    add_run_arguments,
    check_run_flags,
    flag_float,
    output_path,
    pairs,
    positive,
)

PLOT_FORMATS = (".png", ".svg", ".pdf")


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a model (any phase) and write its trajectory as CSV and/or a plot",
        description="Integrate a model's phase with the compiled Dormand-Prince 5(4) integrator "
        "(or the stiff method) and write t, the states and the model's named outputs per row.",
    )
    add_run_arguments(p)
    p.add_argument("--jacobian", choices=("fd", "analytic"), default="fd",
                   help="the Jacobian of the implicit methods (radau5, rosenbrock23): finite "
                   "differences (default) or the model's compiled analytic Jacobian")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--outputs", action="store_true", help="also write every output of the model")
    g.add_argument("--bonds", action="store_true", help="also write every bond's power P_<bond>")
    g.add_argument("--energy", action="store_true", help="also write the energy outputs: "
                   "energy_kinetic, energy_potential, energy_total, energy_rate, power_in, "
                   "power_dissipated, and power_in_<source>, power_dissipated_<resistor>")
    p.add_argument("--out", default=None, help="CSV file to write")
    p.add_argument("--plot", default=None, help="also save a plot (.png, .svg or .pdf)")
    p.add_argument("--plot-energy", default=None, metavar="FILE",
                   help="also save the energy balance (.png, .svg or .pdf): the stored energy, "
                   "its rate against the power in minus the power dissipated, the residual")
    p.add_argument("--dpi", type=flag_float, default=120.0, help="plot resolution (default 120)")
    p.set_defaults(func=run)


def simulate_from_args(args, outputs="named"):
    """``(model, run, modified)`` of the run the flags describe (checked as simulate does)."""
    from bondgraph.errors import ModelError
    from bondleg.runtime import load_model

    f = check_run_flags(args)
    t_end, dt, rtol, atol = f["t_end"], f["dt"], f["rtol"], f["atol"]
    zero, sets, x0, options = f["zero"], f["sets"], f["x0"], f["options"]
    if args.strides < 0:
        raise ModelError(f"`--strides {args.strides}`: must be at least 0")
    model = load_model(args.model)
    spec = model.spec
    phase = spec.phase(args.phase)
    from bondgraph.model import Hybrid

    hybrid = isinstance(phase, Hybrid)
    if (args.strides or args.section is not None) and not hybrid:
        raise ModelError(f"`--strides`/`--section` count section crossings of a hybrid phase; "
                         f"phase {phase.name!r} of {model.name!r} is not hybrid"
                         + _hybrid_hint(spec))
    if dt is not None and t_end is not None and dt > t_end:
        raise ModelError(f"`--dt {dt:g}` is longer than `--t-end {t_end:g}`")
    res = model.simulate(phase.name, args.params, zero=zero, overrides=sets, x0=x0,
                         t_end=t_end, dt=dt, rtol=rtol, atol=atol, method=args.method,
                         max_steps=args.max_steps, options=options or None, initial=args.initial,
                         outputs=outputs, jacobian=getattr(args, "jacobian", "fd") == "analytic",
                         **({"strides": args.strides, "section": args.section} if hybrid else {}))
    modified = bool(sets or x0 or res.zero or options or args.initial)
    return model, res, modified


def run(args) -> int:
    import numpy as np

    from bondgraph.errors import ModelError

    if args.out is None and args.plot is None and args.plot_energy is None:
        raise ModelError("give `--out FILE.csv`, `--plot FILE.png`, `--plot-energy FILE.png`, "
                         "or several")
    out = output_path(args.out, "--out", (".csv", ".txt"))
    plot = output_path(args.plot, "--plot", PLOT_FORMATS)
    plot_energy = output_path(args.plot_energy, "--plot-energy", PLOT_FORMATS)
    positive(args.dpi, "--dpi")
    kind = "all" if args.outputs else "bonds" if args.bonds else (
        "energy" if args.energy else "named")
    outputs = kind
    if plot_energy is not None and kind in ("named", "bonds"):
        outputs = "energy" if kind == "named" else "all"
    model, res, modified = simulate_from_args(args, outputs)
    spec = model.spec
    from bondgraph.model import Hybrid

    hybrid = isinstance(spec.phase(res.phase), Hybrid)
    csv_names = tuple(res.output_names)
    if outputs != kind:  # computed for the energy plot: the CSV keeps what was asked for
        csv_names = tuple(k for k in res.output_names if k in spec.outputs
                          or (kind == "bonds" and k.startswith("P_")))
    cols = ["t"]
    data = [res.t[:, None]]
    if len(res.segments) > 1 or hybrid:
        cols.append("phase")
        data.append(res.segment[:, None].astype(float))
    cols += list(res.state_names)
    data.append(res.x)
    if res.y is not None and len(csv_names):
        cols += list(csv_names)
        data.append(res.y[:, [res.output_names.index(k) for k in csv_names]])
    table = np.hstack(data) if len(res.t) else np.zeros((0, len(cols)))
    # a failed run writes nothing: an old file stays as it was (no partial output)
    where = f" -> {out}" if out and res.success else ""
    if out is not None and res.success:
        from bondgraph.files import atomic_output

        try:
            with atomic_output(out, "w") as fh:
                np.savetxt(fh, table, delimiter=",", header=",".join(cols), comments="",
                           fmt="%.17g")
        except OSError as err:
            print(f"bondleg simulate: error: cannot write `--out {out}`: "
                  f"{err.strerror or err}", file=sys.stderr)
            return 1
    desc = f"{model.name}, phase {res.phase}, parameters {res.parameter_set}"
    sets = pairs(args.sets, "--set")
    if sets:
        desc += " with " + ", ".join(f"{k}={v:g}" for k, v in sets.items())
    if res.zero:
        desc += f", zero {','.join(res.zero)}"
    ev = "; ".join(f"{k} at {', '.join(f'{t:.6g}' for t in v[:3])} s" for k, v in res.t_events.items())
    print(f"{desc}: {res.message}{' (' + ev + ')' if ev else ''} {len(res.t)} rows{where} "
          f"({res.n_steps} steps, {res.n_rhs} rhs evaluations, {res.method})")
    if hybrid:
        n_sec = 0 if res.t_sections is None else len(res.t_sections)
        print(f"modes {', '.join(f'{k}: {m}' for k, m in enumerate(res.segments))}; "
              f"{len(res.transitions)} transitions, {n_sec} section crossings")
    if not res.success:
        kept = [f"`{f}`" for f in (out, plot, plot_energy) if f is not None and f.exists()]
        note = (f" ({' and '.join(kept)} left as {'it was' if len(kept) == 1 else 'they were'})"
                if kept else "")
        print(f"bondleg simulate: error: the integration failed: {res.message}; nothing "
              f"written{note}", file=sys.stderr)
        return 1
    if plot is not None:
        from bondleg import plots

        fig = plots.run_figure(res, spec, modified=modified)
        try:
            plots.save_figure(fig, plot, dpi=args.dpi)
        except OSError as err:
            print(f"bondleg simulate: error: cannot write `--plot {plot}`: "
                  f"{err.strerror or err}", file=sys.stderr)
            return 1
        print(f"plot -> {plot}")
    if plot_energy is not None:
        from bondleg import plots
        from bondleg.energy import balance, energy_figure

        b = balance(res)
        try:
            plots.save_figure(energy_figure(res), plot_energy, dpi=args.dpi)
        except OSError as err:
            print(f"bondleg simulate: error: cannot write `--plot-energy {plot_energy}`: "
                  f"{err.strerror or err}", file=sys.stderr)
            return 1
        print(f"energy balance: worst residual {b['worst']:.3g} W = {b['relative']:.2g} of the "
              f"peak power {b['peak']:.4g} W; energy plot -> {plot_energy}")
    return 0


def _hybrid_hint(spec) -> str:
    from bondgraph.model import Hybrid

    names = [n for n, ph in spec.phases.items() if isinstance(ph, Hybrid)]
    return f"; its hybrid phases: {', '.join(names)}" if names else ""
