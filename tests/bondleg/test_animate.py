"""bondleg animate: every shipped mechanism drawn from its geometry, the formats, the refusals.

The drawn positions are checked against the model's own outputs computed by the compiled
kernels from the equations (the toe of the Linkage Leg, Jansen's foot), and the player is
opened in a real browser.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from PIL import Image

from bondgraph.errors import ModelError
from bondleg.animate import frame_rows, scene_of, trace_points
from bondleg.cli import main
from bondleg.runtime import load_model

#: every shipped model with geometry and a short run of it
SHIPPED = [
    ("linkage-leg", dict(phase="step", params=3)),
    ("linkage-leg-file", dict(params="stance", initial="stance", t_end=0.15)),
    ("fourbar", dict(t_end=1.0)),
    ("slider-crank", dict(t_end=0.5)),
    ("double-pendulum", dict(t_end=1.0)),
    ("pendulum", dict(t_end=1.0)),
    ("slip", dict()),
    ("slip-runner", dict(t_end=1.0)),
    ("compass-walker", dict(t_end=1.5)),
]


@pytest.mark.parametrize("name, kw", SHIPPED, ids=[s[0] for s in SHIPPED])
def test_every_shipped_model_draws_a_frame(name, kw, tmp_path):
    model = load_model(name)
    run = model.simulate(**kw)
    scene = scene_of(run, model)
    n = len(run.t)
    for lk in scene.links:
        assert lk.xy.shape[0] == n and lk.xy.shape[2] == 2 and np.all(np.isfinite(lk.xy))
    assert scene.links or scene.masses
    x0, x1, y0, y1 = scene.bounds()
    assert x1 > x0 and y1 > y0
    out = tmp_path / f"{name}.png"
    run.animate(out, trace=[next(iter(scene.points))])
    img = np.asarray(Image.open(out).convert("L"), dtype=float)
    assert img.shape[0] > 300 and img.std() > 10  # something is drawn


def test_slip_runner_leg_lands_on_the_ground_and_stays_there():
    """The spring leg drawn hip to foot: in flight l0 long at alpha below the horizontal; in
    stance its foot is fixed on the ground (y = 0) where the leg touched, and its length is the
    model's own output leg_length; the camera follows the runner (its centre is body_x)."""
    from bondleg.animate import follow_window

    model = load_model("slip-runner")
    run = model.simulate(t_end=1.5)
    scene = scene_of(run, model)
    (leg,) = [c for c in scene.contacts if c.name == "leg"]
    body = np.stack([run.column("body_x"), run.column("body_y")], axis=-1)
    assert np.max(np.abs(leg.point - body)) < 1e-12
    stance = np.array([p == "stance" for p in scene.phase])
    assert stance.any() and (~stance).any()
    v = leg.point - leg.anchor
    length = np.hypot(v[:, 0], v[:, 1])
    l0, alpha = run.values["l0"], run.values["alpha"]
    assert np.max(np.abs(length[~stance] - l0)) < 1e-12
    # the foot ahead in +x and below the hip: hip - foot = l0 (-cos alpha, sin alpha)
    assert np.max(np.abs(np.arctan2(v[~stance, 1], -v[~stance, 0]) - alpha)) < 1e-12
    assert np.max(np.abs(leg.anchor[stance, 1])) < 1e-9  # on the ground line
    assert np.max(np.abs(length[stance] - run.column("leg_length")[stance])) < 1e-9
    # one foot per stance: constant within each contiguous stance segment
    edges = np.flatnonzero(np.diff(stance.astype(int))) + 1
    for seg in np.split(np.arange(len(stance)), edges):
        if stance[seg[0]]:
            assert np.ptp(leg.anchor[seg, 0]) == 0.0
    centres, width = follow_window(scene)
    assert np.allclose(centres, body[:, 0], atol=1e-12) and width > 0
    assert scene.ground_y == 0.0


