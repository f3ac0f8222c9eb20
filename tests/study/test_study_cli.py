"""`bondleg study` end to end on one case and phase: every file, the schema, resume."""

import json

import pytest

from bondleg.cli import main
from bondleg.study import validate_summary

FILES = ["table4.csv", "table4.md", "ranking_stance_case3.csv", "equivalents.md", "claims.md",
         "study.json", "fig4_step.png", "fig6_stance_levels.png", "fig9_stance_level6_graph.png",
         "fig11_slip.png"]


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    assert main(["study", "--cases", "3", "--phases", "stance", "--out", str(out), "--quiet",
                 "--no-sensitivity"]) == 0
    return out


def test_every_file_written(study_dir):
    for name in FILES:
        assert (study_dir / name).exists(), name
        assert (study_dir / name).stat().st_size > 100, name


def test_study_json_schema_and_content(study_dir):
    data = json.loads((study_dir / "study.json").read_text())
    validate_summary(data)
    rows = data["table4"]
    assert len(rows) == 7 and {r["level"] for r in rows} == set(range(7))
    assert rows[0]["removed"] == [] and rows[0]["cost"] == 0
    assert all(r["cost"] is not None and r["cost"] == r["cost"] for r in rows)  # never NaN
    assert all("mrobot" not in r["removed"] for r in rows)
    # the sweep ran the 127 subsets of levels 0..6 (plus any stiff retries)
    assert data["timings"]["step1_simulations"] >= 127
    assert all(isinstance(c["holds"], (bool, type(None))) for c in data["claims"])
    assert {c["id"] for c in data["claims"]} >= {1, 5, 6, 9, 10}
    slip = data["equivalents"]["slip"]["case3"]
    assert slip["derived"]["max_diff_m"] < 0.05


def test_table4_csv_matches_json(study_dir):
    import csv

    data = json.loads((study_dir / "study.json").read_text())
    with open(study_dir / "table4.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(data["table4"])
    for a, b in zip(rows, data["table4"]):
        assert int(a["level"]) == b["level"] and a["removed"] == " ".join(b["removed"] or [])


def test_resume_reuses_finished_parts(study_dir, capsys):
    assert main(["study", "--cases", "3", "--phases", "stance", "--out", str(study_dir), "--quiet",
                 "--no-sensitivity"]) == 0
    out = capsys.readouterr().out
    assert "resumed" in out
    data = json.loads((study_dir / "study.json").read_text())
    assert "step1_stance_case3" in data["resumed_parts"]


def test_bad_case_is_a_clear_error(tmp_path, capsys):
    assert main(["study", "--cases", "4", "--out", str(tmp_path), "--quiet"]) == 2
    assert "`--cases`: 4 is not a case" in capsys.readouterr().err
