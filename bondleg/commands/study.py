"""``bondleg study``: the paper's two-step simplification of the Linkage Leg, end to end."""

from __future__ import annotations

from ._common import flag_float, flag_int


def register(sub) -> None:
    p = sub.add_parser(
        "study",
        help="run the two-step simplification study and write Table 4, rankings, claims, figures",
        description="Step 1 (the element sweep, 127 simulations per phase and case), step 2 (energy "
        "rankings), reduced graphs, equivalent mechanisms and the paper's claims, into --out. "
        "Finished parts are reused when rerun into the same directory with the same inputs.",
    )
    p.add_argument("--cases", default="1,2,3",
                   help="comma-separated case numbers (1,2,3), case names or Linkage Leg parameter "
                   "files (default 1,2,3)")
    p.add_argument("--phases", default="swing,stance", help="comma-separated phases (default swing,stance)")
    p.add_argument("--focus", default=None, help="the case the figures, reduced graphs and "
                   "sensitivity use (default case3 when studied, else the first)")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--workers", type=flag_int, default=None,
                   help="threads for the batched simulations (default: all cores)")
    p.add_argument("--r", type=flag_float, default=1.5, help="step-2 stage cut-off (default 1.5)")
    p.add_argument("--stages", type=flag_int, default=3, help="stages the reduced graphs keep (default 3)")
    p.add_argument("--signed", action="store_true", help="step 2 on signed energies")
    p.add_argument("--analyse", choices=("all", "elements"), default="all",
                   help="step 2 on every bond (default) or only the bonds of one-port elements")
    p.add_argument("--no-reduced", action="store_true", help="skip compiling the reduced graphs")
    p.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity re-checks")
    p.add_argument("--html", action="store_true", help="also write report.html: the study as one "
                   "self-contained web page (tables, claims, every figure inline, equivalents)")
    p.add_argument("--quiet", action="store_true", help="no progress bars or status lines")
    p.set_defaults(func=run)


def _list(text: str, flag: str) -> tuple:
    from ._common import name_list

    return name_list(text, flag)


def run(args) -> int:
    import os

    from bondgraph.errors import ModelError

    from ._common import output_dir

    if args.workers is not None:
        if args.workers < 1:
            raise ModelError(f"`--workers {args.workers}`: must be at least 1")
        if args.workers > 4 * (os.cpu_count() or 1):
            raise ModelError(f"`--workers {args.workers}`: at most {4 * (os.cpu_count() or 1)} "
                             "threads (4 per CPU)")
        os.environ["NUMBA_NUM_THREADS"] = str(args.workers)
    from bondleg.study import Progress, StudyConfig, run_study

    cfg = StudyConfig(cases=_list(args.cases, "--cases"), phases=_list(args.phases, "--phases"), out=args.out, r=args.r,
                      stages=args.stages, signed=args.signed, analyse=args.analyse,
                      reduced=not args.no_reduced, sensitivity=not args.no_sensitivity,
                      focus=args.focus, html=args.html)
    cfg.check()
    output_dir(args.out, "--out")
    prog = Progress(enabled=not args.quiet)
    try:
        s = run_study(cfg, progress=prog)
    finally:
        prog.close()
    t = s["timings"]
    holds = sum(1 for c in s["claims"] if c["holds"] is True)
    evaluated = sum(1 for c in s["claims"] if c["holds"] is not None)
    print(f"study written to {os.path.abspath(args.out)}/ "
          f"(table4.md, claims.md, equivalents.md, study.json, {len(s['figures'])} figures"
          f"{', report.html' if args.html else ''})")
    parts = s["parts"]
    reuse = (f"; reused {len(parts['reused'])} finished parts, computed {len(parts['computed'])}"
             if parts["reused"] else "")
    rejected = (f" ({len(parts['rejected'])} stored parts were unreadable and recomputed)"
                if parts["rejected"] else "")
    print(f"this run: {t['total_s']:.1f} s{reuse}{rejected}; step 1: {t['step1_simulations']} "
          f"simulations in {t['step1_s']:.2f} s (simulation time, as computed); claims holding: "
          f"{holds} of {evaluated} evaluated")
    return 0
