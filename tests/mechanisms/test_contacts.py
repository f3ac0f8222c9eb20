"""Unilateral contacts (mechanisms/contacts.py) as model-file parts, against closed forms.

- A point mass bouncing on a Kelvin-Voigt contact (tests/reference/bouncing_contact.py): contact
  time, release state (released where the force, not the penetration, reaches zero), deepest
  penetration. Measured (rtol 1e-12, atol 1e-14): contact time 7e-14 s, release height 9e-13 m,
  release speed 4.6e-10 m/s (the release lies on k y + c v = 0, so the speed's error is k/c
  times the height's); asserted 1e-10 s, 1e-10 m, 1e-8 m/s.
- Stick friction: the anchor is set at touchdown; the tangential spring-damper's closed form
  (a damped oscillator from the anchor at the touchdown speed), measured to 1e-10 m.
- Regularised Coulomb friction: a block sliding on the ground decelerates at mu g (1e-9 m/s).
- A slope: the touchdown on an inclined line where the closed form puts it (1e-10 s).
"""

import math

import numpy as np
import pytest

from bondleg.models import spec_from_mechanism
from bondleg.runtime import Model
from mechanisms.model_file import parse_model_text
from tests.reference import bouncing_contact as bc

BOUNCER = """
name = "bouncer"
drivers = ["ball"]
unilateral_contacts = [{{ name = "ground", point = "ball.O", stiffness = "k", damping = "c"{extra} }}]
[parameters]
m = 1.0
k = 1.0e4
c = 20.0
kt = 400.0
ct = 4.0
mu = 0.5
vs = 1.0e-4
s = 0.0
[bodies]
ball = {{ mass = "m", rotates = false, points = {{ O = [0, 0] }} }}
[events]
apex = {{ expression = "ball_vy", direction = -1, terminal = false }}
[initial.default]
ball_x = {x0}
ball_y = {y0}
ball_vx = {vx0}
[hybrid.bounce]
section = "apex"
t_max = 3.0
dt = 0.001
[hybrid.bounce.modes.flight]
engaged = []
events = ["apex"]
[hybrid.bounce.modes.contact]
engaged = ["ground"]
[[hybrid.bounce.transitions]]
name = "touchdown"
from = "flight"
to = "contact"
event = "ground_touchdown"
[[hybrid.bounce.transitions]]
name = "release"
from = "contact"
to = "flight"
event = "ground_liftoff"
"""


def bouncer(extra="", x0=0.0, y0=1.0, vx0=0.0):
    mech = parse_model_text(BOUNCER.format(extra=extra, x0=x0, y0=y0, vx0=vx0), "bouncer.toml")
    return Model(spec_from_mechanism(mech, key=mech.content_digest())), mech


def test_bounce_against_the_closed_form():
    model, _ = bouncer()
    r = model.simulate("bounce", strides=2, rtol=1e-12, atol=1e-14)
    assert r.status == 2, r.message
    names = list(r.state_names)
    iy, ivy = names.index("ball_y"), names.index("ball_vy")
    trs = r.transitions
    assert [t.name for t in trs[:4]] == ["touchdown", "release"] * 2
    for touch, rel in (trs[0:2], trs[2:4]):
        v0 = touch.x_before[ivy]
        want = bc.closed_form(v0, 1.0, 1.0e4, 20.0, 9.81)
        assert rel.t - touch.t == pytest.approx(want.duration, abs=1e-10)
        assert rel.x_before[iy] == pytest.approx(want.y_release, abs=1e-10)
        assert rel.x_before[ivy] == pytest.approx(want.v_release, abs=1e-8)
        assert rel.x_before[iy] < 0  # released below the ground line: the force reached zero
        rows = (r.t > touch.t) & (r.t < rel.t)
        # on the 1 ms output grid: never deeper, and within a(dt/2)^2/2 (a ~ 400 m/s^2)
        deepest = -r.x[rows, iy].min()
        assert want.max_penetration - 1e-4 < deepest <= want.max_penetration + 1e-12
    assert abs(trs[0].x_before[ivy]) == pytest.approx(math.sqrt(2 * 9.81), abs=1e-8)


def test_normal_force_never_pulls_in_a_plain_run():
    """Without the hybrid phase's switches the clipped force still never pulls (switches are
    then not located: the release differs by the step)."""
    model, _ = bouncer()
    r = model.simulate("default", t_end=1.0, rtol=1e-10, atol=1e-12)
    assert r.success, r.message
    f = r.y[:, list(r.output_names).index("ground_normal_force")]
    gap = r.y[:, list(r.output_names).index("ground_gap")]
    assert f.min() >= 0.0 and f.max() > 10.0
    assert np.all(f[gap > 0] == 0.0)  # no force above the ground line


def test_stick_friction_anchor_set_at_touchdown():
    extra = ', friction = "stick", tangential_stiffness = "kt", tangential_damping = "ct"'
    model, _ = bouncer(extra, x0=0.3, vx0=0.5)
    r = model.simulate("bounce", strides=1, rtol=1e-10, atol=1e-12)
    assert r.status == 2, r.message
    names = list(r.state_names)
    ix, ivx = names.index("ball_x"), names.index("ball_vx")
    touch, rel = r.transitions[:2]
    x_td = touch.x_before[ix]
    assert x_td == pytest.approx(0.3 + 0.5 * math.sqrt(2 / 9.81), abs=1e-9)
    # in contact: m x'' = -kt (x - anchor) - ct x', from x = anchor at 0.5 m/s
    m, kt, ct = 1.0, 400.0, 4.0
    sig = ct / (2 * m)
    wd = math.sqrt(kt / m - sig * sig)
    tc = rel.t - touch.t
    want = 0.5 / wd * math.exp(-sig * tc) * math.sin(wd * tc)
    assert rel.x_before[ix] - x_td == pytest.approx(want, abs=1e-9)
    want_v = 0.5 * math.exp(-sig * tc) * (math.cos(wd * tc) - sig / wd * math.sin(wd * tc))
    assert rel.x_before[ivx] == pytest.approx(want_v, abs=1e-8)


def test_coulomb_friction_decelerates_at_mu_g():
    extra = ', friction = "coulomb", mu = "mu", slip_speed = "vs"'
    d0 = 9.81 / 1.0e4  # resting on the contact: k d = m g
    model, _ = bouncer(extra, y0=-d0, vx0=2.0)
    r = model.simulate("default", t_end=0.3, rtol=1e-10, atol=1e-12)
    assert r.success, r.message
    vx = r.x[:, list(r.state_names).index("ball_vx")]
    np.testing.assert_allclose(vx, 2.0 - 0.5 * 9.81 * r.t, rtol=0, atol=1e-9)


def test_touchdown_on_a_slope():
    text = BOUNCER.format(extra=', height = 0.1, slope = "s"', x0=0.5, y0=1.0, vx0=0.0)
    mech = parse_model_text(text, "slope.toml")
    model = Model(spec_from_mechanism(mech, key=mech.content_digest()))
    s = 0.2
    r = model.simulate("bounce", strides=1, overrides={"s": s}, rtol=1e-10, atol=1e-12)
    assert r.status == 2, r.message
    touch = r.transitions[0]
    y_line = 0.1 - 0.5 * math.tan(s)  # the line through (0, 0.1) descending at s
    assert touch.t == pytest.approx(math.sqrt(2 * (1.0 - y_line) / 9.81), abs=1e-10)
    # the normal force pushes along the slope's normal: the ball leaves with vx > 0 (downhill)
    rel = r.transitions[1]
    assert rel.x_before[list(r.state_names).index("ball_vx")] > 0
