"""Fuzzing the inputs users give: command-line arguments, parameter files and expressions.

For every generated input: no traceback and no internal error; a non-zero exit comes with one
line ``bondleg simulate: error: ...``; no file appears besides the ones asked for; no injected
code runs (the payloads would create a file named PWNED).
"""

from __future__ import annotations

import copy
import json
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bondgraph import BondGraph, I, ModelError, One, Se, derive
from bondleg.cli import main
from leg_models.parameters import case_path

PAYLOADS = ["__import__('os').system('touch PWNED')", "open('PWNED','w')", "().__class__",
            "\uff4d", "1e999", "nan", "-1", "0", "9" * 400, "", " ", "a b", "m1", "x" * 5000,
            'a""";__import__("os").system("touch PWNED");"""']
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30))
WORDS = st.sampled_from(PAYLOADS)
VALUES = st.one_of(NUMBERS.map(repr), WORDS)

FLAG_VALUES = {
    "--phase": st.sampled_from(["stance", "swing", "step", "fly", "", "\uff53tance"]),
    "--params": st.sampled_from(["1", "3", "case2", "9", "nope.json", "", "../case3.json"]),
    "--set": st.tuples(st.sampled_from(["m1", "a8", "a2", "k_knee", "t", "mrobot", "x3", "zz", ""]),
                       VALUES).map(lambda kv: f"{kv[0]}={kv[1]}"),
    "--x0": st.tuples(st.sampled_from(["thigh_theta", "foot_theta", "q_knee", "nope"]),
                      VALUES).map(lambda kv: f"{kv[0]}={kv[1]}"),
    "--zero": st.sampled_from(["m1", "m1,I3", "mrobot", "m9", ",", "m1,m1"]),
    "--option": st.sampled_from(["hip=closed", "hip=open", "x=1", "hip"]),
    "--t-end": st.sampled_from(["0.01", "0", "-1", "nan", "inf", "1e300", "abc"]),
    "--dt": st.sampled_from(["0.001", "0", "-1", "nan", "1e-9", "1e300", "abc"]),
    "--rtol": st.sampled_from(["1e-6", "0", "-1", "nan", "1e-30", "abc"]),
    "--atol": st.sampled_from(["1e-9", "0", "-1", "nan"]),
    "--method": st.sampled_from(["dopri5", "rosenbrock23", "euler"]),
    "--dpi": st.sampled_from(["100", "-5", "0", "nan"]),
    "--plot": st.sampled_from(["o.png", "o.xyz", "nodir/o.png", ""]),
}

