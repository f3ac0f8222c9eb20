"""`bondleg models` and `bondleg equations` (the JSON form is a contract other tools read)."""

import json
import os
import subprocess
import sys

import pytest
import sympy as sp

from bondleg.cli import main
from bondleg.models import get_model, list_models

MODEL_NAMES = [n for n, _ in list_models()]


def test_models_lists_the_examples(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for name in ("msd", "rlc", "pendulum", "two-masses", "r-loop", "double-pendulum"):
        assert name in out


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_equations_json_contract(name, capsys):
    assert main(["equations", "--model", name, "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("states", "inputs", "params", "M", "F", "outputs"):
        assert key in data, key
    n = len(data["states"])
    assert len(data["M"]) == n and all(len(r) == n for r in data["M"]) and len(data["F"]) == n
    assert all(isinstance(v, float) for v in data["params"].values())
    # every expression parses with plain sympify and uses only the declared names and t
    allowed = set(data["states"]) | set(data["inputs"]) | set(data["params"]) | set(data["rates"]) | {"t"}
    exprs = [e for row in data["M"] for e in row] + data["F"] + list(data["outputs"].values())
    for e in exprs:
        parsed = sp.sympify(e)
        assert {s.name for s in parsed.free_symbols} <= allowed, e
    # and the parsed equations are the derived ones
    system = get_model(name)
    names = {s.name: s for s in list(system.states) + list(system.params) + list(system.inputs)}
    for i in range(n):
        Fi = sp.sympify(data["F"][i], locals=names)
        assert sp.simplify(Fi - system.F[i]) == 0
        for j in range(n):
            Mij = sp.sympify(data["M"][i][j], locals=names)
            assert sp.simplify(Mij - system.M[i, j]) == 0


@pytest.mark.parametrize("fmt", ["text", "latex"])
def test_equations_text_and_latex(fmt, capsys):
    assert main(["equations", "--model", "msd", "--format", fmt]) == 0
    out = capsys.readouterr().out
    assert "v_mass" in out and ("v_{mass}" in out or fmt == "text")


def test_unknown_model_is_a_clear_error(capsys):
    assert main(["equations", "--model", "double-pendulm"]) == 1
    err = capsys.readouterr().err
    assert "no built-in model 'double-pendulm'" in err and "did you mean 'double-pendulum'" in err


def test_console_script_runs():
    exe = os.path.join(os.path.dirname(sys.executable), "bondleg")
    out = subprocess.run([exe, "equations", "--model", "two-masses", "--format", "json"],
                         capture_output=True, text=True, check=True).stdout
    data = json.loads(out)
    assert data["states"] == ["v_mass1"] and data["M"] == [["m1 + m2"]]
