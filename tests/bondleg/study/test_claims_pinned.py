"""The paper's ten claims on the shipped reconstruction, pinned (the whole study, minus the
sensitivity re-check: about two minutes with the leg compiled, so `slow`).

Which claims hold is the project's headline result (README "What the reproduction finds",
results/claims.md); a change in the leg, the sweep, step 2 or the equivalent mechanisms that
flips a verdict fails here. The verdicts are not tuned: they are what the reconstruction gives.
"""

import pytest

from bondleg.study import StudyConfig, run_study

HOLD = {1, 5, 6, 9}
NOT_HOLD = {2, 3, 4, 7, 8, 10}


@pytest.mark.slow
def test_claim_verdicts(tmp_path):
    s = run_study(StudyConfig(out=str(tmp_path), sensitivity=False))
    verdicts = {c["id"]: c["holds"] for c in s["claims"]}
    assert set(verdicts) == HOLD | NOT_HOLD
    # every claim decided on evidence (none "not evaluated")
    assert all(v is not None for v in verdicts.values()), verdicts
    assert {i for i, v in verdicts.items() if v} == HOLD, verdicts
    assert (tmp_path / "claims.md").read_text().count("**holds") == len(HOLD)
