"""``bondleg gait --model MODEL [--section EVENT] [--hold Q[:STATE]] [--vary P=a:b:n] --out gait.csv``.

Periodic gaits of any model with a hybrid phase (:mod:`bondleg.gait`): the fixed point of the
return map on a Poincare section by Newton from the initial state, its period and Floquet
multipliers (the trivial ones named), ``stable``; with one ``--vary`` a continuation along that
parameter (its bifurcations and stable ranges), with two a stability map (``--plot map.png``,
``--workers N``). The run flags (``--params``, ``--set``, ``--x0``, ``--initial``, ``--zero``,
``--rtol``, ...) are ``bondleg simulate``'s own.

The CSV has one row per parameter point: the varied parameters, ``status`` (0 where the fixed
point converged), ``message``, ``fp.<state>`` for every state on the section, ``period``,
``max_multiplier``, ``stable``, ``advance.<ignored>``, ``multipliers``, ``iterations`` and
``trivial_multipliers``.

Exit status: 0 when at least one fixed point converged, 1 when none did (or a file could not be
written), 2 bad input.
"""

from __future__ import annotations

import math
import sys

from ._common import (
    add_run_arguments,
    check_run_flags,
    flag_float,
    flag_int,
    name_list,
    output_path,
    positive,
)

PLOT_FORMATS = (".png", ".svg", ".pdf")
#: more points than this print a summary instead of one line each
_LINES = 40


