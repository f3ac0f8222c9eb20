"""``bondleg robustness [--n N] [--ranges FILE] [--workers N | --scheduler ADDRESS] --out DIR``.

Draws N parameter sets of the Linkage Leg within the plausible ranges of an
editable file (default: the shipped ``bondleg/robustness/ranges.toml``, each
range with its justification), runs step 1 of the study on each, and reports
for claims 1-5 how often they hold, which parameters decide them, and where the
paper's Table 4 pattern appears (:mod:`bondleg.robustness`). Resumes when rerun
into the same ``--out``.
"""

from __future__ import annotations

from ._common import flag_int

#: the default number of parameter sets, and the one documented for a cluster (the same as
#: bondleg.robustness's; not imported here, so the command line starts fast)
DEFAULT_N = 128
CLUSTER_N = 4096


def register(sub) -> None:
    p = sub.add_parser(
        "robustness",
        help="how often the paper's step-1 claims hold over plausible parameters of the leg",
        description="Step 1 of the study on N parameter sets drawn within documented plausible "
        f"ranges. The default N = {DEFAULT_N} takes 1-3 minutes on 2 cores; on a cluster, "
        f"N = {CLUSTER_N} (3.1 million simulations) with --scheduler.",
    )
    p.add_argument("--n", type=flag_int, default=DEFAULT_N, help=f"parameter sets (default {DEFAULT_N})")
    p.add_argument("--seed", type=flag_int, default=0, help="seed of the Latin hypercube (default 0)")
    p.add_argument("--ranges", default=None, metavar="FILE.toml",
                   help="plausible ranges (default: the shipped bondleg/robustness/ranges.toml)")
    p.add_argument("--phases", default="swing,stance", help="comma-separated phases")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=flag_int, default=None, help="local worker processes")
    ex.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler")
    p.add_argument("--backend", choices=("auto", "dask", "processes"), default="auto")
    p.add_argument("--out", default="results/robustness", help="output directory")
    p.add_argument("--fresh", action="store_true", help="ignore stored sets of an earlier run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from bondgraph.errors import ModelError
    from bondleg.robustness import RobustnessConfig, load_ranges, run_robustness
    from bondleg.study.setup import Progress
    from reduction.executors import make_executor

    from ._common import output_dir

    if args.n < 1:
        raise ModelError(f"`--n {args.n}`: draw at least one parameter set")
    from ._common import name_list

    phases = name_list(args.phases, "--phases")
    bad = [p for p in phases if p not in ("swing", "stance")]
    if bad or not phases:
        raise ModelError(f"`--phases {args.phases}`: use swing, stance or both")
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"`--workers {args.workers}`: must be at least 1")
    from reduction.executors import check_scheduler, max_local_workers

    if args.workers is not None and args.workers > max_local_workers():
        raise ModelError(f"`--workers {args.workers}`: at most {max_local_workers()} local worker "
                         "processes (4 per CPU); for more, give a Dask `--scheduler`")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    if not 0 <= args.seed < 2**63:
        raise ModelError(f"`--seed {args.seed}`: must be a whole number from 0 to 2**63 - 1")
    ranges = load_ranges(args.ranges)
    out = output_dir(args.out, "--out")
    prog = Progress(enabled=not args.quiet)
    bar = prog.bar("robustness: parameter sets", args.n)
    cfg = RobustnessConfig(n=args.n, seed=args.seed, phases=phases)
    with make_executor(args.workers, args.scheduler, backend=args.backend) as ex:
        r = run_robustness(cfg, out, ranges=ranges, executor=ex, progress=bar,
                           resume=not args.fresh)
    print(f"robustness of claims 1-5 over {r['n_evaluated']} of {r['n_sets']} parameter sets "
          f"({r['n_simulations']:,} simulations, {r['wall_time_s']:.0f} s on {r['executor']}) "
          f"-> {os.path.abspath(out)}/robustness.md")
    for c in r["claims"]:
        top = ", ".join(f"{t['name']} {t['S1']:.2f}" for t in c["top"][:2]) or "-"
        print(f"  claim {c['id']}: holds in {c['holds']}/{c['decided']} = "
              f"{100 * c['fraction']:.1f} % [{100 * c['ci95'][0]:.1f}, {100 * c['ci95'][1]:.1f}]"
              f"; decided by {top}")
    a = r["table4_region"]["all_cases"]
    print(f"  Table 4 pattern (every case): {a['holds']}/{a['n']} = {100 * a['fraction']:.1f} % "
          f"[{100 * a['ci95'][0]:.1f}, {100 * a['ci95'][1]:.1f}]")
    return 0
