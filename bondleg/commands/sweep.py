"""``bondleg sweep --model MODEL [--vary ...] [--sample ... --range ...] [--subsets ...] --out t.csv``.

Sweeps one phase of any model over a grid (``--vary``), a Latin hypercube or
Sobol' sample (``--sample``, ``--range``) and zeroed element subsets
(``--subsets``, ``--levels``), their product when several are given (see
:mod:`bondleg.sweep`). Writes one row per run: the design values, status,
message, end time, final state, event times, extrema, cost against the
baseline run, and every parameter value used (``p.<name>``); CSV at ``--out``
and Parquet beside it when pyarrow is installed. Rerun with the same inputs
into the same ``--out`` to resume.

Exit status: 0 every run simulated (some may have failed numerically or had
invalid values: the table says which), 1 a file could not be written, 2 bad
input.
"""

from __future__ import annotations

import math
import os
import sys

from bondgraph.errors import ModelError

from ._common import add_run_arguments, check_run_flags, flag_int, name_list, output_path


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="sweep a model's parameters (grids, Latin hypercube / Sobol' samples, zeroed "
        "subsets) and write a table of per-run metrics",
        description="Run one phase of a model for every point of a parameter grid, a "
        "space-filling sample and/or every subset of removable elements, in this process, on "
        "local worker processes or on a Dask cluster, and write one row per run.",
    )
    add_run_arguments(p, hybrid=False)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI:N",
                   help="a grid axis (repeatable: their product): LO:HI:N linear, LO:HI:N:log "
                   "geometric, or v1,v2,...; NAME a parameter or x0.STATE (an initial value)")
    p.add_argument("--sample", default=None, metavar="KIND:N",
                   help="sobol:N (N a power of 2), lhs:N or random:N points over the --range boxes")
    p.add_argument("--range", dest="ranges", action="append", default=[], metavar="NAME=LO:HI",
                   help="a sampled parameter's range (repeatable)")
    p.add_argument("--seed", type=flag_int, default=0, help="seed of the sample (default 0)")
    p.add_argument("--subsets", default="", metavar="A,B,C",
                   help="removable elements whose subsets are swept (zeroed together)")
    p.add_argument("--levels", default=None, metavar="0-3",
                   help="subset sizes, e.g. 0-3 or 1,3 (default: all)")
    p.add_argument("--test", default="", metavar="Q1,Q2",
                   help="states/outputs the cost compares with the baseline (default: the "
                   "model's plotted quantities)")
    p.add_argument("--extrema", default="", metavar="Q1,Q2",
                   help="states/outputs whose min and max are recorded (default: --test)")
    p.add_argument("--unit", choices=("1", "deg"), default="1",
                   help="deg: convert radian test quantities to degrees in the cost")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=flag_int, default=None,
                    help="local worker processes (a Dask LocalCluster when dask is installed)")
    ex.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask scheduler (tcp://host:8786 or a scheduler file .json)")
    p.add_argument("--backend", choices=("auto", "dask", "processes"), default="auto",
                   help="how --workers runs: Dask LocalCluster or concurrent.futures")
    p.add_argument("--chunk-size", type=flag_int, default=None,
                   help="runs per task (default: keeps the per-task overhead under 5 %%)")
    p.add_argument("--out", required=True, help="CSV table to write (Parquet beside it with pyarrow)")
    p.add_argument("--no-parquet", action="store_true", help="write the CSV only")
    p.add_argument("--fresh", action="store_true", help="ignore finished chunks of an earlier run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _list(text: str, flag: str) -> tuple:
    return name_list(text, flag)


def run(args) -> int:
    from bondleg import sweep as S
    from bondleg.progress import Progress
    from bondleg.runtime import load_model
    from bondleg.sweep_parts import lock
    from sweep.executors import check_scheduler, make_executor, max_local_workers

    out = output_path(args.out, "--out", (".csv",))
    f = check_run_flags(args)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ModelError(f"`--chunk-size {args.chunk_size}`: must be at least 1")
    if args.workers is not None:
        if args.workers < 1:
            raise ModelError(f"`--workers {args.workers}`: must be at least 1")
        if args.workers > max_local_workers():
            raise ModelError(f"`--workers {args.workers}`: at most {max_local_workers()} local "
                             f"worker processes (4 per CPU, {os.cpu_count()} CPUs here); for "
                             "more, start a Dask cluster and give `--scheduler`")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # before anything is loaded: /etc/passwd fails at once
    if not 0 <= args.seed < 2**63:
        raise ModelError(f"`--seed {args.seed}`: must be a whole number from 0 to 2**63 - 1")
    axes = tuple(S.parse_vary(v) for v in args.vary)
    sample = None
    ranges = tuple(S.parse_range(r) for r in args.ranges)
    if args.sample is not None:
        kind, n = S.parse_sample(args.sample)
        if not ranges:
            raise ModelError("`--sample` needs at least one `--range NAME=LO:HI`")
        sample = S.Sample(kind, n, ranges, int(args.seed))
    elif ranges:
        raise ModelError("`--range` is for `--sample`; give `--sample sobol:N` or `lhs:N` too "
                         "(or use `--vary NAME=LO:HI:N` for a grid)")
    subsets = _list(args.subsets, "--subsets")
    if args.levels is not None and not subsets:
        raise ModelError("`--levels` needs `--subsets A,B,...`")
    levels = S.parse_levels(args.levels, len(subsets)) if subsets else ()
    spec = S.SweepSpec(
        model=args.model, phase=args.phase, params=args.params, sets=f["sets"], zero=f["zero"],
        options=f["options"], axes=axes, sample=sample, subsets=subsets, levels=levels,
        test=_list(args.test, "--test"), extrema=_list(args.extrema, "--extrema"),
        scale=180.0 / math.pi if args.unit == "deg" else 1.0, t_end=f["t_end"], dt=f["dt"],
        rtol=f["rtol"], atol=f["atol"], method=args.method, max_steps=args.max_steps,
        x0=f["x0"], initial=args.initial)
    if not (axes or sample or subsets):
        raise ModelError("nothing to sweep: give `--vary`, `--sample` with `--range`, or "
                         "`--subsets`")
    model = load_model(args.model)
    prog = Progress(enabled=not args.quiet)
    bar = {}

    def progress(done, total):
        if "f" not in bar:
            bar["f"] = prog.bar(f"sweep {model.name}", total)
        bar["f"](done, total)

    with lock(out):  # a second sweep on the same --out is refused, not tangled with this one
        try:
            with make_executor(args.workers, args.scheduler, backend=args.backend) as ex:
                res = S.run(model, spec, out=out, executor=ex, chunk_size=args.chunk_size,
                            resume=not args.fresh, progress=progress)
        finally:
            prog.close()
        try:
            files = S.write_table(res.columns, out, parquet=False if args.no_parquet else None)
        except OSError as err:
            print(f"bondleg sweep: error: cannot write `--out {out}`: {err.strerror or err} "
                  "(the table was left as it was)", file=sys.stderr)
            return 1
    rate = res.n_simulations / res.wall_time if res.wall_time > 0 else float("nan")
    resumed = f", {res.n_resumed} resumed from {out}.parts" if res.n_resumed else ""
    print(f"{model.name}, phase {res.plan.phase}: {res.n_runs} runs ({res.n_invalid} with invalid "
          f"values, {res.n_failed} failed numerically{resumed}); {res.n_simulations} simulations "
          f"in {res.wall_time:.2f} s ({rate:.0f}/s) on {res.executor}, chunks of "
          f"{res.chunk_size} -> {', '.join(str(f) for f in files)}")
    return 0
