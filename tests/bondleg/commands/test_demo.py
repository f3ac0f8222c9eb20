"""``bondleg demo`` (what ``make demo`` runs): the study on the defaults, with every flag the
study command defines (a namespace built by hand once lacked ``html`` and the demo failed)."""

from __future__ import annotations

import pytest

from bondleg.cli import build_parser, main
from bondleg.commands import demo, study


def test_demo_passes_the_study_every_flag_it_reads(monkeypatch, tmp_path):
    seen = {}

    def fake_run(ns):
        seen["ns"] = ns
        return 0

    monkeypatch.setattr(study, "run", fake_run)
    assert main(["demo", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    want = build_parser().parse_args(["study", "--out", str(tmp_path / "r"), "--html",
                                      "--quiet"])
    assert vars(seen["ns"]) == vars(want)
    assert seen["ns"].html and seen["ns"].cases == "1,2,3"


@pytest.mark.slow
def test_demo_writes_the_study(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    for name in ("table4.md", "claims.md", "study.json", "report.html", "fig4_step.png"):
        assert (out / name).stat().st_size > 0, name
    assert "report.html" in capsys.readouterr().out
    assert demo.study_args(str(out)).out == str(out)
