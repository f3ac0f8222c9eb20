"""Model-file errors of the unilateral parts, hybrid phases and sections: one line naming the
file, the field and its line, and what to do (never a traceback from sympy or the engine)."""

import pytest

from bondgraph.errors import ModelError
from leg_models.examples import example_path
from mechanisms.model_file import parse_model_text

SLIP = example_path("slip-runner").read_text()
WALKER = example_path("compass-walker").read_text()


def _error(text, source="slip_runner.toml"):
    with pytest.raises(ModelError) as info:
        parse_model_text(text, source)
    msg = str(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def _line_of(text, needle):
    return next(i + 1 for i, line in enumerate(text.splitlines()) if needle in line)


def _swap(old, new, text=SLIP):
    assert text.count(old) == 1, old
    return text.replace(old, new)


def test_unknown_field_of_a_spring_leg():
    text = _swap('rest = "l0", stiffness', 'rest = "l0", stifness')
    msg = _error(text)
    assert msg.startswith(f"slip_runner.toml:{_line_of(text, 'stifness')}: `spring_legs[0].stifness`")
    assert "did you mean 'stiffness'" in msg


def test_spring_leg_needs_an_angle():
    text = _swap(', angle = "alpha" }', " }")
    msg = _error(text)
    assert "`spring_legs[0]`" in msg and "needs `angle`" in msg
    assert msg.startswith(f"slip_runner.toml:{_line_of(text, 'spring_legs')}:")


def test_unknown_event_of_a_transition():
    text = _swap('event = "leg_touchdown"', 'event = "leg_tuchdown"')
    msg = _error(text)
    line = _line_of(text, "leg_tuchdown")
    assert msg.startswith(f"slip_runner.toml:{line}: `hybrid.run.transitions[0].event`")
    assert "did you mean 'leg_touchdown'" in msg


def test_unknown_mode_and_unknown_part():
    text = _swap('to = "stance"', 'to = "stanse"')
    msg = _error(text)
    assert "`hybrid.run.transitions[0].to`" in msg and "no mode 'stanse'" in msg
    text = _swap('engaged = ["leg"]', 'engaged = ["arm"]')
    msg = _error(text)
    assert "`hybrid.run.modes.stance.engaged`" in msg and "not a unilateral contact" in msg
    assert msg.startswith(f"slip_runner.toml:{_line_of(text, 'arm')}:")


def test_mode_sets_numbers_only():
    text = _swap('engaged = ["leg"]', 'engaged = ["leg"]\nparams = { k = "2*k" }')
    msg = _error(text)
    assert "`hybrid.run.modes.stance.params.k`" in msg and "plain numbers" in msg


def test_reset_target_and_expression():
    text = _swap('event = "leg_liftoff"', 'event = "leg_liftoff"\nreset = { body_z = "0" }')
    msg = _error(text)
    assert "`hybrid.run.transitions[1].reset.body_z`" in msg
    assert "neither a state nor a parameter" in msg
    text = _swap('event = "leg_liftoff"',
                 "event = \"leg_liftoff\"\nreset = { body_vx = \"__import__('os')\" }")
    msg = _error(text)
    assert "`hybrid.run.transitions[1].reset.body_vx`" in msg
    assert msg.startswith(f"slip_runner.toml:{_line_of(text, '__import__')}:")


def test_unknown_field_of_a_mode_has_its_line():
    text = _swap('events = ["fall"]', 'event = ["fall"]')
    msg = _error(text)
    assert msg.startswith(f"slip_runner.toml:{_line_of(text, 'event = [')}: "
                          "`hybrid.run.modes.stance.event`")
    assert "did you mean 'events'" in msg


def test_section_names_states_and_outputs():
    text = _swap('holds = { energy = "body_vx" }', 'holds = { energy = "body_v" }')
    msg = _error(text)
    assert "`sections.apex`" in msg and "'body_v' is not a state" in msg
    text = _swap('holds = { energy = "body_vx" }', 'holds = { enrgy = "body_vx" }')
    msg = _error(text)
    assert "'enrgy' is not an output (did you mean 'energy'" in msg
    text = _swap('phase = "run"', 'phase = "walk"')
    assert "no hybrid phase 'walk'" in _error(text)


def test_unilateral_contact_fields():
    base = SLIP.replace(
        'spring_legs = [', 'unilateral_contacts = [{ point = "body.O", stiffness = "k"%s }]\n'
        'spring_legs = [')
    msg = _error(base % ', mu = 0.5')
    assert "`unilateral_contacts[0].mu`" in msg and "belongs to friction 'coulomb'" in msg
    msg = _error(base % ', friction = "coulomb"')
    assert "friction 'coulomb' needs `mu`" in msg
    msg = _error(base % ', friction = "sticky"')
    assert "unknown friction 'sticky'" in msg
    msg = _error(base % ', law = "k*q"')
    assert "give exactly one of `stiffness`" in msg
    msg = _error(base % ', point = "body.Q"'.replace(", point", ", name"))
    assert "`unilateral_contacts[0].name`" in msg


def test_impact_errors():
    text = _swap('release = "stance_foot"', 'release = "hip_swing"', WALKER)
    msg = _error(text, "compass_walker.toml")
    assert "`hybrid.walk.transitions[1].impact.release`" in msg
    assert "revolute joint to the ground" in msg
    text = _swap('point = "swing.F"', 'point = "swing.G"', WALKER)
    msg = _error(text, "compass_walker.toml")
    assert "has no point 'G'" in msg and "compass_walker.toml:" in msg
    text = _swap('swap = [["stance", "swing"]]', 'swap = [["stance", "hip"]]', WALKER)
    msg = _error(text, "compass_walker.toml")
    assert "`hybrid.walk.transitions[1].swap[0]`" in msg and "only bodies alike" in msg
    text = _swap('slope = "gamma" }', 'slope = "gamma", friction = "sticky" }', WALKER)
    assert "`friction` must be one of stick, frictionless" in _error(text, "compass_walker.toml")
