"""``bondleg compile --model MODEL --emit c|python|fmu --out DIR``: write a model's compiled code.

``--emit c`` writes standalone C99 ``<model>.c`` and ``<model>.h`` (see
:func:`codegen.export_c`), with the exact Jacobian ``<model>_jacobian`` unless
``--no-jacobian``; with ``--with-integrator`` also bondleg's C Dormand-Prince
5(4) with events and a command-line simulator ``<model>_sim``, built with the system C
compiler, that writes the CSV of ``bondleg simulate``. ``--emit fmu`` writes an FMI 2.0
FMU for Model Exchange and Co-Simulation (:func:`codegen.export_fmu`). ``--emit python``
writes the generated numba module.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "compile",
        help="generate code for a model's M(x, p) xdot = F(x, u, p, t): C, an FMU, or Python",
        description="Generate standalone C99 (optionally with an integrator and a simulator), "
        "an FMI 2.0 FMU (Model Exchange and Co-Simulation), or the numba module for a model's "
        "right-hand side, outputs and events: cse'd scalar code with an unrolled solve of "
        "M xdot = F.",
    )
    from ._common import add_model_argument

    add_model_argument(p)
    p.add_argument("--emit", choices=("c", "python", "fmu"), default="c",
                   help="what to write (default c)")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--name", default=None,
                   help="C symbol and file prefix, the FMU's model identifier (default: the "
                   "model name)")
    p.add_argument("--with-integrator", action="store_true",
                   help="with --emit c: add the C Dormand-Prince 5(4) with events and build the "
                   "simulator <model>_sim (options: <model>_sim --help)")
    p.add_argument("--no-jacobian", dest="jacobian", action="store_false",
                   help="with --emit c or fmu: leave out the exact Jacobian [dxdot/dx | dxdot/du] "
                   "(<model>_jacobian in C; the FMU's fmi2GetDirectionalDerivative)")
    p.add_argument("--cc", default=None,
                   help="C compiler for --emit fmu and --with-integrator (default $CC, cc, gcc)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from bondleg.runtime import load_model
    from codegen import CodegenError

    if args.with_integrator and args.emit != "c":
        raise CodegenError("`--with-integrator` goes with `--emit c` (an FMU has its own solver)")
    if args.cc is not None and not (args.emit == "fmu" or args.with_integrator):
        raise CodegenError("`--cc` is used only by `--emit fmu` and `--with-integrator`")
    model = load_model(args.model)
    from bondgraph.model import Hybrid

    ph = model.spec.phase(None)
    if isinstance(ph, Hybrid) and (args.with_integrator or args.emit == "fmu"):
        what = "`--with-integrator`" if args.with_integrator else "`--emit fmu`"
        raise CodegenError(
            f"{what}: the default phase {ph.name!r} of {model.name!r} is hybrid (modes "
            f"{', '.join(ph.mode_names)}), and the C simulator and the FMU run a model's "
            "equations without modes, guards or resets; run it with `bondleg simulate`, or "
            "export only the kernels (`--emit c` without `--with-integrator`)")
    system = model.system()
    events = model.event_specs() or None
    x0 = model.initial_state()  # the default phase's, as `bondleg simulate` starts
    named = sum(1 for k in model.spec.outputs if k in system.outputs)
    out = Path(args.out)
    if args.emit == "fmu":
        from codegen import export_fmu

        r = export_fmu(system, out, events=events, name=args.name, cc=args.cc, x0=x0,
                       jacobian=args.jacobian)
        print(f"wrote {r.path} ({r.size_bytes / 1000:.1f} kB in {r.build_seconds:.1f} s): FMI 2.0 "
              f"Model Exchange and Co-Simulation, {system.n_states} states, "
              f"{system.n_params} parameters, {len(system.outputs)} outputs, "
              f"{len(events or ())} event indicators")
        return 0
    if args.emit == "c":
        from codegen import export_c

        files = export_c(system, out, name=args.name, events=events,
                         with_integrator=args.with_integrator, build=args.with_integrator,
                         cc=args.cc, x0=x0, named_outputs=named,
                         tolerances=_tolerances(model) if args.with_integrator else None,
                         jacobian=args.jacobian)
        print(f"wrote {files['source']} and {files['header']}"
              + (f" (with {files['prefix']}_jacobian: [dxdot/dx | dxdot/du])"
                 if args.jacobian else ""))
        if args.with_integrator:
            exe = files["executable"]
            print(f"built {exe} (sources, and a Makefile, in {out})")
            print(f"run:   {exe} --t-end 2 --out traj.csv [--set NAME=VALUE] [--x0 NAME=VALUE] "
                  "(see --help)")
        else:
            print(f"build: cc -O2 -shared -fPIC -o lib{files['prefix']}.so "
                  f"{files['source'].name} -lm")
        return 0
    from codegen.c_export import c_identifier, check_outdir
    from codegen.generate import generate_module, model_key, normalize_events

    check_outdir(out)
    evs = normalize_events(system, events)
    body = generate_module(system, evs, model_key(system, evs))
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{c_identifier(args.name or system.name)}_kernels.py"
    from bondgraph.files import atomic_write

    atomic_write(path, body)
    print(f"wrote {path}")
    return 0


def _tolerances(model) -> tuple:
    """The model's default ``(rtol, atol)``: the ones ``bondleg simulate`` uses without flags."""
    from bondleg import runtime

    return tuple(model.spec.tolerances or (runtime._DEFAULT_RTOL, runtime._DEFAULT_ATOL))