def test_compass_walker_leaves_footprints_one_step_apart_on_the_slope():
    """Started on its period-one gait, the walker's stance foot moves at every heel strike
    to where the swing foot landed: footprints on the 3 degree slope (y = -x tan 3 deg, within
    1e-12 m) one step apart (2 L sin(phi) with L = 1 m and the half inter-leg angle phi of the
    fixed point about the slope normal, 0.2186688 rad + 3 deg: 0.535445 m, to 1e-6)."""
    model = load_model("compass-walker")
    run = model.simulate(t_end=2.5)
    scene = scene_of(run, model)
    pins = np.asarray(scene.pins)
    assert len(pins) >= 3
    gamma = 3 * np.pi / 180
    assert np.max(np.abs(pins[:, 1] + pins[:, 0] * np.tan(gamma))) < 1e-12
    steps = np.hypot(*np.diff(pins, axis=0).T)
    # the fixed point's half angle between the legs, about the slope normal
    phi = 0.2186688029 + gamma
    assert np.max(np.abs(steps - 2.0 * np.sin(phi))) < 1e-6
    assert np.all(np.diff(pins[:, 0]) > 0)  # it walks forward, down the slope


def test_linkage_leg_scene_puts_the_toe_where_the_equations_do():
    model = load_model("linkage-leg")
    run = model.simulate("step", params=3)
    scene = scene_of(run, model)
    toe = np.stack([run.column("toe_x"), run.column("toe_y")], axis=-1)
    assert np.max(np.abs(scene.points["toe"] - toe)) < 1e-12
    # the parallelogram closes: O5 through the tendon equals O5 through the foot
    tendon = next(lk for lk in scene.links if lk.name == "tendon").xy[:, 1]
    foot = next(lk for lk in scene.links if lk.name == "foot").xy[:, 0]
    assert np.max(np.abs(tendon - foot)) < 1e-8
    st = np.array([p == "stance" for p in scene.phase])
    assert st.any() and (~st).any()
    c = scene.contacts[0]
    assert np.array_equal(c.active, st)
    # in stance the anchor is where the toe touched down (q_ground = toe - anchor)
    td = int(np.argmax(st))
    assert np.allclose(c.anchor[st], c.anchor[td], atol=1e-12)
    assert abs(c.anchor[td, 1]) < 1e-9 and scene.ground_y == 0.0


@pytest.mark.slow  # compiling Jansen's kernels takes 2-3 min
def test_jansen_foot_trace_is_its_point_output():
    model = load_model("jansen")
    run = model.simulate(t_end=0.5, dt=0.01)
    scene = scene_of(run, model)
    tr = trace_points(run, scene, ["foot", "lower.S"])
    foot = np.stack([run.column("foot_x"), run.column("foot_y")], axis=-1)
    assert np.max(np.abs(tr["foot"] - foot)) < 1e-12
    assert np.max(np.abs(tr["lower.S"] - foot)) < 1e-9  # numeric kinematics vs the kernel
    assert {lk.name for lk in scene.links if lk.closed} == {"upper", "lower"}  # the triangles
    assert len(scene.pins) == 3  # Z and Y (twice: bar_c and the upper triangle)


def test_a_plate_is_drawn_as_its_polygon(tmp_path):
    """A triangular plate pinned at a corner: a closed polygon through its three points, the
    pin at the ground point, every point where the kinematics put it."""
    path = tmp_path / "plate.toml"
    path.write_text('name = "plate"\nground = { A = [0, 0] }\n'
                    'joints = [{ a = "ground.A", b = "plate.A" }]\n[bodies]\n'
                    'plate = { mass = 1.0, inertia = 0.01, com = [0.1, 0.05], points = '
                    '{ A = [0, 0], B = [0.3, 0], C = [0.0, 0.15] } }\n'
                    '[initial.default]\nplate_theta = 0.3\nplate_omega = 0.0\n')
    model = load_model(str(path))
    run = model.simulate(t_end=0.5)
    scene = scene_of(run, model)
    (plate,) = scene.links
    assert plate.closed and plate.xy.shape == (len(run.t), 3, 2)
    th = run.column("plate_theta")
    B = 0.3 * np.stack([np.cos(th), np.sin(th)], axis=-1)
    C = 0.15 * np.stack([-np.sin(th), np.cos(th)], axis=-1)
    assert np.max(np.abs(scene.points["plate.B"] - B)) < 1e-12
    assert np.max(np.abs(scene.points["C"] - C)) < 1e-12
    assert np.allclose(scene.pins, [[0.0, 0.0]])
    run.animate(tmp_path / "plate.png", trace=["C"])


