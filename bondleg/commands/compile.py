"""``bondleg compile --model NAME --emit c|python --out DIR``: write a model's compiled code.

``--emit c`` writes standalone C99 ``<model>.c`` and ``<model>.h`` (see
:func:`codegen.export_c`); ``--emit python`` writes the generated numba module.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "compile",
        help="generate code for a model's M(x, p) xdot = F(x, u, p, t)",
        description="Generate standalone C99 (or the numba module) for a model's right-hand side "
        "and outputs: cse'd scalar code with an unrolled solve of M xdot = F.",
    )
    from ._common import add_model_argument

    add_model_argument(p)
    p.add_argument("--emit", choices=("c", "python"), default="c", help="what to write (default c)")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--name", default=None, help="C symbol and file prefix (default: the model name)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondleg.runtime import load_model

    from ._common import output_dir

    model = load_model(args.model)
    system = model.system()
    out = output_dir(args.out, "--out")
    if args.emit == "c":
        from codegen import export_c

        files = export_c(system, out, name=args.name)
        print(f"wrote {files['source']} and {files['header']}")
        print(f"build: cc -O2 -shared -fPIC -o lib{files['prefix']}.so {files['source'].name} -lm")
        return 0
    from codegen.c_export import c_identifier
    from codegen.generate import generate_module, model_key, normalize_events

    evs = normalize_events(system, model.event_specs())
    body = generate_module(system, evs, model_key(system, evs))
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{c_identifier(args.name or system.name)}_kernels.py"
    path.write_text(body)
    print(f"wrote {path}")
    return 0
