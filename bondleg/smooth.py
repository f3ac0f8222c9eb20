"""The check the derivative tools share: they run one smooth phase, not a hybrid phase or a
phase sequence (their modes and transitions are :mod:`bondleg.gait`'s business)."""

from __future__ import annotations

from bondgraph.errors import ModelError

__all__ = ["smooth_phase"]


def smooth_phase(model, phase, what: str):
    """The phase `phase` of `model`, or a ModelError when it is a hybrid phase or a phase
    sequence (`what` does not cross their modes)."""
    from bondgraph.model import Hybrid, PhaseSequence

    ph = model.spec.phase(phase)
    if isinstance(ph, (Hybrid, PhaseSequence)):
        kind = "a hybrid phase" if isinstance(ph, Hybrid) else "a phase sequence"
        others = [n for n, q in model.spec.phases.items()
                  if not isinstance(q, (Hybrid, PhaseSequence))]
        raise ModelError(f"phase {ph.name!r} of {model.name!r} is {kind}; {what} one smooth "
                         "phase at a time: "
                         + (f"give --phase {' or '.join(others)}" if others else
                            "this model has none (only its modes, which a hybrid run switches)"))
    return ph
