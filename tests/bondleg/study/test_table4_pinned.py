"""Pinned step-1 results of the study: the best subset per level (Table 4) for the three shipped
cases and both phases.

The rows are what the shipped reconstruction gives (documented in README "Findings" and
docs/reconstruction.md); they are pinned so that a change in the leg, the sweep or the
integrator that changes a study conclusion fails here, not silently in a report. For case 3,
tests/leg_models/test_leg_sweep.py checks every subset's cost against the independent
reference of the leg (tests/reference/leg_mechanics.py, Kane's method in
sympy.physics.mechanics).
"""

import pytest

from bondleg.study import StudyConfig, step1
from bondleg.study.setup import resolve_cases

SWING_13 = {1: {"I4"}, 2: {"m4", "I3"}, 3: {"m4", "I3", "I4"}, 4: {"m1", "m4", "I3", "I4"},
            5: {"m1", "m2", "m4", "I3", "I4"}, 6: {"m1", "m2", "m3", "m4", "I3", "I4"}}
SWING_2 = {**SWING_13, 4: {"m1", "m2", "m4", "I4"}}
STANCE = {1: {"I4"}, 2: {"I3", "I4"}, 3: {"m4", "I3", "I4"}, 4: {"m3", "m4", "I3", "I4"},
          5: {"m2", "m3", "m4", "I3", "I4"}, 6: {"m1", "m2", "m3", "m4", "I3", "I4"}}
EXPECTED = {("swing", "case1"): SWING_13, ("swing", "case2"): SWING_2,
            ("swing", "case3"): SWING_13, ("stance", "case1"): STANCE,
            ("stance", "case2"): STANCE, ("stance", "case3"): STANCE}


@pytest.fixture(scope="module")
def cases():
    cfg = StudyConfig()
    return {c.label: c for c in resolve_cases(cfg)}, cfg


@pytest.mark.parametrize("phase, label", sorted(EXPECTED))
def test_table4_rows(cases, phase, label):
    by_label, cfg = cases
    res = step1.run(by_label[label], phase, cfg)
    rows = step1.summary(res, by_label[label], phase)["rows"]
    got = {r["level"]: set(r["removed"]) for r in rows if r["level"] > 0}
    assert got == EXPECTED[(phase, label)]
    # level 0 is the full leg (cost 0), every level has a successful subset, and the robot
    # body is never among the removed
    costs = [r["cost"] for r in sorted(rows, key=lambda r: r["level"])]
    assert costs[0] == 0.0
    assert all(c is not None and c >= 0 for c in costs)
    assert all("mrobot" not in r["removed"] for r in rows)