SETTINGS = dict(max_examples=int(os.environ.get("BONDLEG_FUZZ_EXAMPLES", "40")), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _check(rc, err: str, cwd: Path, allowed):
    assert rc in (0, 1, 2), (rc, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if rc != 0:
        lines = [ln for ln in err.strip().splitlines()
                 if ln.strip() and not ln.startswith("bondleg: ")]  # not the progress notes
        assert lines and lines[-1].startswith("bondleg simulate: error: "), err
        assert len(lines) <= 2, err  # one line (a failed run also printed its summary to stdout)
    assert not (cwd / "PWNED").exists()
    extra = {p.name for p in cwd.iterdir()} - set(allowed)
    assert not extra, f"files written outside --out: {extra}"


@settings(**SETTINGS)
@given(argv=st.lists(st.sampled_from(sorted(FLAG_VALUES)), max_size=5, unique=True).flatmap(
    lambda flags: st.tuples(*[FLAG_VALUES[f] for f in flags]).map(
        lambda vals, flags=flags: [x for f, v in zip(flags, vals) for x in (f, v)])))
def test_fuzz_command_line(argv, capsys):
    with tempfile.TemporaryDirectory() as d:
        cwd = Path(d)
        old = os.getcwd()
        os.chdir(cwd)
        try:
            args = ["simulate", "--model", "linkage-leg", "--out", "o.csv", "--max-steps", "20000"]
            if "--t-end" not in argv:
                args += ["--t-end", "0.01"]
            rc = main(args + argv)
        finally:
            os.chdir(old)
        err = capsys.readouterr().err
        _check(rc, err, cwd, {"o.csv", "o.png"})


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


BASE = json.loads(case_path(3).read_text())
PATHS = sorted(_paths(BASE))
JSON_VALUES = st.one_of(st.none(), st.booleans(), NUMBERS, WORDS, st.lists(NUMBERS, max_size=3),
                        st.dictionaries(st.text(max_size=3), NUMBERS, max_size=2))


@settings(**SETTINGS)
@given(edits=st.lists(st.tuples(st.sampled_from(PATHS), st.one_of(JSON_VALUES, st.just("<delete>"))),
                min_size=1, max_size=3))
def test_fuzz_parameter_files(edits, capsys):
    data = copy.deepcopy(BASE)
    for path, value in edits:
        node = data
        for k in path[:-1]:
            node = node.get(k) if isinstance(node, dict) else None
            if not isinstance(node, dict):
                break
        else:
            if value == "<delete>":
                node.pop(path[-1], None)
            else:
                node[path[-1]] = value
    with tempfile.TemporaryDirectory() as d:
        cwd = Path(d)
        f = cwd / "case.json"
        f.write_text(json.dumps(data))  # json writes nan/inf as NaN/Infinity: refused on reading
        old = os.getcwd()
        os.chdir(cwd)
        try:
            rc = main(["simulate", "--model", "linkage-leg", "--phase", "swing", "--params",
                       str(f), "--t-end", "0.01", "--max-steps", "20000", "--out", "o.csv"])
        finally:
            os.chdir(old)
        _check(rc, capsys.readouterr().err, cwd, {"o.csv", "case.json"})


EXPR_ATOMS = st.sampled_from(["m", "k", "t", "pi", "2", "1e-3", "1e999", "sin(", "cos(m)",
                              "where(m > 0, m, k)", "__import__", "'s'", "[", "]", "(", ")",
                              "+", "-", "*", "/", "**", "^", ".", ",", "lambda", "x", "\uff4d",
                              "abs(", "max(m, k)", "atan2(m, k)", " "])


@settings(**SETTINGS)
@given(text=st.one_of(st.lists(EXPR_ATOMS, max_size=12).map("".join), st.text(max_size=40), WORDS))
def test_fuzz_expressions(text):
    """A default expression is parsed safely: it works, or it is a ModelError; nothing runs."""
    with tempfile.TemporaryDirectory() as d:
        old = os.getcwd()
        os.chdir(d)
        try:
            g = BondGraph("fuzz")
            g.param("m", 1.0)
            g.param("k", 2.0)
            try:
                g.param("J", text)
                g.add(Se("f", 1.0), One("v"), I("mass", "J"))
                g.bond("f", "v")
                g.bond("v", "mass")
                derive(g)
            except ModelError:
                pass
        finally:
            os.chdir(old)
        assert not (Path(d) / "PWNED").exists()


@pytest.mark.parametrize("payload", [p for p in PAYLOADS if "PWNED" in p])
def test_payloads_never_run_as_defaults(payload, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    g = BondGraph("p")
    g.param("m", payload)
    g.add(Se("f", 1.0), One("v"), I("mass", "m"))
    g.bond("f", "v")
    g.bond("v", "mass")
    with pytest.raises(ModelError):
        derive(g)
    assert not (tmp_path / "PWNED").exists()


# ------------------------------------------------------------------ equations JSON
def _eq_base():
    from bondleg.runtime import get_model

    return get_model("msd").to_json_dict()


EQ_BASE = None
EQ_KEYS = ["name", "subexpressions", "states", "rates", "inputs", "params", "t", "M", "F",
           "outputs", "bonds", "dependent", "units", "value_references", "extra", "output", "m"]
EQ_TEXT = st.one_of(st.lists(EXPR_ATOMS, max_size=10).map("".join), WORDS,
                    st.sampled_from(["0x10", "1_000", "1e300*1e300*1e300", "sqrt(-1)", "log(0)",
                                     "atan2(0, 0)", "exp(1000)", "sin", "I", "zoo", "nan",
                                     "v_mass", "m*k", "F - k*q_spring"]))
EQ_VALUES = st.one_of(JSON_VALUES, EQ_TEXT, st.lists(EQ_TEXT, max_size=3),
                      st.lists(st.tuples(st.sampled_from(["sin", "pi", "cse0", "k", "x"]),
                                         EQ_TEXT).map(list), max_size=2))
# raw-text edits: a key twice, non-numbers, a cut, a byte order mark, a deep nest
EQ_RAW = st.sampled_from([
    lambda s: s.replace('"k": 4.0', '"k": 4.0, "k": 5.0'), lambda s: s.replace("4.0", "NaN"),
    lambda s: s.replace("4.0", "1e999"), lambda s: s.replace("4.0", "-Infinity"),
    lambda s: s[: len(s) // 2], lambda s: "\ufeff" + s, lambda s: s.replace("{", "[", 1),
    lambda s: s.replace('"states"', '"states": [], "states"'), lambda s: s,
    lambda s: '{"a": ' + "[" * 5000 + "]" * 5000 + "}", lambda s: s.replace('"m"', '"\\u0000"'),
])


@settings(**SETTINGS)
@given(edits=st.lists(st.tuples(st.sampled_from(EQ_KEYS), st.one_of(EQ_VALUES,
                                                                   st.just("<delete>"))),
                      max_size=3),
       raw=EQ_RAW)
def test_fuzz_equations_json(edits, raw, capsys):
    """An equations JSON with fields replaced, deleted or added and its text mangled: read
    safely (it works, or one line with status 2); nothing runs, no internal error."""
    global EQ_BASE
    if EQ_BASE is None:
        EQ_BASE = _eq_base()
    data = copy.deepcopy(EQ_BASE)
    for key, value in edits:
        if value == "<delete>":
            data.pop(key, None)
        else:
            data[key] = value
    with tempfile.TemporaryDirectory() as d:
        cwd = Path(d)
        try:
            text = raw(json.dumps(data))
        except (TypeError, ValueError):
            text = json.dumps(data)
        (cwd / "eq.json").write_text(text, encoding="utf-8", errors="surrogatepass")
        old = os.getcwd()
        os.chdir(cwd)
        try:
            rc = main(["equations", "--model", "eq.json", "--format", "json"])
        finally:
            os.chdir(old)
        cap = capsys.readouterr()
        err = cap.err
        assert rc in (0, 2), (rc, err)
        assert "Traceback" not in err and "internal error" not in err, err
        if rc:
            lines = [ln for ln in err.strip().splitlines() if ln.strip()]
            assert len(lines) == 1 and lines[0].startswith("bondleg equations: error: "), err
        else:  # what was accepted reads back as the same equations
            from bondgraph import DerivedSystem

            back = DerivedSystem.from_json_dict(json.loads(cap.out))
            assert back.state_names == tuple(data["states"])
        assert not (cwd / "PWNED").exists()


# ------------------------------------------------------------------ parameter files as text
PARAM_RAW = st.sampled_from([
    lambda s: s.replace('"format_version": 1,', '"format_version": 1, "format_version": 1,'),
    lambda s: s.replace("0.", "NaN", 1), lambda s: s.replace("0.", "Infinity", 1),
    lambda s: s.replace("0.", "1e999", 1), lambda s: s[: len(s) // 3], lambda s: "",
    lambda s: s.replace('"masses"', '"masses": {}, "masses"'), lambda s: "\ufeff" + s,
    lambda s: s.replace(": 0.", ": 0x1", 1), lambda s: s.replace(": 0.", ": 1_0", 1),
    lambda s: s.replace(": 0.", ': "' + PAYLOADS[0] + '", "x": 0.', 1),
    lambda s: s.replace(": 0.", ": " + "9" * 400, 1), lambda s: s.replace("{", "[", 1),
])


@settings(**SETTINGS)
@given(raws=st.lists(PARAM_RAW, min_size=1, max_size=3), cut=st.integers(0, 40))
def test_fuzz_parameter_file_text(raws, cut):
    """A parameter file's text mangled (a key twice, NaN, Infinity, cut short, hex, a
    payload, 400 digits): read safely, or a ModelError naming the file; nothing runs."""
    from leg_models.parameters import load_case

    text = case_path(3).read_text()
    for f in raws:
        text = f(text)
    if cut:
        text = text[: max(len(text) - cut, 0)]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "case.json"
        p.write_text(text)
        old = os.getcwd()
        os.chdir(d)
        try:
            try:
                load_case(str(p))
            except ModelError as err:
                assert str(p) in str(err) or "case.json" in str(err), err
        finally:
            os.chdir(old)
        assert not (Path(d) / "PWNED").exists()
