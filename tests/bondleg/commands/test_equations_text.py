"""The text `bondleg equations` prints is the derived system: read back with the project's
safe parser and evaluated at a random state, every row of M and F equals the derived
one (the display simplification and the shared-subexpression form change only the
form). Measured: 2e-14 relative to the largest entry (Jansen), 1e-15 or less on the
others; tolerance 1e-11.

The text writes a contact's switch as sympy does, ``Piecewise((a, c), (b, True))``; the
reader rewrites that (on the syntax tree, nothing is evaluated) into the model files'
``where(c, a, b)`` before parsing.
"""

import ast

import numpy as np
import pytest
import sympy as sp

from bondgraph.expressions import parse_expression
from bondleg.cli import main
from bondleg.models import list_models
from bondleg.runtime import load_model

# Jansen's linkage: its 770 shared subexpressions read back in ~15 s under load
NAMES = [pytest.param(n, marks=pytest.mark.slow) if n == "jansen" else n
         for n, _ in list_models()]


class _Where(ast.NodeTransformer):
    """``Piecewise((a, c), ..., (z, True))`` -> ``where(c, a, ...z)``; sympy's ``c1 & c2``
    and ``c1 | c2`` -> ``c1 and c2``, ``c1 or c2``."""

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, (ast.BitAnd, ast.BitOr)):
            op = ast.And() if isinstance(node.op, ast.BitAnd) else ast.Or()
            return ast.BoolOp(op, [node.left, node.right])
        return node

    def visit_Call(self, node):
        self.generic_visit(node)
        if not (isinstance(node.func, ast.Name) and node.func.id == "Piecewise"):
            return node
        *pairs, last = node.args
        assert isinstance(last.elts[1], ast.Constant) and last.elts[1].value is True
        out = last.elts[0]
        for pair in reversed(pairs):
            out = ast.Call(ast.Name("where", ast.Load()), [pair.elts[1], pair.elts[0], out], [])
        return out


def _parse(text, names):
    if "Piecewise" in text:
        text = ast.unparse(ast.fix_missing_locations(_Where().visit(ast.parse(text, mode="eval"))))
    return parse_expression(text, names, max_length=10**7)


def _read(text, system, values):
    """(M, F) as numbers from the printed text, at `values` (name -> float)."""
    lines = text.splitlines()
    names = {k: sp.Float(v, 17) for k, v in values.items()}
    rates = {r.name: sp.Symbol(r.name) for r in system.rates}
    head = "shared subexpressions (each uses only those before it):"
    if head in lines:
        i = lines.index(head) + 1
        while not lines[i].startswith("M(x, p)"):
            k, v = lines[i].strip().split(" = ", 1)
            names[k] = sp.Float(float(_parse(v, names)), 17)
            i += 1
    i = lines.index("M(x, p) xdot = F(x, u, p, t):") + 1
    n = system.n_states
    M = np.zeros((n, n))
    F = np.zeros(n)
    for r in range(n):
        lhs, rhs = lines[i + r].strip().split(" = ", 1)
        F[r] = float(_parse(rhs, names))
        left = _parse(lhs, {**names, **rates})
        for j, rate in enumerate(system.rates):
            M[r, j] = float(sp.diff(left, rates[rate.name]))
    return M, F


@pytest.mark.parametrize("name", NAMES)
def test_printed_equations_evaluate_to_the_derived_ones(name, capsys):
    assert main(["equations", "--model", name, "--no-outputs"]) == 0
    text = capsys.readouterr().out
    system = load_model(name).system()
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    values = dict(system.param_defaults)
    for s in [*system.states, *system.inputs]:
        values[s.name] = float(rng.uniform(0.2, 1.2))
    values["t"] = 0.3
    M, F = _read(text, system, values)
    subs = {sp.Symbol(k, real=True): v for k, v in values.items()}
    subs.update({s: values[s.name] for s in [*system.states, *system.inputs, *system.params]})
    subs[system.t] = 0.3
    M0 = np.array(sp.Matrix(system.M).xreplace(subs), dtype=float)
    F0 = np.array(sp.Matrix(system.F).xreplace(subs), dtype=float).ravel()
    np.testing.assert_allclose(M, M0, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(M0).max()))
    np.testing.assert_allclose(F, F0, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(F0).max()))
