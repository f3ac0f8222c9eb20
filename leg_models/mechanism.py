"""Compatibility: the planar mechanisms moved to :mod:`mechanisms.mechanism`.

``from leg_models.mechanism import Mechanism, Body, Joint, ...`` keeps working; new code
imports from :mod:`mechanisms.mechanism`.
"""

from __future__ import annotations

from mechanisms.mechanism import (
    Assembly,
    Body,
    Contact,
    Damper,
    Event,
    Force,
    InconsistentInitialState,
    InitialState,
    Joint,
    Mechanism,
    Parameter,
    Spring,
    SpringLeg,
    Torque,
    UnilateralContact,
)

__all__ = ["Body", "Joint", "Spring", "Damper", "Torque", "Force", "Contact",
           "UnilateralContact", "SpringLeg", "InitialState", "Event", "Parameter", "Mechanism",
           "Assembly", "InconsistentInitialState"]