def test_slider_crank_guide_lies_along_the_piston_travel():
    """The piston slides on y = e (the file's guide through ground E, e = 0.02 m): the drawn
    guide is that horizontal line (both ends at y = e within 1e-9 m, the run's constraint drift
    is about 1e-11 m), covering the piston's
    whole travel, 2 r = 0.16 m for this crank (within 1 mm), padded along the line only."""
    model = load_model("slider-crank")
    run = model.simulate(t_end=1.0)
    scene = scene_of(run, model)
    (a, b), = scene.guides
    piston = next(v for k, v in scene.points.items() if k.endswith(".B") and np.ptp(v[:, 0]) > 0.1
                  and np.ptp(v[:, 1]) < 1e-9)
    e = float(piston[0, 1])
    assert abs(e - 0.02) < 1e-9
    assert abs(a[1] - 0.02) < 1e-9 and abs(b[1] - 0.02) < 1e-9
    lo, hi = sorted((a[0], b[0]))
    assert lo < piston[:, 0].min() and hi > piston[:, 0].max()
    assert abs(np.ptp(piston[:, 0]) - 0.16) < 1e-3


def test_walker_footprints_appear_when_the_foot_lands():
    """Each footprint is shown from the first frame after the heel strike that placed it, not
    from the start: at that row the stance foot stands on it, one row before on the previous
    one; the strikes are one period of the gait apart (0.734346 s, within the 0.01 s grid);
    the still frame and the HTML player show only the footprints placed by then."""
    from matplotlib.figure import Figure

    from bondleg.animate import _Artist, _html

    model = load_model("compass-walker")
    run = model.simulate(t_end=2.5, dt=0.01)
    scene = scene_of(run, model)
    pins, first = np.asarray(scene.pins), np.asarray(scene.pins_from)
    assert len(pins) >= 3 and first[0] == 0 and np.all(np.diff(first) > 0)
    foot = next(v for k, v in scene.points.items()
                if k.startswith("ground.") and np.ptp(v[:, 0]) > 0.1)  # the moving pin
    for k in range(1, len(pins)):
        assert np.allclose(foot[first[k]], pins[k], atol=1e-12)
        assert np.allclose(foot[first[k] - 1], pins[k - 1], atol=1e-12)
    assert np.max(np.abs(np.diff(run.t[first[1:]]) - 0.734346391)) <= 0.0101
    fig = Figure()
    art = _Artist(fig.subplots(), scene, {})
    for row in (0, first[1], len(run.t) - 1):
        art.update(row)
        shown = sum(arts[0].get_visible() for _f, arts in art.pins)
        assert shown == np.count_nonzero(first <= row) == len(scene.pins_at(row))
    rows = frame_rows(run.t, 30.0, 1.0)
    data = json.loads(_html(run, scene, {}, rows, 30.0, 1.0).split(
        '<script id="scene" type="application/json">')[1].split("</script>")[0])
    assert data["pins_from"][0] == 0
    for k, f in enumerate(data["pins_from"]):  # the first movie frame at or after its row
        assert rows[f] >= first[k] and (f == 0 or rows[f - 1] < first[k])


