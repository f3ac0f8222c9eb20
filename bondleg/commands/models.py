"""``bondleg models``: list the built-in models."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("models", help="list the built-in models")
    p.set_defaults(func=run)


def run(args) -> int:
    from bondleg.models import list_models

    rows = list_models()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0
