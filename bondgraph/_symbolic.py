"""Memoised symbolic operations on expression DAGs.

Causal evaluation builds expressions that share large subexpressions (a body's
velocity appears in every bond downstream of it). sympy's own ``diff``,
``jacobian`` and ``xreplace`` walk such expressions as trees, re-visiting every
shared subtree; these versions visit each distinct subexpression once.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import threading

import sympy as sp
from sympy.core.basic import _args_sortkey  # the key of sympy's canonical argument order

from .errors import DerivationError
from .expressions import contract_str

__all__ = ["Memo", "quick_float_zero", "memo_xreplace", "memo_rename", "memo_free_symbols",
           "symbols_in", "time_derivative", "linear_split"]


class Memo(dict):
    """A cache keyed by sympy expressions (structural hash)."""


_QUICK = {"depth": 0, "saved": None}
_QUICK_LOCK = threading.Lock()


def _float_is_zero(self):
    # sympy's own test (Float._eval_is_zero), without its assumption machinery
    return self._eval_is_zero()


@contextlib.contextmanager
def quick_float_zero():
    """Within the block, ``Float.is_zero`` is answered by sympy's own test directly.

    Every product sympy builds asks whether its numeric coefficient is zero; a
    coefficient with a decimal (the 0.5 of a half length) is a new ``Float`` each
    time, with empty assumptions, and sympy's generic assumption machinery (its
    fact deduction over ~60 facts) was 40 % of a 16-link chain's derivation. The
    answer is the same (``Float._eval_is_zero``, the mpf compared with zero); it is
    just not cached in the number's assumptions. Re-entrant and thread-safe; the
    class attribute is restored when the outermost block ends.
    """
    with _QUICK_LOCK:
        if _QUICK["depth"] == 0:
            _QUICK["saved"] = sp.Float.__dict__.get("is_zero")
            sp.Float.is_zero = property(_float_is_zero)
        _QUICK["depth"] += 1
    try:
        yield
    finally:
        with _QUICK_LOCK:
            _QUICK["depth"] -= 1
            if _QUICK["depth"] == 0:
                if _QUICK["saved"] is None:
                    del sp.Float.is_zero
                else:
                    sp.Float.is_zero = _QUICK["saved"]
                _QUICK["saved"] = None


def memo_xreplace(expr, mapping: dict, cache: Memo | None = None):
    """``expr.xreplace(mapping)`` visiting each distinct subexpression once."""
    if cache is None:
        cache = Memo()
    if not mapping:
        return expr
    return _xr(sp.sympify(expr, strict=True), mapping, cache)


def _xr(e, mapping, cache):
    hit = cache.get(e)
    if hit is not None:
        return hit
    if e in mapping:
        r = mapping[e]
    elif not e.args or e.is_Atom:
        r = e
    else:
        args = [_xr(a, mapping, cache) for a in e.args]
        if all(a is b for a, b in zip(args, e.args)):
            r = e
        else:
            r = e.func(*args)
    cache[e] = r
    return r


def memo_rename(expr, mapping: dict, cache: Memo | None = None):
    """``expr.xreplace(mapping)`` for a one-to-one `mapping` of symbols to new symbols.

    The same result as :func:`memo_xreplace` (equal expressions, the same arguments in the
    same order) at a fraction of the cost: a renaming creates no new like terms or
    powers, so a sum or product needs only its arguments sorted again in sympy's
    canonical order (the names changed), not sympy's whole flattening, whose assumption
    queries on every new node were 44 % of a 16-link chain's code generation. Sums and
    products keep their numeric coefficient first and are rebuilt with ``_from_args``
    after that sort (sympy's own ``_addsort``/``_mulsort`` key); powers are rebuilt
    unevaluated; function applications (``sin(a - b)`` may change sign with the order of
    ``a - b``), everything else, and any node one of whose arguments changed its kind
    (``-sin(a - b)`` for ``sin(b - a)``) are rebuilt evaluated, as :func:`memo_xreplace`
    does.

    Only for a `mapping` whose keys and values are all plain ``Symbol`` objects, distinct
    values for distinct keys, and values not in the expression already.
    """
    if cache is None:
        cache = Memo()
    if not mapping:
        return expr
    expr = sp.sympify(expr, strict=True)
    try:
        return _rn(expr, mapping, cache)
    except _Unbounded:  # oo, zoo, nan absorb terms when evaluated: sympy's own way
        return memo_xreplace(expr, mapping, Memo())


class _Unbounded(Exception):
    """An infinity or nan in a renamed expression."""


_UNBOUNDED = frozenset((sp.S.Infinity, sp.S.NegativeInfinity, sp.S.ComplexInfinity, sp.S.NaN))


def _rn(e, mapping, cache):
    hit = cache.get(e)
    if hit is not None:
        return hit
    r = mapping.get(e) if e.is_Symbol else None
    if r is None:
        if not e.args or e.is_Atom:
            if e in _UNBOUNDED:
                raise _Unbounded
            r = e
        else:
            args = [_rn(a, mapping, cache) for a in e.args]
            if all(a is b for a, b in zip(args, e.args)):
                r = e
            else:
                t = type(e)
                # an argument of another kind (sin(b - a) -> -sin(a - b)) needs sympy's own
                # evaluation (-1 * -sin(..) is sin(..)); names alone change only the order
                same = all(type(a) is type(b) for a, b in zip(args, e.args))
                if not same:
                    r = e.func(*args)
                elif t is sp.Add or t is sp.Mul:
                    k = 1 if args[0].is_Number else 0
                    rest = args[k:]
                    rest.sort(key=_args_sortkey)
                    r = t._from_args(args[:k] + rest, e.is_commutative)
                elif t is sp.Pow:
                    r = sp.Pow(args[0], args[1], evaluate=False)
                else:
                    r = e.func(*args)
    cache[e] = r
    return r


def time_derivative(expr, rate_of: dict, t: sp.Symbol, cache: Memo | None = None):
    """``d/dt expr`` by the chain rule, ``rate_of`` mapping each state to its rate symbol.

    Symbols not in ``rate_of`` (parameters) are constant; ``t`` has rate 1.
    """
    if cache is None:
        cache = Memo()
    return _ddt(sp.sympify(expr, strict=True), rate_of, t, cache)


def _ddt(e, rate_of, t, cache):
    hit = cache.get(e)
    if hit is not None:
        return hit
    if e.is_Symbol:
        r = rate_of.get(e, sp.Integer(1) if e == t else sp.Integer(0))
    elif e.is_Number or e.is_NumberSymbol or not e.args:
        r = sp.Integer(0)
    elif e.is_Add:
        r = sp.Add(*[_ddt(a, rate_of, t, cache) for a in e.args])
    elif e.is_Mul:
        terms = []
        args = e.args
        for i, a in enumerate(args):
            d = _ddt(a, rate_of, t, cache)
            if d != 0:
                terms.append(sp.Mul(*(args[:i] + (d,) + args[i + 1:])))
        r = sp.Add(*terms)
    elif e.is_Pow:
        base, ex = e.args
        db = _ddt(base, rate_of, t, cache)
        de = _ddt(ex, rate_of, t, cache)
        r = sp.Integer(0)
        if db != 0:
            r += ex * base ** (ex - 1) * db
        if de != 0:
            r += e * sp.log(base) * de
    elif isinstance(e, sp.Function):
        terms = []
        for i, a in enumerate(e.args):
            d = _ddt(a, rate_of, t, cache)
            if d != 0:
                terms.append(e.fdiff(i + 1) * d)
        r = sp.Add(*terms)
    else:  # anything else: let sympy do it
        r = sp.diff(e, t) + sp.Add(*[sp.diff(e, s) * rs for s, rs in rate_of.items() if e.has(s)])
    cache[e] = r
    return r


def linear_split(expr, syms, cache: Memo | None = None, what: str = "expression"):
    """Split an expression known to be linear in `syms`: ``expr = c0 + sum_k c_k syms[k]``.

    Returns
    -------
    c0, coeffs : sympy.Expr, dict sym -> sympy.Expr

    Raises
    ------
    DerivationError
        If `expr` is not linear in `syms` (a product of two of them, or one under a function).
    """
    if cache is None:
        cache = Memo()
    symset = frozenset(syms)
    return _lin(sp.sympify(expr, strict=True), symset, cache, what)


_ZERO = sp.Integer(0)


def _lin(e, syms, cache, what):
    hit = cache.get(e)
    if hit is not None:
        return hit
    if e in syms:
        r = (_ZERO, {e: sp.Integer(1)})
    elif not e.args:
        r = (e, {})
    elif e.is_Add:
        c0 = []
        co: dict = {}
        for a in e.args:
            a0, ac = _lin(a, syms, cache, what)
            c0.append(a0)
            for s, c in ac.items():
                co.setdefault(s, []).append(c)
        r = (sp.Add(*c0), {s: sp.Add(*cs) for s, cs in co.items()})
    elif e.is_Mul:
        parts = [_lin(a, syms, cache, what) for a in e.args]
        lin_idx = [i for i, (_, ac) in enumerate(parts) if ac]
        if not lin_idx:
            r = (e, {})
        elif len(lin_idx) > 1:
            raise DerivationError(f"{what} is not linear in {sorted(map(str, syms))}: product {e}")
        else:
            k = lin_idx[0]
            other = sp.Mul(*(a for i, a in enumerate(e.args) if i != k))
            a0, ac = parts[k]
            # a0 is usually 0: sympy's 0 * other asks whether every factor of `other` is
            # finite (a recursive assumptions query, 14 % of a chain's derivation); the
            # product is 0 for the finite expressions derived here
            r = (_ZERO if a0 is _ZERO else other * a0,
                 {s: other * c for s, c in ac.items()})
    else:
        parts = [_lin(a, syms, cache, what) for a in e.args]
        if any(ac for _, ac in parts):
            raise DerivationError(f"{what} is not linear in {sorted(map(str, syms))}: {e}")
        r = (e, {})
    cache[e] = r
    return r


def memo_free_symbols(expr, cache: Memo | None = None) -> frozenset:
    """``expr.free_symbols`` visiting each distinct subexpression once."""
    if cache is None:
        cache = Memo()
    return _fs(sp.sympify(expr, strict=True), cache)


def _fs(e, cache):
    hit = cache.get(e)
    if hit is not None:
        return hit
    if e.is_Symbol:
        r = frozenset((e,))
    elif not e.args:
        r = frozenset()
    else:
        r = frozenset().union(*(_fs(a, cache) for a in e.args))
    cache[e] = r
    return r


def symbols_in(exprs) -> set:
    """The union of ``e.free_symbols`` over `exprs`, each distinct subexpression visited once.

    One walk with one set of visited nodes: :func:`memo_free_symbols` keeps a set per node
    (what each subexpression reads), which for a 32-link chain's equations cost more than
    the walk by the number of symbols.
    """
    seen: set = set()
    out: set = set()
    stack = [sp.sympify(e, strict=True) for e in exprs]
    while stack:
        e = stack.pop()
        if e in seen:
            continue
        seen.add(e)
        if e.is_Symbol:
            out.add(e)
        elif e.args:
            stack.extend(e.args)
    return out


def dag_digest(exprs, h=None):
    """A SHA-256 digest of expressions, each distinct subexpression serialised once.

    Equal digests mean structurally equal expressions (the node list in
    post-order: class name, atom text or argument ids), without expanding the
    shared subexpressions into a tree as ``srepr`` does.
    """
    h = h or hashlib.sha256()
    ids: dict = {}

    def visit(e):
        k = ids.get(e)
        if k is not None:
            return k
        if not e.args:
            text = f"{type(e).__name__}:{e!r}"
            if e.is_Symbol:
                text += f":{sorted(e.assumptions0.items())}"
        else:
            text = f"{type(e).__name__}(" + ",".join(str(visit(a)) for a in e.args) + ")"
        k = len(ids)
        ids[e] = k
        h.update(text.encode())
        h.update(b";")
        return k

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 100000))
    try:
        roots = [visit(sp.sympify(e, strict=True)) for e in exprs]
    finally:
        sys.setrecursionlimit(old)
    h.update(("roots:" + ",".join(map(str, roots))).encode())
    return h.hexdigest()


def tree_size(expr, cache: Memo | None = None) -> int:
    """Number of nodes of `expr` written out as a tree (shared subexpressions counted each time)."""
    if cache is None:
        cache = Memo()

    def size(e):
        hit = cache.get(e)
        if hit is not None:
            return hit
        r = 1 + sum(size(a) for a in e.args)
        cache[e] = r
        return r

    return size(sp.sympify(expr, strict=True))


def fast_str(expr, cache: Memo | None = None, names: dict | None = None) -> str:
    """A string :func:`bondgraph.expressions.parse_expression` reads back to `expr`, built once
    per distinct subexpression.

    Composite operands are parenthesised; Add terms keep their internal order
    (no sorting), which is what makes ``sympy.sstr`` slow on large expressions.
    A subexpression found in `names` (expression -> name) is written as its name,
    except `expr` itself (so a named subexpression's own definition is its body).
    """
    if cache is None:
        cache = Memo()
    names = names or {}
    root = sp.sympify(expr, strict=True)

    def atom_str(e):
        if e.is_Rational and not e.is_Integer:
            return f"({e.p}/{e.q})"
        if e.is_Float:
            return repr(float(e))
        if e is sp.E:
            return "exp(1)"
        return str(e)

    def s(e):
        if e is not root and e in names:
            return names[e]
        hit = cache.get(e)
        if hit is not None:
            return hit
        if not e.args:
            r = atom_str(e)
        elif e.is_Add:
            r = " + ".join(p(a) for a in e.args)
        elif e.is_Mul:
            r = "*".join(p(a) for a in e.args)
        elif e.is_Pow:
            r = f"{p(e.args[0])}**{p(e.args[1])}"
        elif isinstance(e, sp.Piecewise):
            *pairs, (last, cond) = e.args
            r = s(last)
            for ex, c in reversed(pairs):
                r = f"where({contract_str(c)}, {s(ex)}, {r})"
        elif isinstance(e, sp.Function):
            r = f"{type(e).__name__}({', '.join(s(a) for a in e.args)})"
        else:
            r = contract_str(e)
        cache[e] = r
        return r

    def p(e):
        r = s(e)
        if e is not root and e in names:
            return r
        if e.args or (e.is_Number and e.is_negative) or (e.is_Rational and not e.is_Integer):
            return f"({r})"
        return r

    return s(root)


def name_shared(exprs, taken) -> list:
    """``[(subexpression, name)]`` of :func:`shared_subexpressions`, named ``cse0``, ``cse1``,
    ... in dependency order; the prefix is lengthened while a name in `taken` starts with it."""
    prefix = "cse"
    while any(k.startswith(prefix) for k in taken):
        prefix += "_"
    return [(e, f"{prefix}{k}") for k, e in enumerate(shared_subexpressions(exprs))]


def shared_subexpressions(exprs, *, min_size: int = 12) -> list:
    """The subexpressions worth naming to write `exprs` without repeating any: each used
    more than once (by distinct parents, or as two of `exprs`) and at least `min_size`
    nodes as a tree. In dependency order (every one after those it contains).

    Written out as trees, the equations of a closed chain grow exponentially (the solved
    loop is shared many times over); named, they stay the size of the expression graph.
    """
    uses, order = Memo(), []

    def visit(e):
        if e in uses:
            uses[e] += 1
            return
        uses[e] = 1
        # a Piecewise's conditions are written out whole (fast_str), its branches shared
        for a in ([ex for ex, _ in e.args] if isinstance(e, sp.Piecewise) else e.args):
            visit(a)
        order.append(e)

    for e in exprs:
        visit(sp.sympify(e, strict=True))
    size = Memo()
    return [e for e in order if e.args and uses[e] > 1 and isinstance(e, sp.Expr)
            and tree_size(e, size) >= min_size]
