"""``bondleg models [--model M]``: list the models, or describe one (phases, parameter sets, ...)."""

from __future__ import annotations

from ._common import MODEL_HELP


def register(sub) -> None:
    p = sub.add_parser("models", help="list the built-in models, or describe one",
                       description="List the built-in models; with --model, describe one: its "
                       "phases, parameter sets, removable elements, events and named outputs.")
    p.add_argument("--model", default=None, metavar="MODEL", help=MODEL_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from bondleg.models import list_models, resolve_spec

    if args.model is None:
        rows = list_models()
        width = max(len(n) for n, _ in rows)
        for name, desc in rows:
            print(f"{name:<{width}}  {desc}")
        print("\n`bondleg models --model NAME` describes one (phases, parameter sets, ...).")
        return 0
    from bondgraph.model import Hybrid, PhaseSequence

    spec = resolve_spec(args.model)
    print(f"{spec.name}: {spec.description}")
    print(f"  source: {spec.source}")
    print("  phases:")
    for name, ph in spec.phases.items():
        if isinstance(ph, Hybrid):
            arrows = ", ".join(f"{t.source} -{t.event}-> {t.target}" for t in ph.transitions)
            sec = f"; section {ph.section}" if ph.section else ""
            print(f"    {name} (hybrid, {ph.t_max:g} s): modes {', '.join(ph.mode_names)}; "
                  f"{arrows or 'no transitions'}{sec}" + (f" ({ph.doc})" if ph.doc else ""))
        elif isinstance(ph, PhaseSequence):
            print(f"    {name}: {' -> '.join(ph.phases)} ({ph.doc})" if ph.doc else
                  f"    {name}: {' -> '.join(ph.phases)}")
        else:
            opts = ", ".join(f"{k}={'|'.join(v)}" for k, v in ph.options.items())
            extra = f"; options: {opts}" if opts else ""
            dur = f", {ph.t_end:g} s" if ph.t_end else ""
            print(f"    {name}{dur}: {ph.doc or '(no description)'}{extra}")
    print(f"  parameter sets: {', '.join(spec.parameter_sets)}"
          + (" (or a parameter file)" if spec.load_parameter_set else ""))
    if spec.removable:
        print(f"  removable elements (--zero): {', '.join(spec.removable)}")
    if spec.events:
        print("  events: " + "; ".join(f"{k} = {e.expr}" for k, e in spec.events.items()))
    if spec.outputs:
        print(f"  named outputs: {', '.join(spec.outputs)}")
    return 0