def register(sub) -> None:
    p = sub.add_parser(
        "gait",
        help="periodic gaits of a hybrid model: fixed point, multipliers, stability maps",
        description="Find the periodic gait of a model's hybrid phase on a Poincare section "
        "(Newton on the return map from the initial state), its period and Floquet "
        "multipliers; continue it along a parameter (--vary once) or map its stability over "
        "two (--vary twice).",
    )
    add_run_arguments(p)
    p.add_argument("--ignore", default=None, metavar="A,B",
                   help="cyclic coordinates the map ignores (e.g. body_x); default: the "
                   "model's declaration, else those the stride is invariant under; 'none' for "
                   "none")
    p.add_argument("--hold", dest="holds", action="append", default=[],
                   metavar="OUTPUT[:STATE]",
                   help="keep a conserved output at the initial state's value by eliminating "
                   "STATE (repeatable), e.g. --hold energy:body_vx; default STATE: the model's "
                   "declaration, else the one that carries most of the output")
    p.add_argument("--detect", action="store_true",
                   help="find the section's coordinates from the strides, not from the "
                   "model's declared section")
    p.add_argument("--vary", dest="vary", action="append", default=[], metavar="P=A:B:N",
                   help="vary a parameter over N values from A to B: once for a continuation, "
                   "twice for a stability map (the first along the rows)")
    p.add_argument("--out", default=None, help="CSV file to write (one row per parameter "
                   "point)")
    p.add_argument("--plot", default=None, help="also save a figure (.png, .svg or .pdf): the "
                   "stability map (two --vary) or the branch (one)")
    p.add_argument("--workers", type=flag_int, default=None, metavar="N",
                   help="worker processes of a stability map (default: this process)")
    p.add_argument("--multipliers", choices=("differences", "variational"),
                   default="differences",
                   help="the fixed points' multipliers from Richardson-extrapolated central "
                   "differences of strides (default), or from the stride's variational "
                   "equations with saltation at its transitions (more accurate; in this "
                   "process only)")
    p.add_argument("--max-iter", type=flag_int, default=30, help="Newton iterations at most "
                   "(default 30)")
    p.add_argument("--dpi", type=flag_float, default=150.0, help="figure resolution "
                   "(default 150)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _holds(items):
    from bondgraph.errors import ModelError

    out, seen = [], set()
    for item in items:
        name, sep, state = item.partition(":")
        name, state = name.strip(), state.strip()
        if not name or (sep and not state):
            raise ModelError(f"`--hold {item}`: expected OUTPUT or OUTPUT:STATE, e.g. "
                             "--hold energy:body_vx")
        if name in seen:
            raise ModelError(f"`--hold {name}` is given twice")
        seen.add(name)
        out.append((name, state or None))
    return out


def _setup_from_args(args):
    """The :class:`bondleg.gait.GaitSetup` the flags describe (checked like simulate's)."""
    from bondgraph.errors import ModelError
    from bondleg.gait import setup_gait
    from bondleg.runtime import load_model

    f = check_run_flags(args)
    t_max, rtol, atol = f["t_end"], f["rtol"], f["atol"]
    if f["dt"] is not None:
        raise ModelError("`--dt` sets an output grid; a gait has none (the strides report "
                         "section crossings only)")
    if args.max_iter < 1:
        raise ModelError(f"`--max-iter {args.max_iter}`: must be at least 1")
    if args.strides < 0:
        raise ModelError(f"`--strides {args.strides}`: must be at least 1 (the crossings per "
                         "step of the map)")
    options = f["options"]
    ignore = None
    if args.ignore is not None:
        ignore = () if args.ignore.strip().lower() == "none" else name_list(args.ignore,
                                                                            "--ignore")
    return setup_gait(load_model(args.model), args.phase, section=args.section, ignore=ignore,
                      hold=_holds(args.holds), params=args.params,
                      overrides=f["sets"], x0=f["x0"],
                      initial=args.initial, zero=f["zero"],
                      options=options or None, rtol=rtol, atol=atol, method=args.method,
                      max_steps=args.max_steps, t_max=t_max, strides=max(args.strides, 1),
                      declared=not args.detect, multipliers=args.multipliers)


def _progress(total, quiet):
    """A tqdm bar on stderr for maps (None when quiet or not a terminal with few cells)."""
    if quiet:
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None, None
    bar = tqdm(total=total, unit="cell", file=sys.stderr, leave=False, dynamic_ncols=True)
    state = {"last": 0, "pass": 1}

    def update(done, _total):
        if done < state["last"]:  # a new pass of the map
            state["pass"] += 1
            bar.reset(total=_total)
            bar.set_description(f"pass {state['pass']}")
        bar.update(done - bar.n)
        state["last"] = done

    return bar, update


def _point_line(res, fp) -> str:
    from gaits import format_multiplier

    varied = res.varied
    head = ", ".join(f"{v}={fp.value(v):.6g}" for v in varied)
    head = f"{head}: " if head else ""
    if not fp.ok:
        return f"{head}no fixed point (status {fp.status}, {fp.status_name}): {fp.message}"
    red = ", ".join(f"{nm}={fp.value(nm):.10g}" for nm in fp.reduced_names)
    mus = ", ".join(format_multiplier(m, 6) for m in fp.multipliers)
    verdict = "stable" if fp.stable else "unstable"
    cyclic = {lab.split(":")[0] for _v, lab in res.setup.trivial if lab.endswith(": cyclic")}
    adv = "".join(f", {k} advances {v:.6g}" for k, v in fp.advance.items() if k in cyclic)
    return (f"{head}fixed point {red}; period {fp.period:.6g} s{adv}; multipliers [{mus}], "
            f"max |mu| {fp.max_multiplier:.6g}: {verdict}")


def run(args) -> int:
    from bondgraph.errors import ModelError
    from bondleg.gait import analyse, parse_vary

    out = output_path(args.out, "--out", (".csv", ".txt"))
    plot = output_path(args.plot, "--plot", PLOT_FORMATS)
    positive(args.dpi, "--dpi")
    vary = [parse_vary(v) for v in args.vary]
    if len(vary) > 2:
        raise ModelError("`--vary` at most twice (a continuation or a two-parameter map)")
    if args.workers is not None and len(vary) != 2:
        raise ModelError("`--workers` runs the cells of a stability map (two --vary) on "
                         "worker processes; give two --vary, or leave it out")
    setup = _setup_from_args(args)
    from gaits import NewtonOptions

    options = NewtonOptions(max_iter=args.max_iter)
    cm_names = setup.rmap.param_names
    for nm, _v in vary:
        if nm not in cm_names:
            import difflib

            close = difflib.get_close_matches(nm, cm_names, n=2)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ModelError(f"`--vary {nm}=...`: not a parameter of {setup.model.name!r}"
                             f"{hint}; parameters: {', '.join(cm_names)}")
    rmap = setup.rmap
    kept = [f"{k} = {v:g} (section)" for k, v in setup.fixed.items()]
    how = " (declared)" if setup.declared else ""
    print(f"{setup.model.name}, phase {setup.phase}, section {setup.section}{how}, parameters "
          f"{setup.parameter_set}: map on {', '.join(rmap.reduced_names)}"
          + (f"; ignoring {', '.join(setup.ignore)}" if setup.ignore else "")
          + (f"; holding {', '.join(f'{o} by {c}' for o, c in setup.holds)}"
             if setup.holds else "")
          + (f"; {', '.join(kept)}" if kept else ""))
    for note in setup.notes:
        print(f"  note: {note}")
    bar = update = None
    if len(vary) == 2:
        bar, update = _progress(vary[0][1].size * vary[1][1].size, args.quiet)
    try:
        res = analyse(setup, vary, workers=args.workers, progress=update, options=options)
    finally:
        if bar is not None:
            bar.close()
    pts = res.points
    if len(pts) <= _LINES:
        for fp in pts:
            print(_point_line(res, fp))
    print(f"trivial multipliers: {setup.trivial_text()}")
    for ev in res.events():
        print(f"  {ev!r}")
    from bondleg.gait_plot import ANGLES

    for lo, hi in res.stable_ranges():
        deg = (f" ({lo * 180 / math.pi:.5f} to {hi * 180 / math.pi:.5f} deg)"
               if res.varied[0] in ANGLES else "")
        print(f"stable for {res.varied[0]} in [{lo:.8g}, {hi:.8g}]{deg}")
    print(f"{res.n_converged} of {len(pts)} point{'s' if len(pts) != 1 else ''} converged, "
          f"{res.n_stable} stable")
    if out is not None:
        try:
            res.write_csv(out)
        except OSError as err:
            print(f"bondleg gait: error: cannot write `--out {out}`: {err.strerror or err}",
                  file=sys.stderr)
            return 1
        print(f"table -> {out}")
    if plot is not None:
        try:
            res.figure(plot, dpi=int(args.dpi))
        except OSError as err:
            print(f"bondleg gait: error: cannot write `--plot {plot}`: {err.strerror or err}",
                  file=sys.stderr)
            return 1
        print(f"figure -> {plot}")
    if res.n_converged == 0:
        first = pts[0]
        print(f"bondleg gait: error: no fixed point converged ({first.status_name}: "
              f"{first.message})", file=sys.stderr)
        return 1
    return 0
