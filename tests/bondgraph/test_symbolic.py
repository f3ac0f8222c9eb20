"""The memoised symbolic operations against sympy's own: renaming and linear splits."""

from __future__ import annotations

import random

import sympy as sp

from bondgraph.symbolic import Memo, linear_split, memo_rename


def _same(a, b) -> bool:
    """Equal, and built alike: the same class and arguments in the same order, all the way
    down (sympy's ``==`` on canonical expressions; srepr spells out the order)."""
    return a == b and sp.srepr(a) == sp.srepr(b)


def _random_expr(rng, syms, depth):
    if depth == 0 or rng.random() < 0.2:
        return rng.choice(syms + [sp.Integer(rng.randint(-3, 3)), sp.Rational(1, 2)])
    kind = rng.randrange(6)
    a = _random_expr(rng, syms, depth - 1)
    b = _random_expr(rng, syms, depth - 1)
    if kind == 0:
        return a + b - rng.choice(syms)
    if kind == 1:
        return a * b * rng.choice(syms)
    if kind == 2:
        return a ** rng.choice([2, -1, 3, sp.Rational(1, 2)])
    if kind == 3:
        return sp.sin(a - b) + sp.cos(b - a)
    if kind == 4:
        return -a * sp.sqrt(b ** 2 + 1)
    return a / (b + 2) + sp.atan2(a, b)


def test_rename_is_sympy_xreplace_on_random_expressions():
    """150 random sums, products, powers and functions of 6 symbols (some with
    assumptions, some with zoo from a division by 0): renamed to fresh names that sort in
    another order, the result is sympy's own evaluated ``xreplace``, argument order
    included."""
    rng = random.Random(7)
    names = ["theta", "omega", "m", "g", "l", "b"]
    syms = [sp.Symbol(n, positive=(n in "mgl")) for n in names]
    new = [sp.Symbol(f"xs_{k}") for k in (5, 0, 3, 1, 4, 2)]  # a shuffled order
    mapping = dict(zip(syms, new, strict=True))
    cache = Memo()
    for _ in range(150):
        e = _random_expr(rng, syms, 3)
        assert _same(memo_rename(e, mapping, cache), e.xreplace(mapping)), e


def test_rename_of_a_derived_system_is_xreplace(tmp_path):
    """A 3-link chain's M and F (shared subexpressions, sin/cos of angle differences)."""
    from mechanisms.chain import write_chain
    from mechanisms.model_file import load_model

    s = load_model(write_chain(tmp_path / "chain3.toml", 3)).derive()
    syms = [*s.states, *s.params, s.t]
    mapping = {a: sp.Symbol(f"zz_{len(syms) - i}") for i, a in enumerate(syms)}
    cache = Memo()
    for e in [*s.M, *s.F]:
        assert _same(memo_rename(e, mapping, cache), e.xreplace(mapping))


def test_linear_split_matches_coefficients():
    """c0 + sum c_k v_k against sympy's expand/coeff, with terms whose constant part is 0."""
    x, y, a, b = sp.symbols("x y a b")
    v1, v2 = sp.symbols("v1 v2")
    e = sp.sin(x) * (a * v1 + b) + x * y * v2 + sp.cos(y) * v1 * (1 + a) + b ** 2
    c0, co = linear_split(e, [v1, v2])
    assert sp.expand(c0 - e.subs({v1: 0, v2: 0})) == 0
    assert sp.expand(co[v1] - sp.expand(e).coeff(v1)) == 0
    assert sp.expand(co[v2] - sp.expand(e).coeff(v2)) == 0
    assert sp.expand(c0 + co[v1] * v1 + co[v2] * v2 - e) == 0


def test_quick_float_zero_answers_as_sympy_and_restores():
    """Inside the block Float.is_zero is sympy's own answer (zero, non-zero, tiny, negative
    zero, from arithmetic); nested blocks keep it; the class is as before afterwards."""
    from bondgraph.symbolic import quick_float_zero

    values = [sp.Float(0.0), sp.Float(-0.0), sp.Float(0.5), sp.Float(1e-300), sp.Float(-2.5),
              sp.Float("0.0", 30), sp.Float(0.25) * sp.Float(2.0)]
    expected = [sp.Float(v._mpf_, v._prec).is_zero for v in values]  # fresh objects
    before = dict(sp.Float.__dict__)
    with quick_float_zero():
        with quick_float_zero():
            assert [sp.Float(v._mpf_, v._prec).is_zero for v in values] == expected
        assert (sp.Float(0.5) * sp.Symbol("x")).args[0] == sp.Float(0.5)
    assert dict(sp.Float.__dict__) == before
    assert expected == [True, True, False, False, False, True, False]


def test_symbols_in_is_the_union_of_free_symbols():
    from bondgraph.symbolic import symbols_in

    rng = random.Random(3)
    syms = list(sp.symbols("a b c d e f"))
    exprs = [_random_expr(rng, syms[:4], 3) for _ in range(40)] + [syms[5], sp.Integer(2)]
    assert symbols_in(exprs) == set().union(*(e.free_symbols for e in exprs))
    assert syms[4] not in symbols_in(exprs) and symbols_in([]) == set()
