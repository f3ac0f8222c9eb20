"""The registry of built-in example models: name -> builder.

``list_models()`` gives ``(name, description)`` pairs; ``get_graph(name)`` the
bond graph; ``get_model(name)`` its derived system (``M xdot = F``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from bondgraph import examples
from bondgraph.errors import ModelError

__all__ = ["ModelEntry", "list_models", "get_graph", "get_model", "MODELS"]


@dataclass(frozen=True)
class ModelEntry:
    name: str
    description: str
    build: Callable
    simplify: bool = False  # simplify M and F for display (small models only)


def _double_pendulum():
    from leg_models.double_pendulum import double_pendulum

    return double_pendulum()


def _linkage_leg():
    from leg_models.linkage_leg import build

    return build()


def _slip():
    from leg_models.slip import build_slip

    return build_slip()


MODELS = {
    e.name: e
    for e in (
        ModelEntry("msd", "mass-spring-damper driven by a force", examples.msd, True),
        ModelEntry("rlc", "series RLC circuit driven by a voltage", examples.rlc, True),
        ModelEntry("pendulum", "point-mass pendulum from MTFs on an integrated angle", examples.pendulum, True),
        ModelEntry("two-masses", "two inertias on one 1-junction (derivative causality)", examples.two_masses, True),
        ModelEntry("r-loop", "Se -> 1{R1} -> 0{R2} -> 1{R3, C}: an algebraic loop", examples.r_loop, True),
        ModelEntry("double-pendulum", "two planar rigid bodies, pinned (dependent translations)", _double_pendulum, False),
        ModelEntry("slip", "spring-loaded inverted pendulum in stance (point mass, massless leg spring)", _slip, True),
        ModelEntry("linkage-leg", "the Linkage Leg: five rigid bodies, closed four-bar, knee spring, toe-ground model", _linkage_leg, False),
    )
}


def list_models() -> list:
    """``[(name, description), ...]`` of the built-in models."""
    return [(e.name, e.description) for e in MODELS.values()]


def _entry(name: str) -> ModelEntry:
    if name not in MODELS:
        import difflib

        close = difflib.get_close_matches(name, list(MODELS), n=2)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        raise ModelError(
            f"no built-in model {name!r}{hint}; `bondleg models` lists them: {', '.join(MODELS)}"
        )
    return MODELS[name]


def get_graph(name: str):
    """The bond graph of a built-in model."""
    return _entry(name).build()


def get_model(name: str, simplify: bool | None = None):
    """The derived system of a built-in model."""
    from bondgraph import derive

    e = _entry(name)
    return derive(e.build(), simplify=e.simplify if simplify is None else simplify)
