"""``bondleg warmup``: compile the integrators (and the built-in models' kernels) ahead of time.

The integrators (Dormand-Prince 5(4), Rosenbrock 2(3), Radau IIA 5, the
parallel batch driver) are compiled once per installation into the kernel
cache; without this command the first simulation of an installation pays
for it. ``make venv`` runs it. Running it again only loads what is cached.
A second process compiles parts of the integrators meanwhile
(:mod:`codegen.prebuild`; ``BONDLEG_COMPILE_JOBS=1``: one process), and each
part done is a line on stderr.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "warmup",
        help="compile the integrators and the built-in models' kernels ahead of time",
        description="Compile the model-independent integrators (once per installation) and "
        "the kernels of the built-in models into the kernel cache "
        "($BONDLEG_CACHE_DIR, else ~/.cache/bondleg).",
    )
    p.add_argument("--no-models", action="store_true",
                   help="only the integrators, not the built-in models' kernels")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys
    import time

    from codegen import cache
    from codegen.warmup import warmup as warmup_integrators

    def say(line):  # progress on stderr, the summary on stdout
        print(line, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    say(f"kernel cache: {cache.cache_dir()}")
    warmup_integrators(log=lambda line: say(f"  integrators, {line}"))
    if not args.no_models:
        from bondleg.models import list_models
        from bondleg.runtime import get_model
        from codegen import compile_model

        for name, _ in list_models():
            t1 = time.perf_counter()
            model = compile_model(get_model(name))
            model.warm()
            how = "loaded" if model.cache_hit else "compiled"
            say(f"  model {name}: {how} in {time.perf_counter() - t1:.1f} s")
    print(f"warm-up done in {time.perf_counter() - t0:.1f} s")
    return 0