def test_gif_and_html_player(tmp_path):
    assert main(["animate", "--model", "fourbar", "--t-end", "0.5", "--out",
                 str(tmp_path / "f.gif"), "--fps", "10", "--trace", "coupler.C"]) == 0
    gif = Image.open(tmp_path / "f.gif")
    assert gif.n_frames >= 5
    assert main(["animate", "--model", "linkage-leg", "--phase", "step", "--out",
                 str(tmp_path / "step.html"), "--trace", "toe,hip"]) == 0
    text = (tmp_path / "step.html").read_text()
    assert "http" not in text.replace("http-equiv", "")
    data = json.loads(re.search(r'<script id="scene" type="application/json">(.*?)</script>',
                                text, re.S).group(1))
    assert set(data["traces"]) == {"toe", "hip"} and set(data["phase"]) == {"swing", "stance"}
    assert len(data["t"]) == len(data["links"][0]["xy"]) > 20


def test_html_player_runs_in_a_browser(tmp_path):
    from tests import browser

    assert main(["animate", "--model", "fourbar", "--t-end", "1", "--dt", "0.01", "--out",
                 str(tmp_path / "j.html"), "--trace", "coupler.C"]) == 0
    with browser.page(tmp_path / "j.html") as (pg, errors):
        pg.wait_for_timeout(600)
        drawn = pg.evaluate("""() => { const c = document.getElementById('cv');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0; for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++; return n; }""")
        info = pg.inner_text("#info")
        pg.click("#play")  # pause
        top = int(pg.get_attribute("#slider", "max"))
        pg.fill("#slider", str(top // 2))
        pg.dispatch_event("#slider", "input")
        info_mid = pg.inner_text("#info")
    assert errors == []
    assert drawn > 2000  # the bars, joints and the trace are on the canvas
    assert top == 30  # 1 s at 30 frames per second: 31 frames
    assert info.startswith("t = ") and info_mid.startswith("t = 0.50")


def test_models_without_geometry_are_refused(capsys):
    assert main(["animate", "--model", "msd", "--out", "x.gif"]) == 2
    err = capsys.readouterr().err
    assert "msd" in err and "no geometry" in err and "bodies" in err
    model = load_model("msd")
    run = model.simulate(t_end=0.1)
    with pytest.raises(ModelError, match="no geometry"):
        run.animate("x.html")


def test_bad_trace_and_format(tmp_path, capsys):
    assert main(["animate", "--model", "fourbar", "--t-end", "0.2", "--out",
                 str(tmp_path / "f.png"), "--trace", "coupler.Q"]) == 2
    assert "did you mean coupler.C" in capsys.readouterr().err
    assert main(["animate", "--model", "fourbar", "--out", str(tmp_path / "f.avi")]) == 2
    assert "unknown file type" in capsys.readouterr().err


def test_mp4_has_its_frames(tmp_path):
    """An MP4 through ffmpeg (the PATH's or imageio-ffmpeg's): an ISO media file whose frame
    count and duration are those asked for (0.3 s at 10 fps: frames at t = 0, 0.1, 0.2, 0.3)."""
    from bondleg.animate import find_ffmpeg

    if find_ffmpeg() is None:
        pytest.importorskip("imageio_ffmpeg")
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "p.mp4"
    assert main(["animate", "--model", "pendulum", "--t-end", "0.3", "--fps", "10",
                 "--out", str(out)]) == 0
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp"  # an ISO base media (MP4) file
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 4 and abs(secs - 0.4) < 0.05


def test_mp4_without_ffmpeg_writes_a_gif(tmp_path, monkeypatch, capsys):
    import bondleg.animate as anim

    monkeypatch.setattr(anim, "find_ffmpeg", lambda: None)
    assert main(["animate", "--model", "pendulum", "--t-end", "0.3", "--fps", "10", "--out",
                 str(tmp_path / "q.mp4")]) == 0
    assert "ffmpeg is not installed" in capsys.readouterr().err
    assert not (tmp_path / "q.mp4").exists()
    assert Image.open(tmp_path / "q.gif").n_frames >= 3


def test_frame_rows():
    t = np.linspace(0, 2, 2001)
    rows = frame_rows(t, fps=30, speed=1)
    assert len(rows) == 61 and rows[0] == 0 and rows[-1] == 2000
    assert len(frame_rows(t, fps=30, speed=0.1)) == 600  # at most MAX_FRAMES
