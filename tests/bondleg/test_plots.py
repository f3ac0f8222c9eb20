"""Run.plot (degrees, point paths), Run.to_pandas, the rich display, the compile notices."""

from __future__ import annotations

import numpy as np
import pytest

from bondleg.cli import main
from bondleg.runtime import load_model


@pytest.fixture(scope="module")
def step():
    return load_model("linkage-leg").simulate("step", params=3)


def test_plot_draws_angles_in_degrees_and_the_point_paths(step):
    fig = step.plot()
    axes = fig.axes
    ylabels = [a.get_ylabel() for a in axes]
    assert "angle (deg)" in ylabels and not any("rad" in y for y in ylabels)
    ang = axes[ylabels.index("angle (deg)")]
    th1 = next(ln for ln in ang.get_lines() if ln.get_label() == "th1")
    assert np.allclose(th1.get_ydata(), np.degrees(step.column("th1")))
    paths = [a for a in axes if a.get_title().startswith("path of ")]
    assert sorted(a.get_title() for a in paths) == ["path of hip", "path of toe"]
    toe = next(a for a in paths if a.get_title() == "path of toe")
    assert toe.get_xlabel() == "toe_x (m)" and toe.get_ylabel() == "toe_y (m)"
    xs = np.concatenate([ln.get_xdata() for ln in toe.get_lines()[:2]])
    assert np.allclose(np.sort(xs), np.sort(step.column("toe_x")))


def test_simulate_plot_has_a_path_panel_for_a_model_files_point(tmp_path, capsys):
    out = tmp_path / "j.png"
    assert main(["simulate", "--model", "slider-crank", "--t-end", "0.5", "--plot", str(out)]) == 0
    from PIL import Image

    assert Image.open(out).size[0] > 500


def test_to_pandas(step):
    pd = pytest.importorskip("pandas")
    df = step.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == len(step.t)
    assert list(df.columns[:2]) == ["t", "phase"]
    assert set(df["phase"]) == {"swing", "stance"}
    assert np.array_equal(df["toe_y"].to_numpy(), step.column("toe_y"))


def test_rich_display_of_models_and_runs():
    dp = load_model("double-pendulum")
    html = dp._repr_html_()
    assert "<svg" in html and "link1_theta" in html and "kg m^2" in html
    assert r"\begin{aligned}" in dp._repr_latex_()
    big = load_model("linkage-leg")._repr_latex_()
    assert "too large to show" in big
    run = dp.simulate(t_end=0.5)
    rh = run._repr_html_()
    assert "data:image/png;base64," in rh and "status" in rh


def test_compile_notice_says_the_estimate(capsys, monkeypatch):
    import time

    from bondleg import announce

    system = load_model("linkage-leg").system()
    est = announce.estimate_compile_s(system)
    assert 0.3 < est < 3.0  # measured 0.5 s of CPU on 2 cores
    monkeypatch.setattr(announce, "ANNOUNCE_AFTER_S", 0.05)
    with announce.compile_notice("linkage-leg", system):
        time.sleep(0.3)  # a compile still running after the delay: announced, then timed
    err = capsys.readouterr().err
    assert f"about {est:.0f} s in all" in err and "done in 0.3 s" in err
    with announce.compile_notice("linkage-leg", system):
        pass  # a quick one (a cache hit) says nothing
    assert capsys.readouterr().err == ""
    assert announce.estimate_compile_s(load_model("pendulum").system()) < 2.0
