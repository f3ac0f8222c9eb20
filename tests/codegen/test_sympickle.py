"""Derived systems pickled for the cache load back as the same expressions, unevaluated."""

import pickle

import sympy as sp

from bondgraph._symbolic import dag_digest
from bondleg.runtime import load_model
from codegen import _sympickle


def _exprs(s):
    return ([*s.M, *s.F, *s.outputs.values(), *(x[1] for x in s.singularities),
             *s.param_default_exprs.values()])


def test_round_trip_is_the_same_dag():
    for name in ("double-pendulum", "fourbar", "compass-walker", "slip-runner"):
        s = load_model(name).system()
        back = pickle.loads(_sympickle.dumps(s))
        a, b = _exprs(s), _exprs(back)
        assert dag_digest(a) == dag_digest(b), name
        assert [hash(e) for e in a] == [hash(e) for e in b], name
        assert [sp.srepr(e) for e in s.F] == [sp.srepr(e) for e in back.F], name
        assert back.state_names == s.state_names and back.param_defaults == s.param_defaults


def test_loading_does_not_evaluate():
    """An unevaluated sum and a shared subexpression come back as stored (sympy's own
    pickle would merge x + x into 2*x and lose the sharing)."""
    x, y = sp.symbols("x y", real=True)
    raw = sp.Add(x, x, evaluate=False)
    shared = sp.sin(x + y)
    back = pickle.loads(_sympickle.dumps([raw, shared * 2, shared + 1]))
    assert back[0].args == (x, x)
    assert back[1].args[1] is back[2].args[1]
    assert back[1] == 2 * sp.sin(x + y) and back[2] == sp.sin(x + y) + 1
