"""``bondleg animate --model M [run flags] --out movie.mp4|.gif|.html|.png [--trace foot]``.

Runs the model as ``bondleg simulate`` does (the same flags) and draws its
mechanism moving: bodies, joints, ground pins, contacts and the ground line, the
traces of the points named by ``--trace``, the time and the phase. See
:mod:`bondleg.animate`.
"""

from __future__ import annotations

import sys


def register(sub) -> None:
    from .simulate import add_run_arguments

    p = sub.add_parser(
        "animate",
        help="watch a mechanism move: a movie (.mp4, .gif), an HTML player or a still (.png)",
        description="Simulate a model (the flags of `bondleg simulate`) and draw its mechanism "
        "moving: bodies as the polygons of their points, joints, ground pins, contacts and the "
        "ground line, traced points, the time and the phase. .mp4 needs ffmpeg (on the PATH or "
        "from imageio-ffmpeg, the video extra; else a .gif is "
        "written beside it), .gif uses Pillow, .html is one self-contained file with a "
        "JavaScript player, .png is one frame (--at).",
    )
    add_run_arguments(p)
    p.add_argument("--out", required=True, help="movie.mp4, movie.gif, player.html or frame.png")
    p.add_argument("--trace", action="append", default=[], metavar="POINT",
                   help="trace a point (repeatable; comma-separated): a point output pair "
                   "(foot for foot_x, foot_y), a state pair (hip) or a body point (lower.S)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="model seconds per second of the movie (default 1; 0.25: slow motion)")
    p.add_argument("--at", type=float, default=None, help="time of the frame for a .png "
                   "(default: the end)")
    p.add_argument("--dpi", type=float, default=100.0, help="resolution (default 100)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondgraph.errors import ModelError
    from bondleg.animate import FORMATS, animate, scene_of

    from ._common import output_path, positive
    from .simulate import simulate_from_args

    out = output_path(args.out, "--out", FORMATS)
    positive(args.fps, "--fps")
    positive(args.speed, "--speed")
    positive(args.dpi, "--dpi")
    from bondleg.runtime import load_model

    model = load_model(args.model)
    if getattr(model.spec, "geometry", None) is None:
        scene_of(None, model)  # the refusal, before anything is compiled or run
    _, res, _ = simulate_from_args(args, "named")
    if len(res.t) == 0:
        raise ModelError(f"model {model.name!r}: the run has no rows to draw ({res.message})")
    traces = [t for item in args.trace for t in item.split(",") if t.strip()]
    written = animate(res, model, out, trace=traces, fps=args.fps, speed=args.speed,
                      dpi=args.dpi, at=args.at,
                      progress=lambda s: print(f"bondleg animate: {s}", file=sys.stderr))
    print(f"{model.name}, phase {res.phase}, parameters {res.parameter_set}: "
          f"{res.message.rstrip('.')}; {len(res.t)} rows -> {written}")
    if not res.success:
        print(f"bondleg animate: error: the integration failed: {res.message} (drawn up to "
              f"t = {res.t_end:.6g} s)", file=sys.stderr)
        return 1
    return 0
