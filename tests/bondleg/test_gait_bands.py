"""Seyfarth's result with ``bondleg gait``: stable running only in a narrow band of the angle of
attack, which moves to steeper angles as the leg stiffens (slow: continuations and a map).

Reference edges (deg) from tests/reference/slip_runner.py ``stable_band`` (saddle-node by
``brentq`` on the minimum of ``P(y) - y``, period doubling by ``brentq`` on ``P'(y*) + 1``, scipy
``solve_ivp`` at 1e-12): k = 15 kN/m 62.68074-65.36731, 20 kN/m 66.30550-68.85360, 30 kN/m
70.53382-72.87769; the test at 20 kN/m recomputes them.
"""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest

from bondleg.cli import main
from tests.reference import slip_runner as ref

SLIP = "slip-runner"
DEG = math.pi / 180.0
BANDS = {15000.0: (62.68074, 65.36731), 20000.0: (66.30550, 68.85360),
         30000.0: (70.53382, 72.87769)}
GRIDS = {15000.0: "alpha=1.08:1.16:17", 20000.0: "alpha=1.15:1.21:13",
         30000.0: "alpha=1.22:1.28:13"}


def _band(capsys, k):
    code = main(["gait", "--model", SLIP, "--hold", "energy", "--set", f"k={k:g}", "--vary",
                 GRIDS[k]])
    text = capsys.readouterr().out
    assert code == 0
    m = re.findall(r"stable for alpha in \[([0-9.eE+-]+), ([0-9.eE+-]+)\]", text)
    assert len(m) == 1, text
    return float(m[0][0]) / DEG, float(m[0][1]) / DEG


@pytest.mark.slow
def test_band_at_20_kn_against_the_recomputed_reference(capsys):
    lo_ref, hi_ref = (v / DEG for v in ref.stable_band(20000.0, np.linspace(1.15, 1.21, 7)))
    lo, hi = _band(capsys, 20000.0)
    assert abs(lo - lo_ref) < 0.01 and abs(hi - hi_ref) < 0.01


@pytest.mark.slow
def test_the_band_is_narrow_and_moves_with_stiffness(capsys):
    got = {k: _band(capsys, k) for k in BANDS}
    for k, (lo, hi) in got.items():
        assert abs(lo - BANDS[k][0]) < 0.01 and abs(hi - BANDS[k][1]) < 0.01, (k, lo, hi)
        assert 2.0 < hi - lo < 3.0  # a few degrees wide
    lows = [got[k][0] for k in sorted(got)]
    assert lows == sorted(lows)  # steeper as k grows


@pytest.mark.slow
def test_map_on_workers_equals_the_map_in_process(capsys, tmp_path):
    """A 4 x 5 stability map over (k, alpha) on two worker processes: the same table as in this
    process, bit for bit; its stable cells lie in the reference's bands."""
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["gait", "--model", SLIP, "--hold", "energy", "--vary", "k=15000:30000:4",
              "--vary", "alpha=1.10:1.26:5", "--quiet"]
    assert main([*common, "--out", str(a), "--plot", str(tmp_path / "map.png")]) == 0
    assert main([*common, "--out", str(b), "--workers", "2"]) == 0
    capsys.readouterr()
    ra, rb = (list(csv.DictReader(open(p))) for p in (a, b))
    assert ra == rb and len(ra) == 20
    assert (tmp_path / "map.png").stat().st_size > 10_000
    for r in ra:
        if r["stable"] == "1" and float(r["k"]) in BANDS:
            lo, hi = BANDS[float(r["k"])]
            assert lo - 0.01 < float(r["alpha"]) / DEG < hi + 0.01
