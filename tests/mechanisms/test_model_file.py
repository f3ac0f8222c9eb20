"""Model files: safe parsing, errors naming the file, field and line; Python builders."""

import re

import numpy as np
import pytest

from bondgraph.errors import ModelError
from leg_models.examples import example_path, list_examples, load_example
from mechanisms.mechanism import Mechanism
from mechanisms.model_file import line_map, load_model, parse_model_text

BASE = example_path("fourbar").read_text()


def _error(text, source="fourbar.toml"):
    with pytest.raises(ModelError) as info:
        m = parse_model_text(text, source)
        m.initial_state()
    return str(info.value)


def _line_of(text, needle):
    return next(i + 1 for i, line in enumerate(text.splitlines()) if needle in line)


def test_every_example_loads_and_lists_its_file():
    ex = list_examples()
    assert set(ex) == {"fourbar", "slider-crank", "jansen", "linkage-leg-file", "slip-runner",
                       "compass-walker", "linkage-leg-hop"}
    for name, path in ex.items():
        assert path.is_file() and path.suffix == ".toml"
        m = load_example(name)
        assert isinstance(m, Mechanism) and m.source == str(path)
    assert len(BASE.splitlines()) <= 25  # the done-when check: about 25 lines


def test_unknown_field_is_named_with_its_line_and_a_suggestion():
    text = BASE.replace("crank   = { mass = 0.5", "crank   = { mas = 0.5")
    msg = _error(text)
    line = _line_of(text, "mas = 0.5")
    assert msg.startswith(f"fourbar.toml:{line}: `bodies.crank.mas`: unknown field")
    assert "did you mean 'mass'" in msg


def test_misspelt_slender_inertia_is_named_with_a_suggestion():
    text = BASE.replace('inertia = "slender"', 'inertia = "slendr"', 1)
    assert text != BASE
    msg = _error(text)
    line = _line_of(text, '"slendr"')
    assert msg.startswith(f"fourbar.toml:{line}: `bodies.")
    assert "unknown name 'slendr'" in msg and 'did you mean "slender"' in msg


def test_unknown_top_level_field():
    msg = _error("sprngs = []\n" + BASE)
    assert msg.startswith("fourbar.toml:1: `sprngs`: unknown field") and "'springs'" in msg


def test_bad_point_reference_names_joint_field_and_line():
    text = BASE.replace('{ a = "coupler.C", b = "rocker.C" }', '{ a = "coupler.C", b = "rocker.Q" }')
    msg = _error(text)
    line = _line_of(text, "rocker.Q")
    assert msg.startswith(f"fourbar.toml:{line}: `joints[2].b`: body 'rocker' has no point 'Q'")
    assert "its points: D, C" in msg


def test_array_of_tables_lines():
    text = """name = "x"
[[joints]]
a = "ground.A"
b = "crank.A"
[[joints]]
a = "crank.B"
b = "coupler.Q"
"""
    lines = line_map(text)
    assert lines["joints[0]"] == 2 and lines["joints[1].b"] == 7


def test_expressions_are_parsed_never_evaluated():
    for evil in ("__import__('os').system('echo pwned')", "crank_omega.__class__",
                 "(lambda: 1)()", "[x for x in ()]", "open('f')"):
        text = BASE.replace("2.0 - 0.5*crank_omega", evil.replace('"', "'"))
        msg = _error(text)
        assert msg.startswith(f"fourbar.toml:{_line_of(BASE, 'torques')}: `torques[0].torque`:"), msg


def test_unknown_name_in_an_expression_gets_a_suggestion():
    msg = _error(BASE.replace("2.0 - 0.5*crank_omega", "2.0 - 0.5*crank_omga"))
    assert "`torques[0].torque`" in msg and "unknown name 'crank_omga'" in msg
    assert "did you mean 'crank_omega'" in msg


def test_names_are_checked_identifiers():
    msg = _error(BASE.replace("crank   = {", '"cr\u00e4nk" = {'))
    assert "`bodies.cr\u00e4nk`" in msg and "ASCII" in msg
    msg = _error(BASE.replace("crank   = {", '"lambda" = {'))
    assert "keyword" in msg


def test_type_errors():
    msg = _error(BASE.replace("mass = 0.5", "mass = true"))
    assert "`bodies.crank.mass`: expected a number or an expression string, got the boolean true" in msg
    msg = _error(BASE.replace("B = [0.10, 0]", "B = [0.10]"))
    assert "`bodies.crank.points.B`: expected a pair [x, y]" in msg


def test_toml_syntax_error_names_the_line():
    msg = _error(BASE.replace('name = "fourbar"', 'name = "fourbar'))
    assert re.match(r"fourbar\.toml:2: TOML syntax error", msg)


def test_unknown_initial_value_and_mode():
    text = BASE.replace("crank_omega = 0.0\n", "crank_omga = 0.0\n")
    msg = _error(text)
    assert msg.startswith(f"fourbar.toml:{_line_of(text, 'crank_omga')}: `initial.default.crank_omga`")
    assert "did you mean 'crank_omega'" in msg
    msg = _error(BASE.replace('"elbow-up"', '"elbow-sideways"'))
    assert "`initial.default.assembly.C`: unknown assembly mode 'elbow-sideways'" in msg


def test_a_linkage_that_cannot_close_says_so():
    msg = _error(BASE.replace("D = [0.30, 0]", "D = [0.90, 0]"))
    assert "the loops (`D`) do not close" in msg


def test_python_builder(tmp_path):
    mod = tmp_path / "my_leg.py"
    mod.write_text(
        "from mechanisms.model_file import read_model_file\n"
        "from leg_models.examples import example_path\n"
        "def build():\n"
        "    return read_model_file(example_path('fourbar')).replace(name='mine')\n"
        "def wrong():\n"
        "    return 42\n"
        "def broken():\n"
        "    raise RuntimeError('no')\n")
    m = load_model(f"{mod}:build")
    assert m.name == "mine" and m.initial_state()["crank_theta"] == 0.0
    with pytest.raises(ModelError, match="has no function 'buidl' \\(did you mean 'build'"):
        load_model(f"{mod}:buidl")
    with pytest.raises(ModelError, match="returned int, not a"):
        load_model(f"{mod}:wrong")
    with pytest.raises(ModelError, match="broken\\(\\) raised RuntimeError: no"):
        load_model(f"{mod}:broken")
    with pytest.raises(ModelError, match="no such file"):
        load_model(f"{tmp_path / 'nope.py'}:build")
    with pytest.raises(ModelError, match="give a TOML model file"):
        load_model("fourbar.yaml")


def test_parameters_with_units_and_derived_defaults():
    m = load_example("slider-crank")
    assert m.parameters["r"].unit == "m" and m.parameters["r"].doc == "crank radius"
    pv = m.param_values({"r": 0.1})
    assert pv["crank_J"] == pytest.approx(0.3 * 0.1**2 / 12, rel=1e-15)  # derived from r
    with pytest.raises(ModelError, match="unknown parameter 'rr' \\(did you mean 'r'"):
        m.param_values({"rr": 1})


def test_assembled_initial_states_are_consistent():
    for name in list_examples():
        m = load_example(name)
        for st in m.initial_state_names:
            x = m.initial_state(st)
            res = m.check_initial_state(x)
            assert max((abs(v) for v in res.values()), default=0.0) < 1e-12, (name, st, res)
            assert np.all(np.isfinite(list(x.values())))
