"""Expression DAGs: shared nodes named once (common subexpressions), and numeric evaluation.

The equations of a mechanism share subexpressions everywhere (a body's velocity
enters every bond downstream of it); sympy keeps one object per distinct
subexpression, so the equations are a DAG whose size grows as the square of the
number of links of a chain while the same equations written as trees grow much
faster. This module works on that DAG directly:

- :class:`Dag` counts the users of every distinct node of a set of roots (the
  entries of ``M``, ``F``, the outputs and the event functions together) and
  names the nodes used more than once (``cs_0``, ``cs_1``, ...), the arguments
  of nodes that read them several times (``sign``), and nodes whose inline text
  would nest too deeply. Everything else is written inline by
  :mod:`codegen._render`. This is common-subexpression elimination in time
  linear in the DAG (sympy's ``cse`` also factors sums and products by search,
  which took most of the code-generation time of larger models and brought
  nothing the C compiler does not do itself).
- :class:`Walker` hands out, statement by statement of one kernel, the named
  nodes it must compute first, each just before its first use.
- :func:`evaluate` evaluates expressions at a point, each distinct node once.
"""

from __future__ import annotations

import math

import sympy as sp

from ._render import needs_named_args
from .errors import CodegenError

__all__ = ["Dag", "Walker", "evaluate"]

#: Inline text deeper than this many nested nodes gets a name (keeps lines and the
#: parser's nesting small).
MAX_INLINE_DEPTH = 12


def _atomic(e) -> bool:
    return e.is_Symbol or e.is_Number or e.is_NumberSymbol or not e.args


def _children(e):
    """The arguments of ``e`` to walk (a Piecewise's pairs, a relational's sides)."""
    return e.args


class Dag:
    """The distinct nodes of `roots`, with names for the shared ones.

    Parameters
    ----------
    roots : iterable of sympy.Basic
        Every expression any kernel writes (each counts as one user of itself).
    prefix : str
        Prefix of the names (``cs_``).
    rates : collection of sympy.Symbol
        Symbols known only after the solve (the rates ``rd_i``).

    Attributes
    ----------
    names : dict
        Named node -> name, in the order of definition (dependencies first).
    """

    def __init__(self, roots, prefix: str = "cs_", rates=()):
        uses: dict = {}
        order: list = []
        rates = frozenset(rates)
        rated: set = set()
        # iterative post-order walk: each distinct node once
        for root in roots:
            if root in uses:
                uses[root] += 1
                continue
            stack = [(root, False)]
            while stack:
                e, done = stack.pop()
                if done:
                    order.append(e)
                    if e in rates or any(a in rated for a in e.args):
                        rated.add(e)
                    continue
                if e in uses:
                    uses[e] += 1
                    continue
                uses[e] = 1
                stack.append((e, True))
                for a in reversed(_children(e)):
                    if a in uses:
                        uses[a] += 1
                    else:
                        stack.append((a, False))
            # the root's own count: the walk counted it once as discovered
        self.uses = uses
        self.order = order
        self.rated = rated
        must = set()
        for e in order:
            if not _atomic(e) and needs_named_args(e):
                must.update(a for a in e.args if not _atomic(a) and isinstance(a, sp.Expr))
        names: dict = {}
        depth: dict = {}
        k = 0
        for e in order:
            if _atomic(e):
                continue
            d = 1 + max((depth.get(a, 0) for a in e.args if a not in names), default=0)
            if isinstance(e, sp.Expr) and (uses[e] > 1 or e in must or d > MAX_INLINE_DEPTH):
                names[e] = f"{prefix}{k}"
                k += 1
                d = 0
            depth[e] = d
        self.names = names

    def walker(self):
        """A :class:`Walker` over this DAG (one per kernel)."""
        return Walker(self.names)


