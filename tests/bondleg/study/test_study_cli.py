"""`bondleg study` end to end on one case and phase: every file, the schema, resume."""

import json

import pytest

from bondleg.cli import main
from bondleg.study import validate_summary

FILES = ["table4.csv", "table4.md", "ranking_stance_case3.csv", "equivalents.md", "claims.md",
         "study.json", "fig4_step.png", "fig6_stance_levels.png", "fig9_stance_level6_graph.png",
         "fig11_slip.png", "report.html"]


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    assert main(["study", "--cases", "3", "--phases", "stance", "--out", str(out), "--quiet",
                 "--no-sensitivity", "--html"]) == 0
    return out


def test_report_html_in_a_browser(study_dir):
    """report.html in headless Chromium: no console error, every image drawn with a size,
    the claims table with its ten rows, nothing fetched from elsewhere."""
    from tests import browser

    html = (study_dir / "report.html").read_text(encoding="utf-8")
    assert "http://" not in html and "https://" not in html  # self-contained
    data = json.loads((study_dir / "study.json").read_text())
    with browser.page(study_dir / "report.html") as (pg, errors):
        imgs = pg.eval_on_selector_all(
            "img", "els => els.map(e => [e.complete, e.naturalWidth, e.naturalHeight, "
            "e.getBoundingClientRect().width, e.getBoundingClientRect().height])")
        rows = pg.eval_on_selector_all("#claims tbody tr", "els => els.map(e => e.innerText)")
        text = pg.inner_text("body")
        pg.screenshot(path=str(study_dir / "report_screenshot.png"), full_page=False)
    assert errors == []
    assert len(imgs) == len(data["figures"]) >= 4
    for complete, nw, nh, w, h in imgs:
        assert complete and nw > 100 and nh > 100 and w > 0 and h > 0
    assert len(rows) == 10
    for c, row in zip(data["claims"], rows):
        assert row.startswith(str(c["id"]))
    assert "Table 4" in text and "Equivalent mechanisms" in text


def test_every_file_written(study_dir):
    import os

    umask = os.umask(0o022)
    os.umask(umask)
    for name in FILES:
        assert (study_dir / name).exists(), name
        assert (study_dir / name).stat().st_size > 100, name
        # ordinary files a user shares: the mode open() gives (the atomic writer's temporary
        # file starts 0600)
        assert (study_dir / name).stat().st_mode & 0o777 == 0o666 & ~umask, name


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
    assert "reused" in out
    data = json.loads((study_dir / "study.json").read_text())
    assert "step1_stance_case3" in data["parts"]["reused"] and not data["parts"]["computed"]


def _summary(out):
    d = json.loads((out / "study.json").read_text())
    return d["table4"], d["claims"], d["equivalents"]


def _run(out, *extra):
    assert main(["study", "--cases", *extra, "--phases", "stance", "--out", str(out), "--quiet",
                 "--no-sensitivity", "--no-reduced"]) == 0
    return json.loads((out / "study.json").read_text())


def test_resumed_equals_fresh_and_corrupt_parts_are_recomputed(tmp_path):
    fresh = _run(tmp_path / "a", "3")
    parts = tmp_path / "a" / ".parts"
    # corrupt parts of every kind the issue names: a JSON list, invalid UTF-8, a null value,
    # a directory in place of a file
    (parts / "step1_stance_case3.json").write_text("[1, 2]")
    (parts / "slip_case3.json").write_bytes(b"\xff\xfe not utf-8")
    step2 = parts / "step2_stance_case3_level6.json"
    step2.write_text(json.dumps({"key": json.loads(step2.read_text())["key"], "value": None}))
    (parts / "step2_stance_case3_level0.json").unlink()
    (parts / "step2_stance_case3_level0.json").mkdir()
    resumed = _run(tmp_path / "a", "3")
    assert set(resumed["parts"]["rejected"]) == {
        "step1_stance_case3", "slip_case3", "step2_stance_case3_level6", "step2_stance_case3_level0"}
    assert _summary(tmp_path / "a") == (fresh["table4"], fresh["claims"], fresh["equivalents"])


def test_changed_case_file_is_recomputed(tmp_path):
    import shutil

    from leg_models.parameters import case_path

    case = tmp_path / "heavy.json"
    shutil.copy(case_path(3), case)
    first = _run(tmp_path / "s", str(case))
    assert first["cases"][0]["label"] == "case3" or first["cases"][0]["source"] == str(case)
    data = json.loads(case.read_text())
    data["masses"]["m2_kg"] = 3.0
    case.write_text(json.dumps(data))
    second = _run(tmp_path / "s", str(case))
    assert "step1_stance_case3" in second["parts"]["computed"]
    assert first["table4"] != second["table4"]  # the heavier tibia changes the sweep


def test_bad_case_is_a_clear_error(tmp_path, capsys):
    assert main(["study", "--cases", "4", "--out", str(tmp_path), "--quiet"]) == 2
    assert "`--cases`: '4': model 'linkage-leg' has no parameter set '4'" in capsys.readouterr().err


def test_empty_case_list_is_an_error(tmp_path, capsys):
    assert main(["study", "--cases", "", "--out", str(tmp_path), "--quiet"]) == 2
    assert "the case list is empty" in capsys.readouterr().err


def test_out_that_is_a_file_is_an_error(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["study", "--cases", "3", "--out", str(f), "--quiet"]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err


def test_claims_without_evidence_are_not_evaluated(study_dir):
    data = json.loads((study_dir / "study.json").read_text())
    by_id = {c["id"]: c for c in data["claims"]}
    # a stance-only study has no swing simulation: the swing claims are not evaluated
    for cid in (2, 3, 4, 7, 8):
        assert by_id[cid]["holds"] is None, by_id[cid]
