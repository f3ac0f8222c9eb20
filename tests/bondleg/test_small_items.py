"""The smaller items of "see it move": figures, the C simulator's defaults and help, units in
the FMU, the help of `bondleg draw`, and the messages for three common model-file mistakes."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from bondleg.cli import main


def test_fig5_full_leg_is_drawn_bold_on_top():
    from bondleg.study.figures import levels_figure

    t = np.linspace(0, 0.6, 61)
    traj = {str(lv): {"t": t, "th1_deg": np.sin(t) + 0.01 * lv, "th2_deg": np.cos(t),
                      "removed": [f"m{lv}"] * (lv > 0)} for lv in range(7)}
    fig = levels_figure(traj, "swing", "case3", 5)
    for ax in fig.axes:
        lines = ax.get_lines()
        full = [ln for ln in lines if ln.get_label() == "no simplification"]
        assert len(full) == 1
        full = full[0]
        others = [ln for ln in lines if ln is not full]
        assert len(others) == 6
        assert full.get_zorder() > max(ln.get_zorder() for ln in others)
        assert full.get_linewidth() >= 2 * max(ln.get_linewidth() for ln in others)
        assert full.get_color() in ("k", "black", (0, 0, 0, 1))


def test_bond_graph_figures_are_readable_at_their_resolution():
    from bondleg.draw import draw_bond_graph
    from bondleg.study.figures import GRAPH_DPI, MIN_TEXT_PX
    from leg_models import linkage_leg as LL

    fig = draw_bond_graph(LL.build(), causality=False)
    sizes = [t.get_fontsize() for ax in fig.axes for t in ax.texts if t.get_text().strip()]
    assert len(sizes) > 100
    assert min(sizes) * GRAPH_DPI / 72 >= MIN_TEXT_PX  # was 4.5 pt at 110 dpi: 7 px


@pytest.fixture(scope="module")
def fourbar_sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("fourbar_sim")
    assert main(["compile", "--model", "fourbar", "--emit", "c", "--with-integrator",
                 "--out", str(out)]) == 0
    return out / "fourbar_sim"


def test_c_simulator_defaults_are_those_of_bondleg_simulate(fourbar_sim, tmp_path):
    c_csv, py_csv = tmp_path / "c.csv", tmp_path / "py.csv"
    proc = subprocess.run([str(fourbar_sim), "--t-end", "2", "--out", str(c_csv)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert main(["simulate", "--model", "fourbar", "--t-end", "2", "--out", str(py_csv)]) == 0
    c = np.loadtxt(c_csv, delimiter=",", skiprows=1)
    py = np.loadtxt(py_csv, delimiter=",", skiprows=1)
    assert c.shape == py.shape
    # the model's tolerances (1e-8, 1e-10) on both sides: measured 4.4e-11 apart; with the C
    # simulator's old default of 1e-6 the same run was 6.6e-6 apart
    assert np.abs(c - py).max() <= 1e-9


def test_c_simulator_help_counts_the_models_own_events(fourbar_sim):
    h = subprocess.run([str(fourbar_sim), "--help"], capture_output=True, text=True)
    assert h.returncode == 0
    assert "0 events (and 2 singularity indicators of its closed loops" in h.stdout
    assert "default tolerances: --rtol 1e-08 --atol 1e-10" in h.stdout


def test_draw_help_says_it_draws_model_files_too(capsys):
    assert main(["draw", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "a built-in model's bond graph" not in text
    assert "a model file" in text


def test_fmu_gives_units_of_derived_body_parameters(tmp_path):
    fmpy = pytest.importorskip("fmpy")
    assert main(["compile", "--model", "fourbar", "--emit", "fmu", "--out", str(tmp_path)]) == 0
    md = fmpy.read_model_description(str(next(tmp_path.glob("*.fmu"))))
    unit = {v.name: v.unit for v in md.modelVariables}
    assert unit["crank_m"] == "kg" and unit["rocker_m"] == "kg"
    assert unit["crank_J"] == "kg m^2" and unit["g"] == "m/s^2"


BASE = """name = "t"
ground = { A = [0, 0] }
joints = [{ a = "ground.A", b = "crank.A" }]
[bodies]
crank = { mass = 0.5, inertia = "slender", points = { A = [0, 0], B = [0.10, 0] } }
"""


@pytest.mark.parametrize("text, words", [
    (BASE.replace("B = [0.10, 0]", "B = [0.10]"),
     ["t.toml:5:", "`bodies.crank.points.B`", "expected a pair [x, y]", "array of 1 value [0.1]"]),
    (BASE.replace("mass = 0.5", 'mass = "0.6 kg"'),
     ["t.toml:5:", "`bodies.crank.mass`", "SI units", "write 0.6 without the unit"]),
    (BASE.replace('inertia = "slender", ', 'inertia = "slender",\n          '),
     ["t.toml:5:", "line 5 opens an inline table", "must be written on one line", "[bodies.NAME]"]),
])
def test_model_file_messages(tmp_path, capsys, text, words):
    path = tmp_path / "t.toml"
    path.write_text(text)
    assert main(["equations", "--model", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)


def test_joint_reaction_force_of_a_released_bar(tmp_path):
    """A slender bar pinned at one end, released horizontal from rest: the pin pushes up with
    m g / 4 (the textbook result: the centre falls with 3 g / 4) and not sideways."""
    from bondleg.runtime import load_model

    path = tmp_path / "bar.toml"
    path.write_text('name = "bar"\nground = { A = [0, 0] }\n'
                    'joints = [{ a = "ground.A", b = "bar.A" }]\n[bodies]\n'
                    'bar = { mass = 2.0, inertia = "slender", points = { A = [0, 0], '
                    'B = [0.5, 0] } }\n[initial.default]\nbar_theta = 0.0\nbar_omega = 0.0\n')
    run = load_model(str(path)).simulate(t_end=0.01, outputs="all")
    m, g = 2.0, run.values["g"]
    assert abs(run.column("e_A_pin_y")[0] - m * g / 4) < 1e-12
    assert abs(run.column("e_A_pin_x")[0]) < 1e-12
