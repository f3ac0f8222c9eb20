"""The safe expression parser: what it reads, what it refuses, and that nothing runs.

Every refused input must raise ModelError naming the field, never run code; the sentinel file
that the injected payloads would create is checked after each case.
"""

import json
import math
import os

import numpy as np
import pytest
import sympy as sp

from bondgraph import BondGraph, C, DerivedSystem, I, ModelError, One, R, Se, derive
from bondgraph.expressions import check_identifier, contract_str, parse_expression

x, m, k = sp.symbols("x m k")
NS = {"x": x, "m": m, "k": k, "body.m": m}


@pytest.mark.parametrize("text, expected", [
    ("sqrt(k/m)", sp.sqrt(k / m)),
    ("-x**2 + 3*x - 1/2", -x**2 + 3 * x - sp.Rational(1, 2)),
    ("body.m * 2", 2 * m),
    ("atan2(x, k) + pi", sp.atan2(x, k) + sp.pi),
    ("abs(x) + Abs(x)", 2 * sp.Abs(x)),
    ("max(x, 0, k)", sp.Max(x, 0, k)),
    ("where(x > 0 and k <= 1, x, -x)", sp.Piecewise((x, (x > 0) & (k <= 1)), (-x, True))),
    ("1.5e-3 * x", sp.Float(1.5e-3) * x),
    (2, sp.Integer(2)),
    (0.25, sp.Float(0.25)),
])
def test_reads(text, expected):
    assert parse_expression(text, NS, what="t") == expected


@pytest.mark.parametrize("text, message", [
    ("__import__('os').system('touch PWNED')", "only calls of named functions"),
    ("().__class__.__bases__[0]", "subscripts not allowed"),
    ("x.__class__", "unknown name 'x.__class__'"),
    ("(lambda: 1)()", "only calls of named functions"),
    ("eval('1')", "unknown function 'eval'"),
    ("open('f').read()", "only calls of named functions"),
    ("'abc'", "a string is not allowed"),
    ("[x for x in ()]", "comprehensions"),
    ("x if k else m", "if-expressions"),
    ("x[0]", "subscripts"),
    ("x ^ 2", "use \\*\\* for powers"),
    ("x == 1", "comparisons are only allowed"),
    ("sin(x=1)", "keyword arguments"),
    ("sin(x, k)", "takes 1 argument"),
    ("sin", "is a function; call it"),
    ("\uff4d", "non-ASCII character"),
    ("1e999", "not finite"),
    ("9" * 400, "too large"),
    ("2**10**10", "not a finite real number"),
    ("x**1e300", "exponent .* too large"),
    ("(" * 100 + "x" + ")" * 100, "nests deeper"),
    ("x" * 30000, "characters long"),
    ("", "empty"),
    ("a b", "cannot parse"),
    ("q", "unknown name 'q'"),
    ("x / 0", "division by zero"),
])
def test_refuses_with_a_clear_message(text, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ModelError, match=message):
        parse_expression(text, NS, what="field `law`")
    assert not os.path.exists("PWNED")


def test_message_names_the_field_and_column():
    with pytest.raises(ModelError, match=r"^C 'spring' `stiffness`: unknown name 'kk' \(did you mean 'k'\?\) at column 5"):
        parse_expression("2 + kk", NS, what="C 'spring' `stiffness`")


@pytest.mark.parametrize("name", ["", "a b", "t", "sin", "pi", "1x", "lambda", "\uff4d", "m-1", "x.y"])
def test_identifiers_refused(name):
    with pytest.raises(ModelError):
        check_identifier(name, "parameter")


def test_dotted_identifiers():
    assert check_identifier("thigh.m", "parameter", dotted=True) == "thigh.m"
    with pytest.raises(ModelError, match="reserved"):
        check_identifier("thigh.t", "parameter", dotted=True)


def _msd(default):
    g = BondGraph("msd")
    g.param("F", 1.0)
    g.param("m", default)
    g.add(Se("force", "F"), One("v"), I("mass", "m"), C("spring", stiffness=4.0), R("damper", 0.4))
    for el in ("mass", "spring", "damper"):
        g.bond("v", el)
    g.bond("force", "v")
    return g


def test_graph_defaults_never_run_code(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ModelError, match=r"parameter 'm' default: only calls of named functions"):
        derive(_msd("__import__('os').system('touch PWNED')"))
    assert not os.path.exists("PWNED")


@pytest.mark.parametrize("bad", ["t", "", "a b", "\uff4d", "sin"])
def test_graph_refuses_bad_parameter_names(bad):
    g = BondGraph("g")
    with pytest.raises(ModelError):
        g.param(bad, 1.0)


def test_fullwidth_name_does_not_merge():
    g = _msd(1.0)
    g.add(Se("push", "\uff4d"))  # fullwidth m: Python's own parser would read it as m
    g.bond("push", "v")
    with pytest.raises(ModelError, match="non-ASCII"):
        g.freeze()


