"""Draw the spring-mass runner's stability map from the scipy reference (docs/gaits_slip_map.png).

    python -m tests.gaits.slip_map_figure docs/gaits_slip_map.png [--workers 2]

The fixed-energy apex map (energy of the apex ``body_y = 1 m, body_vx = 5 m/s``) over leg
stiffness 10..40 kN/m (steps of 2.5) and angle of attack 56..80 degrees (steps of 1), each cell a Newton from the default
apex followed by the neighbour passes (gaits.stability_map); strides by the reference at
rtol 1e-10. Not a test: it takes a few minutes (the reference strides are slow).
"""

import argparse
import functools
import math
import sys
import time

import numpy as np

from gaits import Hold, ReturnMap, plot_stability_map, stability_map, write_table
from tests.reference import slip_runner as ref


def slip_map(rtol=1e-10):
    return ReturnMap(functools.partial(ref.stride_batch, rtol=rtol, atol=1e-12), ref.STATE_NAMES,
                     [0.0, ref.Y_APEX, ref.VX_APEX, 0.0], section={"body_vy": 0.0},
                     ignore=("body_x",), hold=Hold("energy", ref.energy_batch, "body_vx"),
                     param_names=ref.PARAM_NAMES, params=ref.params(), messages=ref.MESSAGES,
                     stride_tol=rtol)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    ks = np.arange(10000.0, 40000.1, 2500.0)
    alphas = np.radians(np.arange(56.0, 80.01, 1.0))
    t0 = time.perf_counter()
    kw = dict(progress=lambda s: print(s, file=sys.stderr, flush=True))
    if args.workers:
        from reduction.executors import ProcessExecutor

        with ProcessExecutor(args.workers) as ex:
            sm = stability_map(slip_map(), ("k", ks), ("alpha", alphas), map=ex.map,
                               chunk_size=max(1, ks.size * alphas.size // (4 * args.workers)),
                               **kw)
    else:
        sm = stability_map(slip_map(), ("k", ks), ("alpha", alphas), **kw)
    print(f"{sm} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if args.csv:
        write_table(args.csv, sm)
    plot_stability_map(sm, args.out, x_scale=180.0 / math.pi, y_scale=1e-3,
                       x_label="angle of attack alpha (deg, from the horizontal)",
                       y_label="leg stiffness k (kN/m)",
                       title="SLIP, m = 80 kg, l0 = 1 m, apex 1 m at 5 m/s (E = 1784.8 J)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
