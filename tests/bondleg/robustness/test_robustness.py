"""The robustness study: ranges file, draws of the three cases, claims per set, statistics."""

import copy
import dataclasses
import json

import numpy as np
import pytest

from bondgraph.errors import ModelError
from bondleg.robustness import RobustnessConfig, load_ranges, run_robustness
from bondleg.robustness.core import cases_for, evaluate_set
from bondleg.robustness.report import wilson
from leg_models.parameters import load_case

NOMINAL = dict(a1=0.45, a2=0.2, a4=0.56, a5=0.5, x3=0.35, mrobot=10.0, k_knee=38.4,
               k_ground=1e4, c_ground=100.0, kp=49.0, kd=5.6, **{
                   "case1.m1": 0.8, "case1.m2": 0.6, "case1.m3": 0.3, "case1.m4": 0.1,
                   "case2.m1": 0.8, "case2.m2": 0.4, "case2.m4": 0.1, "case3.m1": 0.5,
                   "case3.m4": 0.1})


@pytest.fixture(scope="module")
def ranges():
    return load_ranges()


def _nominal(r):
    return np.array([NOMINAL[n] for n in r.names])


def test_wilson_against_textbook_values():
    # Wilson score intervals at 95 %: 0/10 -> [0, 0.2775], 5/10 -> [0.2366, 0.7634]
    p, lo, hi = wilson(0, 10)
    assert p == 0 and lo == 0 and abs(hi - 0.27753) < 1e-5
    p, lo, hi = wilson(5, 10)
    assert abs(lo - 0.23659) < 1e-5 and abs(hi - 0.76341) < 1e-5


def test_shipped_ranges_keep_each_cases_ordering(ranges):
    assert set(NOMINAL) == set(ranges.names)
    assert all(w for w in ranges.why)
    X = np.vstack([ranges.low, ranges.high, _nominal(ranges)])
    for x in X:
        v = ranges.values(x)
        assert v["case2.m3"] == v["case2.m2"] and v["case3.m2"] == v["case3.m3"] == v["case3.m1"]
    # every ordering holds at the worst corner: the lightest heavier vs the heaviest lighter
    lo = ranges.values(ranges.low)
    hi = ranges.values(ranges.high)
    for a, b in ranges.orders:
        assert lo[a] > hi[b]


def test_nominal_draw_is_the_shipped_cases(ranges):
    cases = cases_for(ranges, _nominal(ranges))
    skip = {"name", "path", "provenance", "stance_toe_from_hip", "stance_touchdown_residual"}
    for case in cases:
        ship = load_case(case.label)
        for f in dataclasses.fields(ship):
            if f.name in skip:
                continue
            a, b = getattr(case.lp, f.name), getattr(ship, f.name)
            assert np.allclose(a, b, rtol=1e-9, atol=1e-12), (case.label, f.name, a, b)


def test_bad_ranges_files(tmp_path, ranges):
    import tomllib

    from bondleg.robustness.core import DEFAULT_RANGES

    base = tomllib.loads(DEFAULT_RANGES.read_text())

    def write(mut):
        d = copy.deepcopy(base)
        mut(d)
        lines = [f'format = "{d["format"]}"']
        for sec in ("parameter", "tie", "order"):
            for e in d.get(sec, []):
                lines.append(f"[[{sec}]]")
                lines += [f"{k} = {json.dumps(v)}" for k, v in e.items()]
        p = tmp_path / "r.toml"
        p.write_text("\n".join(lines) + "\n")
        return p

    load_ranges(write(lambda d: None))  # the round trip reads
    with pytest.raises(ModelError, match="parameter `a9`: unknown"):
        load_ranges(write(lambda d: d["parameter"].append(
            {"name": "a9", "low": 0.1, "high": 0.2, "why": "x"})))
    with pytest.raises(ModelError, match="`x3`: the range .* is empty"):
        load_ranges(write(lambda d: d["parameter"][4].update(low=0.5, high=0.4)))
    with pytest.raises(ModelError, match="order `case1.m1` > `case1.m2`: not guaranteed"):
        load_ranges(write(lambda d: d["parameter"][6].update(low=0.6)))
    with pytest.raises(ModelError, match="give a `why`"):
        load_ranges(write(lambda d: d["parameter"][0].update(why="")))


def test_nominal_claims_are_the_studys(ranges):
    # the study on the shipped cases (README): claims 1 and 5 hold, 2, 3 and 4 do not
    e = evaluate_set(ranges, _nominal(ranges), RobustnessConfig())
    assert e["ok"] and e["n_simulations"] >= 762
    assert e["holds"] == {"1": True, "2": False, "3": False, "4": False, "5": True}
    for c in ("1", "3", "4", "5"):
        assert (e["margins"][c] > 0) == e["holds"][c]
    # the study's Table 4 (README), case 3: swing level 4 keeps {m2, m3}, level 5 keeps {m3}
    assert set(e["best"]["swing_case3_4"]) == {"m1", "m4", "I3", "I4"}
    assert set(e["best"]["swing_case3_5"]) == {"m1", "m2", "m4", "I3", "I4"}


def test_run_writes_the_report_and_resumes(tmp_path):
    cfg = RobustnessConfig(n=2, seed=7)
    a = run_robustness(cfg, tmp_path)
    for f in ("robustness.md", "robustness.json", "robustness_sets.csv", "robustness.png"):
        assert (tmp_path / f).is_file()
    assert a["n_evaluated"] == 2 and [c["decided"] for c in a["claims"]] == [2] * 5
    md = (tmp_path / "robustness.md").read_text()
    assert "| `x3` | 0.35 | 0.5 |" in md and "Table 4 pattern" in md
    again = run_robustness(cfg, tmp_path)
    assert again["n_resumed"] == 2 and again["claims"] == a["claims"]


@pytest.mark.slow  # a LocalCluster loading the Linkage Leg in two workers, 6 sets: ~1 min
def test_run_in_process_equals_dask(tmp_path):
    from reduction.executors import DaskExecutor

    cfg = RobustnessConfig(n=3, seed=7)
    a = run_robustness(cfg, tmp_path / "a")
    with DaskExecutor(workers=2) as ex:
        b = run_robustness(cfg, tmp_path / "b", executor=ex)

    def stored(d):
        return [json.loads(p.read_text())["value"]
                for p in sorted((d / ".robustness_parts").glob("set_*.json"))]

    assert stored(tmp_path / "a") == stored(tmp_path / "b") and len(stored(tmp_path / "a")) == 3
    assert a["claims"] == b["claims"]


def test_cli_errors(tmp_path, capsys):
    from bondleg.cli import main

    assert main(["robustness", "--n", "0", "--out", str(tmp_path)]) == 2
    assert "draw at least one" in capsys.readouterr().err
    assert main(["robustness", "--phases", "flight", "--out", str(tmp_path)]) == 2
    assert "use swing, stance" in capsys.readouterr().err
    bad = tmp_path / "r.toml"
    bad.write_text('format = "bondleg.robustness_ranges/1"\n[[parameter]]\nname = "m9"\n')
    assert main(["robustness", "--ranges", str(bad), "--out", str(tmp_path)]) == 2
    assert "parameter `m9`: unknown" in capsys.readouterr().err