class Walker:
    """The named nodes one kernel must compute, handed out as its statements need them.

    :meth:`defs` of a statement's expression returns the named nodes it reads that no
    earlier statement of the kernel read, in dependency order. Defining each value just
    before its first use keeps the kernel's live values few, which is what the C
    compiler's register allocator spends its time on in a long function.

    Attributes
    ----------
    symbols : set
        Every symbol reached (states, inputs, parameters, rates, ``tt``).
    """

    def __init__(self, names):
        self.names = names
        self.seen = set()
        self.symbols = set()

    def defs(self, root) -> list:
        names, seen, out = self.names, self.seen, []
        if root in seen:
            return out
        stack = [(root, False)]
        while stack:
            e, done = stack.pop()
            if done:
                if e in names:
                    out.append(e)
                continue
            if e in seen:
                continue
            seen.add(e)
            if e.is_Symbol:
                self.symbols.add(e)
                continue
            stack.append((e, True))
            for a in reversed(e.args):
                if a not in seen:
                    stack.append((a, False))
        return out


_FUNCS = {
    sp.sin: math.sin, sp.cos: math.cos, sp.tan: math.tan, sp.asin: math.asin,
    sp.acos: math.acos, sp.atan: math.atan, sp.sinh: math.sinh, sp.cosh: math.cosh,
    sp.tanh: math.tanh, sp.exp: math.exp, sp.log: math.log, sp.Abs: abs,
    sp.atan2: math.atan2, sp.asinh: math.asinh, sp.acosh: math.acosh, sp.atanh: math.atanh,
}


def _numeric_rule(e) -> bool:
    """Whether :func:`_value` evaluates node `e` from its arguments."""
    return (e.is_Add or e.is_Mul or e.is_Pow or e.func in _FUNCS
            or isinstance(e, (sp.sign, sp.Heaviside, sp.Max, sp.Min)))


def _value(e, args):
    """The float value of node `e` from the values of its arguments."""
    if e.is_Add:
        return math.fsum(args)
    if e.is_Mul:
        r = 1.0
        for a in args:
            r *= a
        return r
    if e.is_Pow:
        b, x = args
        try:
            return math.nan if (b < 0 and x != int(x)) else float(b ** x)
        except ZeroDivisionError:
            return math.inf
        except OverflowError:
            return math.inf
    f = _FUNCS.get(e.func)
    if f is not None:
        try:
            return float(f(*args))
        except (ValueError, OverflowError):
            return math.nan
    if isinstance(e, sp.sign):
        return 0.0 if args[0] == 0 else math.copysign(1.0, args[0])
    if isinstance(e, sp.Heaviside):
        h0 = args[1] if len(args) > 1 else 0.5
        return 1.0 if args[0] > 0 else (0.0 if args[0] < 0 else h0)
    if isinstance(e, sp.Max):
        return max(args)
    return min(args)


def evaluate(exprs, values: dict) -> list:
    """Float values of `exprs` with the symbols set to `values` (symbol -> float).

    Each distinct node is evaluated once. A node without a numeric rule here (a
    Piecewise, say) is evaluated by sympy with the symbols' values.

    Raises
    ------
    CodegenError
        If an expression holds a symbol that `values` does not give.
    """
    memo: dict = {}

    def visit(root):
        stack = [(root, False)]
        while stack:
            e, done = stack.pop()
            if e in memo:
                continue
            if e.is_Symbol:
                if e not in values:
                    raise CodegenError(f"no value for `{e}` to evaluate an expression at")
                memo[e] = float(values[e])
            elif e.is_Number or e.is_NumberSymbol:
                memo[e] = float(e) if e.is_real else math.nan
            elif not _numeric_rule(e):
                memo[e] = _by_sympy(e, values)
            elif done:
                memo[e] = _value(e, [memo[a] for a in e.args])
            else:
                stack.append((e, True))
                stack.extend((a, False) for a in e.args if a not in memo)
        return memo[root]

    return [visit(sp.sympify(e, strict=True)) for e in exprs]


def _by_sympy(e, values):
    """Value of a node without a numeric rule: sympy on the numbers."""
    try:
        return float(e.xreplace({s: sp.Float(values[s]) for s in e.free_symbols
                                 if s in values}).evalf())
    except (TypeError, ValueError):
        return math.nan
