"""``bondleg simulate --model linkage-leg ...``: the Linkage Leg's phases from the command line.

``--phase stance|swing|step --case 1|2|3 [--zero m1,I3] [--set m1=0.7] [--t-end T] [--dt DT]
--out traj.csv [--plot fig.png] [--bonds]``. The CSV has the columns ``t,x,y,th1,th2``: time
(s), hip O0 position (m) relative to t = 0, hip and knee angles (rad); ``--phase step`` adds a
column ``stance`` (0 in swing, 1 in stance) and ``--bonds`` every bond's power ``P_<bond>``.
Rows are at ``t = k dt``. Without ``--t-end`` stance runs to lift-off and swing 0.63 s.
"""

from __future__ import annotations

import numpy as np

from bondgraph.errors import ModelError

LEG_MODELS = ("linkage-leg",)


def add_arguments(p) -> None:
    g = p.add_argument_group("Linkage Leg (--model linkage-leg)")
    g.add_argument("--phase", choices=("stance", "swing", "step"), default="stance")
    g.add_argument("--case", default="3", help="1, 2, 3 or a parameter file (JSON)")
    g.add_argument("--zero", default="", help="comma-separated elements of S to remove, e.g. m1,I3")
    g.add_argument("--hip", choices=("replay", "closed"), default="replay",
                   help="swing hip torque of a simplified model (default: replay the full model's)")
    g.add_argument("--bonds", action="store_true", help="add every bond's power P_<bond> to the CSV")


def run_leg(args) -> int:
    import sys

    from bondleg import leg

    from .commands.simulate import _pairs

    case = int(args.case) if str(args.case).isdigit() else args.case
    zero = tuple(z.strip() for z in args.zero.split(",") if z.strip())
    sets = _pairs(args.sets, "--set")
    dt = 1e-3 if args.dt is None else args.dt
    if args.phase == "step":
        if zero or sets:
            raise ModelError("`--phase step` runs the full model; drop --zero/--set or simulate a phase")
        res = leg.simulate_step(case, dt=dt, outputs=args.bonds)
        parts = [res.swing, res.stance]
        t, th1, th2, hip = res.t, res.th1, res.th2, res.hip
        extra = {"stance": res.in_stance.astype(float)}
        msg = (f"touchdown at {res.t_touchdown:.4f} s, lift-off at {res.t_liftoff:.4f} s")
        ok = res.success
    else:
        r = leg.simulate_phase(case, args.phase, zero=zero, overrides=sets, t_end=args.t_end,
                               dt=dt, outputs=args.bonds, hip=args.hip)
        parts = [r]
        t, th1, th2, hip = r.t, r.th1, r.th2, r.hip
        extra = {}
        msg = r.message + (f" (lift-off at {r.t_end:.4f} s)" if "liftoff" in r.t_events else "")
        ok = r.success
        res = r
    cols = ["t", "x", "y", "th1", "th2", *extra]
    data = [t, hip[:, 0], hip[:, 1], th1, th2, *extra.values()]
    if args.bonds:
        names = [n for n in parts[0].output_names if n.startswith("P_")]
        cols += names
        ys = np.vstack([p.y for p in parts])
        data += [ys[:, parts[0].output_names.index(n)] for n in names]
    table = np.column_stack(data)
    np.savetxt(args.out, table, delimiter=",", header=",".join(cols), comments="", fmt="%.12g")
    print(f"linkage-leg {args.phase}, case {args.case}"
          f"{', zero ' + ','.join(zero) if zero else ''}: {msg}; {len(t)} rows -> {args.out}")
    if args.plot:
        from bondleg import plots

        if args.phase == "step":
            fig = plots.step_figure(res, title=f"Linkage Leg, case {args.case}: one step")
        else:
            fig = plots.angles_figure([res], title=f"Linkage Leg, case {args.case}, {args.phase}")
        plots.save(fig, args.plot)
        print(f"plot -> {args.plot}")
    if not ok:
        print(f"bondleg simulate: {msg}", file=sys.stderr)
        return 1
    return 0
