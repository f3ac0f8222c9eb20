"""`bondleg draw` and :func:`bondleg.draw.draw_bond_graph`.

What is checked: the files are written and non-trivial, the SVG keeps every element label
as text, one half-arrow and one causal stroke is drawn per bond and each stroke sits at the
end that receives effort, grey bonds are grey, and bad arguments are named in the error.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from bondgraph import assign_causality
from bondgraph.errors import ModelError
from bondleg.cli import main
from bondleg.draw import _GREY, LAYOUTS, draw_bond_graph, element_label, save_figure
from bondleg.models import get_graph, list_models

SVG = "{http://www.w3.org/2000/svg}"


def svg_texts(path) -> list:
    root = ET.parse(path).getroot()
    return ["".join(t.itertext()).strip() for t in root.iter(f"{SVG}text")]


@pytest.mark.parametrize("name", ["msd", "double-pendulum"])
def test_cli_writes_png_and_svg_with_every_label(name, tmp_path, capsys):
    png, svg = tmp_path / "g.png", tmp_path / "g.svg"
    assert main(["draw", "--model", name, "--out", str(png)]) == 0
    assert main(["draw", "--model", name, "--out", str(svg)]) == 0
    out = capsys.readouterr().out
    fg = get_graph(name).freeze()
    assert f"{fg.n_bonds} causal strokes" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 15_000
    texts = svg_texts(svg)
    assert svg.stat().st_size > 10_000
    for el in fg.elements:
        if el.is_junction:
            assert el.name in texts and el.kind in texts, el.name
        else:
            assert element_label(el) in texts, element_label(el)


@pytest.mark.parametrize("name", ["msd", "double-pendulum"])
def test_one_arrow_and_one_stroke_per_bond_at_the_effort_end(name):
    fg = get_graph(name).freeze()
    fig = draw_bond_graph(fg)
    c = fig.bondleg_counts
    assert c["bonds"] == fg.n_bonds and c["elements"] == fg.n_elements
    assert c["causal_strokes"] == fg.n_bonds == c["half_arrows"]
    assert len(fig.bondleg_artists) == fg.n_bonds
    caus = assign_causality(fg)
    for b, (_t, h) in enumerate(fg.bonds):
        art = fig.bondleg_artists[b]
        xs, ys = art["bond"].get_data()
        tail, head = np.array([xs[0], ys[0]]), np.array([xs[1], ys[1]])
        sx, sy = art["stroke"].get_data()
        mid = np.array([np.mean(sx), np.mean(sy)])
        want = head if caus.effort_in[b] == h else tail
        other = tail if caus.effort_in[b] == h else head
        assert np.hypot(*(mid - want)) < 1e-9 < np.hypot(*(mid - other)), fg.bond_label(b)
        # the half-arrow starts at the head and its barb lies on one side of the bond
        ax_, ay_ = art["arrow"].get_data()
        assert np.allclose([ax_[0], ay_[0]], head)
        u = head - tail
        barb = np.array([ax_[1], ay_[1]]) - head
        assert barb @ u < 0 and abs(u[0] * barb[1] - u[1] * barb[0]) > 0


def test_no_causality_draws_no_strokes(tmp_path, capsys):
    fig = draw_bond_graph(get_graph("msd"), causality=False)
    assert fig.bondleg_counts["causal_strokes"] == 0
    assert all(a["stroke"] is None for a in fig.bondleg_artists.values())
    assert main(["draw", "--model", "msd", "--out", str(tmp_path / "g.png"), "--no-causality"]) == 0
    assert "0 causal strokes" in capsys.readouterr().out


def test_grey_bonds_are_grey_and_their_elements_too():
    fg = get_graph("double-pendulum").freeze()
    grey = {"link2.mx", "link2.my", "link2.gravity", 27}  # names and an index (link2.J)
    fig = draw_bond_graph(fg, grey=grey)
    idx = {n: i for i, n in enumerate(fg.bond_names)}
    grey_idx = {idx["link2.mx"], idx["link2.my"], idx["link2.gravity"], 27}
    assert fig.bondleg_counts["grey_bonds"] == 4
    for b, art in fig.bondleg_artists.items():
        colours = {art[k].get_color() for k in ("bond", "arrow", "stroke")}
        assert colours == ({_GREY} if b in grey_idx else {"#111111"}), fg.bond_label(b)
    # a one-port all of whose bonds are grey is greyed; a junction with black bonds is not
    assert fig.bondleg_labels["link2.gravity"][0].get_color() == _GREY
    assert fig.bondleg_labels["link2.vx"][0].get_color() != _GREY


def test_highlight_and_given_axes():
    from matplotlib.figure import Figure

    fig0 = Figure(figsize=(6, 4))
    ax = fig0.add_subplot(1, 2, 2)
    fig = draw_bond_graph(get_graph("msd"), ax=ax, highlight=["mass", "spring"], title="")
    assert fig is fig0 and fig.bondleg_counts["highlighted"] == 2
    b = get_graph("msd").freeze().bond_names.index("mass")
    assert draw_bond_graph(get_graph("msd"), highlight="mass").bondleg_counts["highlighted"] == 1
    fig2 = draw_bond_graph(get_graph("msd"), highlight=[b, "damper"])
    assert fig2.bondleg_artists[b]["bond"].get_color() == "#c0392b"


@pytest.mark.parametrize("layout", LAYOUTS)
def test_layouts_separate_the_labels(layout):
    fig = draw_bond_graph(get_graph("pendulum"), layout=layout)
    P = np.array(list(fig.bondleg_positions.values()))
    assert np.all(np.isfinite(P))
    d = np.hypot(*(P[:, None, :] - P[None, :, :]).transpose(2, 0, 1)) + np.eye(len(P))
    assert d.min() > 0.2


@pytest.mark.parametrize("name", [n for n, _ in list_models()])
def test_every_builtin_model_draws(name):
    fg = get_graph(name).freeze()
    fig = draw_bond_graph(fg)
    assert fig.bondleg_counts["causal_strokes"] == fg.n_bonds


@pytest.mark.parametrize("argv, match", [
    (["--out", "g.jpg"], r"`--out g.jpg`: unknown file extension '.jpg'"),
    (["--out", "graph"], r"`--out graph`: unknown file extension '\(none\)'"),
    (["--out", "g.png", "--grey", "nope"], r"`--grey`: no bond 'nope'"),
    (["--out", "g.png", "--grey", "99"], r"`--grey`: no bond 99"),
])
def test_cli_errors_name_the_argument(argv, match, tmp_path, capsys, monkeypatch):
    import re

    monkeypatch.chdir(tmp_path)
    assert main(["draw", "--model", "msd", *argv]) == 2  # bad input
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert not list(tmp_path.iterdir())


def test_api_errors(tmp_path):
    fig = draw_bond_graph(get_graph("msd"))
    with pytest.raises(ModelError, match=r"`path` .*unknown file extension '.pdf'; use .png or .svg"):
        save_figure(fig, tmp_path / "g.pdf")
    with pytest.raises(ModelError, match="`layout` must be one of kamada, spring, dot-like"):
        draw_bond_graph(get_graph("msd"), layout="circo")
    with pytest.raises(ModelError, match="`grey`: no bond 'sprng'.*did you mean 'spring'"):
        draw_bond_graph(get_graph("msd"), grey=["sprng"])
    with pytest.raises(ModelError, match="BondGraph or a FrozenGraph"):
        draw_bond_graph("msd")


def test_importing_and_drawing_leave_pyplot_alone(tmp_path):
    code = (
        "import sys\n"
        "import bondleg.draw as d\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "from bondleg.models import get_graph\n"
        f"d.save_figure(d.draw_bond_graph(get_graph('msd')), {str(tmp_path / 'g.svg')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    root = Path(__file__).resolve().parents[3]
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert proc.returncode == 0, proc.stderr


def test_layout_choices_match_the_drawing_module():
    """The command lists the layouts without importing the drawing module (a fast CLI start)."""
    from bondleg.cli import build_parser
    from bondleg.draw import LAYOUTS

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    layout = next(a for a in sub.choices["draw"]._actions if a.dest == "layout")
    assert tuple(layout.choices) == LAYOUTS


def test_robustness_defaults_match():
    from bondleg import robustness
    from bondleg.commands import robustness as cmd

    assert (cmd.DEFAULT_N, cmd.CLUSTER_N) == (robustness.DEFAULT_N, robustness.CLUSTER_N)