def test_graph_name_cannot_inject_into_the_kernel(tmp_path, monkeypatch):
    from codegen.generate import generate_module, model_key

    monkeypatch.chdir(tmp_path)
    bad = 'a""";__import__("os").system("touch PWNED");"""'
    with pytest.raises(ModelError, match="BondGraph name"):
        BondGraph(bad)
    # a system built by hand with that name: the generated module is still inert text
    s = derive(_msd(1.0))
    evil = DerivedSystem(**{**s.__dict__, "name": bad})
    src = generate_module(evil, [], model_key(evil, []))
    compile(src, "kernel", "exec")  # valid Python
    ns = {}
    exec(compile(src.split("import math")[0], "head", "exec"), ns)  # the docstring part only
    assert not os.path.exists("PWNED") and bad in ns["__doc__"]


def test_event_strings_are_parsed_safely(tmp_path, monkeypatch):
    from codegen import CodegenError, compile_model

    monkeypatch.chdir(tmp_path)
    s = derive(_msd(1.0))
    with pytest.raises(CodegenError, match="event `e`: only calls of named functions"):
        compile_model(s, events={"e": "__import__('os').system('touch PWNED')"})
    assert not os.path.exists("PWNED")


@pytest.mark.parametrize("name, fast", [(n, False) for n in ["msd", "rlc", "pendulum", "two-masses", "r-loop", "double-pendulum", "slip"]]
                         + [("double-pendulum", True), ("slip", True)])
def test_json_contract_round_trip(name, fast):
    """`bondleg equations --format json` read back with the safe parser gives the same M and F
    (the large-model form, with named shared subexpressions, too)."""
    from bondleg.runtime import get_model

    s = get_model(name)
    d = s.to_json_dict(fast=fast)
    assert bool(d["subexpressions"]) == fast
    s2 = DerivedSystem.from_json_dict(json.loads(json.dumps(d)))
    assert s2.state_names == s.state_names and s2.param_names == s.param_names
    args = [*s.states, *s.rates, *s.inputs, *s.params, s.t]
    args2 = [*s2.states, *s2.rates, *s2.inputs, *s2.params, s2.t]
    v = np.random.default_rng(0).uniform(0.3, 1.2, len(args))
    a = sp.lambdify(args, [list(s.M), list(s.F), list(s.outputs.values())], "math")(*v)
    b = sp.lambdify(args2, [list(s2.M), list(s2.F), list(s2.outputs.values())], "math")(*v)
    for u, w in zip(a, b):
        np.testing.assert_allclose(np.array(u, float), np.array(w, float), rtol=1e-14, atol=1e-14)


def test_json_contract_errors_name_the_field():
    from bondleg.runtime import get_model

    d = get_model("msd").to_json_dict()
    d["F"][0] = "__import__('os')"
    with pytest.raises(ModelError, match=r"^F\[0\]: unknown function '__import__'"):
        DerivedSystem.from_json_dict(d)
    d = get_model("msd").to_json_dict()
    del d["M"]
    with pytest.raises(ModelError, match="missing field 'M'"):
        DerivedSystem.from_json_dict(d)


def test_json_subexpressions_are_checked():
    from bondleg.runtime import get_model

    good = get_model("double-pendulum").to_json_dict(fast=True)
    first = good["subexpressions"][0][0]
    cases = [
        ({"subexpressions": "cse0 = 1"}, "field 'subexpressions' must be a list"),
        ({"subexpressions": [["cse0"]]}, r"subexpressions\[0\] must be a \[name, expression\]"),
        ({"subexpressions": [["m1", "1"]]}, r"subexpressions\[0\] 'm1' is already a name"),
        ({"subexpressions": [["a", "__import__('os')"]]}, r"subexpressions\[0\] \(a\): unknown function"),
        ({"subexpressions": [["a", "b + 1"], ["b", "2"]]}, r"subexpressions\[0\] \(a\): unknown name 'b'"),
    ]
    for change, msg in cases:
        d = dict(good, **change)
        with pytest.raises(ModelError, match=msg):
            DerivedSystem.from_json_dict(d)
    # M and F may not use a subexpression that holds a rate
    rate = good["rates"][0]
    d = dict(good, subexpressions=[["r_dep", f"2*{rate}"], *good["subexpressions"]])
    d["F"] = ["r_dep", *good["F"][1:]]
    with pytest.raises(ModelError, match=r"^F\[0\]: unknown name 'r_dep'"):
        DerivedSystem.from_json_dict(d)
    # a subexpression used before it is defined is refused where it is used
    d = dict(good, subexpressions=good["subexpressions"][1:])
    with pytest.raises(ModelError, match=f"unknown name '{first}'"):
        DerivedSystem.from_json_dict(d)


def test_contract_printer_reads_back():
    e = sp.Piecewise((x, x > 0), (sp.Abs(k) * sp.exp(1), True)) + sp.Max(x, m) + sp.Rational(1, 3)
    assert parse_expression(contract_str(e), NS) == e
    assert math.isclose(float(parse_expression(contract_str(sp.Float(0.1)), NS)), 0.1)
