"""Does the Linkage Leg (case 3) hop periodically?  A documented search for fixed points.

The model is ``linkage-leg-hop`` (leg_models/examples/linkage_leg_hop.toml): the case-3 leg of
the reconstruction with its toe on a unilateral ground contact, flight (knee free, the hip law
placing the thigh at th_td = -45 deg) and stance (the knee spring from its touchdown angle, the
toe's spring and damper), repeated. Its section ``apex`` (robot_vy = 0, falling, in flight)
gives the map on ``thigh_omega, tibia_omega, robot_vx, thigh_theta, tibia_theta, robot_y``
(robot_x cyclic, the knee spring's deflection forgotten: it is reset at every touchdown, the
foot and tendon angles from the parallelogram's closure): ``bondleg gait --model
linkage-leg-hop`` builds it.

The leg parameters are never changed. The cases add, one at a time or together, what the
issue allows and one documented controller:

- ``c_ground = 0``: a lossless ground (the paper's 100 N s/m damper removed);
- ``tau_stance``: a constant hip torque in stance (a thrust; negative pushes the leg back);
- ``knee_hold = 1``: in flight the knee is held at the reconstruction's touchdown angle
  (-102 deg) by the hip law's own gains (in the reconstruction it is free in swing).

For each case: the apexes of up to 30 strides from the default apex (1.5 m, 3 m/s, the leg at
-45 / -102 deg at rest), and Newton (:func:`gaits.find_fixed_points`) from 12 guesses (apex
heights 1.2, 1.4, 1.6 m times forward speeds 1, 2, 3, 4 m/s, the leg at the default posture at
rest) and from the last apex reached, at most 12 iterations each, strides capped at 3 s and
50 000 steps. A converged fixed point is printed with its multipliers.

Run: ``python examples/linkage_leg_hop_search.py [--quick] [CASE ...]`` (1-3 minutes per case
on 2 cores; ``--quick``: the reconstruction and one thrust only; CASE: indices into `CASES`).
"""

from __future__ import annotations

import sys
import time

import numpy as np

CASES = [
    ("the reconstruction", {}),
    ("lossless ground", {"c_ground": 0.0}),
    ("thrust -20 N m", {"tau_stance": -20.0}),
    ("thrust -40 N m", {"tau_stance": -40.0}),
    ("lossless ground, thrust -10 N m", {"c_ground": 0.0, "tau_stance": -10.0}),
    ("knee held in flight", {"knee_hold": 1.0}),
    ("knee held, thrust -20 N m", {"knee_hold": 1.0, "tau_stance": -20.0}),
    ("knee held, thrust -30 N m", {"knee_hold": 1.0, "tau_stance": -30.0}),
    ("knee held, thrust -40 N m", {"knee_hold": 1.0, "tau_stance": -40.0}),
    ("knee held, lossless ground", {"knee_hold": 1.0, "c_ground": 0.0}),
    ("knee held, lossless ground, thrust -10 N m",
     {"knee_hold": 1.0, "c_ground": 0.0, "tau_stance": -10.0}),
]
QUICK = [CASES[0], CASES[7]]
HEIGHTS, SPEEDS = (1.2, 1.4, 1.6), (1.0, 2.0, 3.0, 4.0)
MAX_ITER = 12  # Newton iterations per guess


def iterate(model, overrides, n=30):
    """``(apex rows, status, message)``: up to `n` apexes from the default apex."""
    r = model.simulate("hop", strides=n, overrides=overrides, rtol=1e-10, atol=1e-12)
    return np.asarray(r.x_sections), r.status, r.message


def guesses(setup, last=None):
    """The reduced guesses: the grid of apex heights and speeds, and the last apex reached."""
    rm = setup.rmap
    rows = []
    for y in HEIGHTS:
        for vx in SPEEDS:
            x = rm.x_ref.copy()
            x[rm.state_index("robot_y")], x[rm.state_index("robot_vx")] = y, vx
            rows.append(x[[rm.state_index(k) for k in rm.reduced_names]])
    if last is not None:
        rows.append(np.asarray(last)[[rm.state_index(k) for k in rm.reduced_names]])
    return np.array(rows)


def search(model, label, overrides, out=sys.stdout):
    """One case: iterates and multi-start Newton. Returns the converged fixed points."""
    from bondleg.gait import setup_gait
    from gaits import NewtonOptions, find_fixed_points

    t0 = time.perf_counter()
    xs, status, message = iterate(model, overrides)
    cm = model.compiled()
    p = cm.params(**model.values("hop", overrides=overrides))
    k = cm.output_names.index("energy")
    E = [float(cm.outputs(0.0, x, p)[k]) for x in xs]
    iy, ivx = cm.state_names.index("robot_y"), cm.state_names.index("robot_vx")
    print(f"--- {label} {overrides or ''}", file=out)
    print(f"    {len(xs)} apexes from the default apex; the run ended: {message}", file=out)
    if len(xs):
        print("    apex (y m, vx m/s, E J): " + "; ".join(
            f"{x[iy]:.3f}, {x[ivx]:.2f}, {e:.1f}" for x, e in zip(xs[:8], E[:8]))
            + (" ..." if len(xs) > 8 else ""), file=out)
    # a stride longer than 3 s is no hop (the default apex's strides last 0.6-0.8 s), and one
    # of more than 50 000 steps is a toe chattering on the ground (the default apex's takes
    # 400-800 at these tolerances)
    setup = setup_gait(model, section="apex", overrides=overrides, t_max=3.0,
                       max_steps=50_000)
    G = guesses(setup, xs[-1] if len(xs) else None)
    fps = find_fixed_points(setup.rmap, G, options=NewtonOptions(max_iter=MAX_ITER))
    found = [fp for fp in fps if fp.ok]
    reasons = sorted({fp.status_name for fp in fps if not fp.ok})
    print(f"    Newton from {len(G)} guesses: {len(found)} converged"
          + (f"; the others: {', '.join(reasons)}" if reasons else "")
          + f"  ({time.perf_counter() - t0:.0f} s)", file=out)
    seen = []
    for fp in found:
        z = np.array([fp.value(n) for n in fp.reduced_names])
        if any(np.max(np.abs(z - s)) < 1e-6 for s in seen):
            continue
        seen.append(z)
        print("    fixed point " + ", ".join(f"{n}={fp.value(n):.8g}" for n in fp.reduced_names)
              + f"; period {fp.period:.6g} s; multipliers "
              + ", ".join(f"{m:.6g}" for m in fp.multipliers)
              + f"; {'stable' if fp.stable else 'unstable'}", file=out)
    return found


def main(argv=None, out=sys.stdout):
    from bondleg.runtime import load_model

    argv = sys.argv[1:] if argv is None else argv
    model = load_model("linkage-leg-hop")
    results = {}
    only = [a for a in argv if a.isdigit()]
    cases = ([CASES[int(a)] for a in only] if only else QUICK if "--quick" in argv else CASES)
    for label, ov in cases:
        results[label] = search(model, label, ov, out=out)
        out.flush()
    total = sum(len(v) for v in results.values())
    print(f"fixed points found: {total} in {len(results)} cases", file=out)
    return results


if __name__ == "__main__":
    main()
