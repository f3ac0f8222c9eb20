"""`bondleg models` and `bondleg equations` (the JSON form is a contract other tools read)."""

import json
import os
import subprocess
import sys

import pytest
import sympy as sp

from bondgraph.expressions import parse_expression
from bondleg.cli import main
from bondleg.models import list_models
from bondleg.runtime import get_model

MODEL_NAMES = [n for n, _ in list_models()]


def test_models_lists_the_examples(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for name in ("msd", "rlc", "pendulum", "two-masses", "r-loop", "double-pendulum"):
        assert name in out


# Jansen's linkage takes 37 s on a quiet 2-core machine: in `make test-slow`
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "jansen" else n
                                  for n in MODEL_NAMES])
def test_equations_json_contract(name, capsys):
    assert main(["equations", "--model", name, "--format", "json"]) == 0
    text = capsys.readouterr().out
    # shared subexpressions are named, so a closed chain's equations stay small (Jansen's
    # linkage written as trees was 2 GB; named, 0.2 MB)
    assert len(text) < 5_000_000, len(text)
    data = json.loads(text)
    for key in ("states", "inputs", "params", "M", "F", "outputs", "subexpressions"):
        assert key in data, key
    n = len(data["states"])
    assert len(data["M"]) == n and all(len(r) == n for r in data["M"]) and len(data["F"]) == n
    assert all(isinstance(v, float) for v in data["params"].values())
    # every expression parses with the safe parser the README names (plain sympify would also
    # read a parameter `gamma` as sympy's gamma function) and uses only the declared names, t
    # and the subexpressions defined before it; M and F never use the rates
    base = set(data["states"]) | set(data["inputs"]) | set(data["params"]) | {"t"}
    allowed = base | set(data["rates"])
    syms = {n: sp.Symbol(n) for n in allowed}
    subs = {}  # name -> parsed, each with the ones before it substituted
    for sub_name, e in data["subexpressions"]:
        assert sub_name not in allowed and sub_name not in subs, sub_name
        parsed = parse_expression(e, {**syms, **{k: sp.Symbol(k) for k in subs}})
        assert {s.name for s in parsed.free_symbols} <= allowed | set(subs), e[:200]
        subs[sub_name] = parse_expression(e, {**syms, **subs})
    names = {**syms, **{k: sp.Symbol(k) for k in subs}}
    for e in [e for row in data["M"] for e in row] + data["F"] + list(data["outputs"].values()):
        parsed = parse_expression(e, names)
        assert {s.name for s in parsed.free_symbols} <= allowed | set(subs), e[:200]
    # and the parsed equations are the derived ones: at 5 seeded random points, 1e-12 relative
    import numpy as np

    system = get_model(name)
    syms = list(system.states) + list(system.inputs) + list(system.params)
    names = {s.name: s for s in syms} | subs
    Mj = sp.Matrix([[parse_expression(e, names) for e in row] for row in data["M"]])
    Fj = sp.Matrix([parse_expression(e, names) for e in data["F"]])
    assert {s.name for s in Mj.free_symbols | Fj.free_symbols} <= base
    f = sp.lambdify(syms, [Mj, Fj, sp.Matrix(system.M), sp.Matrix(system.F)], "numpy", cse=True)
    rng = np.random.default_rng(7)
    for _ in range(5):
        vals = rng.uniform(0.2, 1.5, len(syms))
        Ma, Fa, Mb, Fb = (np.array(v, float) for v in f(*vals))
        np.testing.assert_allclose(Ma, Mb, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Fa, Fb, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("fmt", ["text", "latex"])
def test_equations_text_and_latex(fmt, capsys):
    assert main(["equations", "--model", "msd", "--format", fmt]) == 0
    out = capsys.readouterr().out
    assert "v_mass" in out and ("v_{mass}" in out or fmt == "text")


def test_unknown_model_is_a_clear_error(capsys):
    assert main(["equations", "--model", "double-pendulm"]) == 2  # bad input
    err = capsys.readouterr().err
    assert "no built-in model 'double-pendulm'" in err and "did you mean 'double-pendulum'" in err


def test_console_script_runs():
    exe = os.path.join(os.path.dirname(sys.executable), "bondleg")
    out = subprocess.run([exe, "equations", "--model", "two-masses", "--format", "json"],
                         capture_output=True, text=True, check=True).stdout
    data = json.loads(out)
    assert data["states"] == ["v_mass1"] and data["M"] == [["m1 + m2"]]


def test_text_form_of_a_closed_chain_names_shared_subexpressions(capsys):
    """The four-bar's text equations: shared subexpressions once each, small, and equal to the
    derived M and F (read back here with sympify: the output is our own, trusted)."""
    import numpy as np

    assert main(["equations", "--model", "fourbar"]) == 0
    text = capsys.readouterr().out
    assert "shared subexpressions" in text and len(text) < 100_000, len(text)
    system = get_model("fourbar")
    names = {s.name: s for s in [*system.states, *system.params, *system.rates]}
    lines = text.splitlines()
    i = lines.index("shared subexpressions (each uses only those before it):") + 1
    while lines[i].startswith("  cse"):
        k, v = lines[i].strip().split(" = ", 1)
        names[k] = sp.sympify(v, locals=dict(names))
        i += 1
    assert lines[i] == "M(x, p) xdot = F(x, u, p, t):"
    rows = lines[i + 1:i + 1 + system.n_states]
    rng = np.random.default_rng(5)
    vals = {s: rng.uniform(0.3, 1.2) for s in [*system.states, *system.params]}
    for r, row in enumerate(rows):
        lhs, rhs = row.strip().split(" = ", 1)
        f_text = float(sp.sympify(rhs, locals=dict(names)).xreplace(vals))
        assert abs(f_text - float(system.F[r].xreplace(vals))) < 1e-12 * (1 + abs(f_text))
        # each term of the left side is (M[r, j])*rate_j
        m_text = sp.sympify(lhs, locals=dict(names)).xreplace(vals)
        m_true = sum(system.M[r, j] * system.rates[j] for j in range(system.n_states)).xreplace(vals)
        for rate in system.rates:
            a, b = float(m_text.coeff(rate)), float(sp.expand(m_true).coeff(rate))
            assert abs(a - b) < 1e-12 * (1 + abs(b))


def test_text_form_is_public_and_bounded(monkeypatch):
    """The text form lives in bondgraph.text (below the CLI) and simplifies within its budget:
    the double pendulum's M and F are shown simplified (sin^2 + cos^2 folded) within the
    default budget, and with no budget left the display stops simplifying, says so, and still
    shows every equation (the bound is the budget's mechanism, not a timing of this machine)."""
    from bondgraph import text
    from bondleg.runtime import load_model

    system = load_model("double-pendulum").system()
    # a budget no machine's load can exhaust here (the default is CPU time: a cold process
    # may spend it on sympy's first calls)
    monkeypatch.setattr(text, "SIMPLIFY_SECONDS", 60.0)
    out = text.format_system(system)
    assert "M(x, p) xdot = F(x, u, p, t):" in out and "bond outputs:" in out
    assert "stopped" not in out
    eq = out.split("bond outputs:")[0]
    assert "sin(link1_theta)**2" not in eq  # folded with its cos**2
    monkeypatch.setattr(text, "SIMPLIFY_SECONDS", 0.0)
    capped = text.format_system(system)
    assert "display simplification stopped after 0 s" in capped
    assert "M(x, p) xdot = F(x, u, p, t):" in capped and "bond outputs:" in capped
    assert capped.count("\n") >= out.count("\n") - 2


def test_text_form_equals_the_derivation_and_the_textbook(monkeypatch):
    """The displayed (simplified) entries of the small shipped models equal the derived ones
    at seeded random points (1e-12), and the double pendulum's read as the textbook's:
    M11 = J1 + m1 (l1/2)^2 + m2 l1^2, M12 = m2 l1 (l2/2) cos(th1 - th2), M22 = J2 + m2 (l2/2)^2."""
    import numpy as np

    from bondgraph import text
    from bondgraph._symbolic import Memo, tree_size
    from bondleg.runtime import load_model

    rng = np.random.default_rng(11)
    for name in ("double-pendulum", "compass-walker", "slip-runner", "pendulum", "msd"):
        system = load_model(name).system()
        size = Memo()
        for e in [*system.M, *system.F, *system.outputs.values()]:
            if not 1 < tree_size(e, size) <= text.SIMPLIFY_NODES:
                continue
            r = text.readable(e)
            syms = sorted(e.free_symbols | r.free_symbols, key=str)
            for _ in range(3):
                v = {s: rng.uniform(0.2, 1.5) for s in syms}
                a, b = complex(e.xreplace(v)), complex(r.xreplace(v))
                assert abs(a - b) <= 1e-12 * (1 + abs(a)), (name, e, r)
    system = load_model("double-pendulum").system()
    s = {x.name: x for x in [*system.params, *system.states]}
    th1, th2 = s["link1_theta"], s["link2_theta"]
    want = {(0, 0): s["J1"] + s["m1"] * s["l1"]**2 / 4 + s["m2"] * s["l1"]**2,
            (0, 1): s["m2"] * s["l1"] * s["l2"] / 2 * sp.cos(th1 - th2),
            (1, 1): s["J2"] + s["m2"] * s["l2"]**2 / 4}
    for (i, j), w in want.items():
        assert sp.expand(text.readable(system.M[i, j]) - w) == 0, (i, j)
        assert "sin" not in str(text.readable(system.M[i, j]))
    monkeypatch.setattr(text, "SIMPLIFY_SECONDS", 60.0)  # the display, not the budget, here
    out = text.format_system(system)
    assert "cos(link1_theta - link2_theta)" in out and "stopped" not in out
