"""Rendering sympy expression DAGs as Python (numba) or C99 source, one node at a time.

The kernels are written from expression DAGs whose shared nodes carry names
(:mod:`codegen._dag`). :func:`render` writes one node: its children that have a
name are written as that name, the others inline. It visits each node of the
text it writes once and never asks sympy to sort, simplify or rebuild anything,
so writing a kernel costs time linear in its size (sympy's own printers sort
every sum, which made printing a 16-link chain take seconds).

Both languages get the same operations in the same order, so the numba kernel
and the C kernel compute the same floating-point values (:mod:`codegen._cbuild`
builds without fast-math or FMA contraction):

- a sum is written in the order of its terms, ``a + b - c``;
- a product as ``coefficient*f1*f2/(g1*g2)``, the ``g`` being the factors with a
  negative exponent;
- small integer powers as products (``x**3 -> (x*x*x)``, ``x**-2`` a divisor
  ``x*x``), ``x**(1/2)`` as ``sqrt(x)``, other powers as ``pow``;
- numbers as the shortest decimal that reads back to the same double;
- ``sign``, ``Heaviside`` and ``Piecewise`` as conditional expressions,
  ``Max``/``Min`` as ``max``/``fmax``.

A name is only ever a generated one (``xs_3``, ``cs_12``, ``M_0_1``, ...):
:func:`render` refuses any other symbol, so no user text reaches the source
through an expression.
"""

from __future__ import annotations

import math
import re

import sympy as sp
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.pycode import PythonCodePrinter

from .errors import CodegenError

__all__ = ["render", "GENERATED_NAME", "PY", "C", "number_text", "needs_named_args"]

#: The names generated code may use for variables.
GENERATED_NAME = re.compile(
    r"(?:xs|us|ps|rd|cs|XD|M|C|F|B|D|iD|LD|L|U|iU|Z|S|G|JX|JZ|JY|JS)_\d+(?:_\d+)?|tt|piv_tol")

_MAX_UNROLL = 8


class _Lang:
    """Spellings of one target language."""

    def __init__(self, name, funcs, sqrt, absf, pow_fmt, pi, e, nan, inf, true, false,
                 and_, or_, not_):
        self.name = name
        self.funcs = funcs
        self.sqrt = sqrt
        self.abs = absf
        self.pow_fmt = pow_fmt
        self.pi, self.e, self.nan, self.inf = pi, e, nan, inf
        self.true, self.false = true, false
        self.and_, self.or_, self.not_ = and_, or_, not_

    def ternary(self, cond, a, b):
        if self.name == "py":
            return f"({a} if {cond} else {b})"
        return f"(({cond}) ? {a} : {b})"

    def maxmin(self, which, args):
        if self.name == "py":
            return f"{which}({', '.join(args)})"
        fn = "fmax" if which == "max" else "fmin"
        acc = args[0]
        for a in args[1:]:
            acc = f"{fn}({acc}, {a})"
        return acc


_UNARY = ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh",
          "acosh", "atanh", "exp", "log", "erf", "erfc")

PY = _Lang("py", {**{f: f"math.{f}" for f in _UNARY}, "atan2": "math.atan2",
                  "floor": "np.floor", "ceiling": "np.ceil", "gamma": "math.gamma"},
           "math.sqrt", "abs", "({b}**{e})", repr(math.pi), repr(math.e), "math.nan", "math.inf",
           "True", "False", "and", "or", "not ")
C = _Lang("c", {**{f: f for f in _UNARY}, "atan2": "atan2", "floor": "floor",
                "ceiling": "ceil", "gamma": "tgamma"},
          "sqrt", "fabs", "pow({b}, {e})", repr(math.pi), repr(math.e), "NAN", "INFINITY", "1", "0",
          "&&", "||", "!")

_REL = {sp.StrictLessThan: "<", sp.LessThan: "<=", sp.StrictGreaterThan: ">",
        sp.GreaterThan: ">=", sp.Equality: "==", sp.Unequality: "!="}


def number_text(e, lang) -> str:
    """A sympy number as a literal of ``lang`` (negative ones parenthesised)."""
    if e is sp.S.NaN or e is sp.S.ComplexInfinity:
        return lang.nan
    if e is sp.S.Infinity:
        return lang.inf
    if e is sp.S.NegativeInfinity:
        return f"(-{lang.inf})"
    if e is sp.S.Pi:
        return lang.pi
    if e is sp.S.Exp1:
        return lang.e
    if e.is_Integer:
        v = float(int(e))
    elif e.is_Rational:
        v = float(int(e.p)) / float(int(e.q)) if max(abs(e.p), e.q) < 2**53 else float(e)
    elif e.is_Float or e.is_NumberSymbol:
        v = float(e)
    else:
        raise CodegenError(f"the number {e} cannot be compiled (it is not real)")
    if not math.isfinite(v):
        return lang.nan if math.isnan(v) else (lang.inf if v > 0 else f"(-{lang.inf})")
    text = repr(v)
    return f"({text})" if v < 0 or text.startswith("-") else text


def needs_named_args(e) -> bool:
    """Whether the compound arguments of node `e` must be named (not written inline).

    ``sign`` and ``Heaviside`` read their argument up to three times, and nodes this
    module does not write itself are printed by sympy over named arguments.
    """
    return isinstance(e, (sp.sign, sp.Heaviside)) or (isinstance(e, sp.Expr) and not _handled(e))


def _handled(e) -> bool:
    if e.is_Add or e.is_Mul or e.is_Pow or e.is_Symbol or e.is_Number or e.is_NumberSymbol:
        return True
    if isinstance(e, (sp.Abs, sp.sign, sp.Heaviside, sp.Max, sp.Min, sp.Piecewise, sp.atan2)):
        return True
    return isinstance(e, sp.Function) and type(e).__name__ in PY.funcs


class _Renderer:
    """Writes nodes of one language with a ``names`` map (expression -> name)."""

    def __init__(self, lang, names):
        self.lang = lang
        self.names = names
        self._sym = {}

    # -- operands -------------------------------------------------------------------------
    def symbol(self, e):
        got = self._sym.get(e)
        if got is None:
            name = e.name
            if name.startswith("rd_"):
                name = "XD_" + name[3:]  # a rate is known once the solve has run
            if not GENERATED_NAME.fullmatch(name):
                raise CodegenError(
                    f"refusing to write code with the name `{e.name}`: only states, inputs, "
                    "parameters, rates, t and generated names may appear")
            self._sym[e] = got = name
        return got

    def operand(self, e):
        """``e`` as an operand of a product or power: a name, a literal, or parenthesised."""
        name = self.names.get(e)
        if name is not None:
            return name
        if e.is_Symbol:
            return self.symbol(e)
        if e.is_Number or e.is_NumberSymbol:
            return number_text(e, self.lang)
        text = self.node(e)
        # sums and products need parentheses; powers and calls write self-contained text
        return f"({text})" if (e.is_Add or e.is_Mul) else text

    def term(self, e):
        """``e`` as a term of a sum: (negative, text without the sign)."""
        if e in self.names:
            return False, self.names[e]
        if e.is_Mul and e.args[0].is_Number and e.args[0].is_negative:
            return True, self.mul(e, negate=True)
        if e.is_Number and e.is_negative:
            return True, number_text(-e, self.lang)
        return False, self.expr(e)

    def expr(self, e):
        """``e`` as a whole expression (a statement's right-hand side)."""
        name = self.names.get(e)
        if name is not None:
            return name
        if e.is_Symbol:
            return self.symbol(e)
        if e.is_Number or e.is_NumberSymbol:
            return number_text(e, self.lang)
        return self.node(e)

    # -- nodes ----------------------------------------------------------------------------
    def node(self, e):
        """The text of the compound node ``e`` itself (its own name not used)."""
        if e.is_Add:
            parts = []
            for k, a in enumerate(e.args):
                neg, text = self.term(a)
                if k == 0:
                    parts.append(f"-{text}" if neg else text)
                else:
                    parts.append(f" - {text}" if neg else f" + {text}")
            return "".join(parts)
        if e.is_Mul:
            if e.args[0].is_Number and e.args[0].is_negative:
                return f"-{self.mul(e, negate=True)}"
            return self.mul(e)
        if e.is_Pow:
            return self.power(e.base, e.exp)
        return self.function(e)

    def mul(self, e, negate=False):
        args = e.args
        coeff = None
        if args[0].is_Number:
            coeff, args = args[0], args[1:]
            if negate:
                coeff = -coeff
            if coeff == 1:
                coeff = None
        num, den = [], []
        for f in args:
            if f.is_Pow and f.exp.is_Number and f.exp.is_negative and f not in self.names:
                den.append(self.power(f.base, -f.exp))
            else:
                num.append(self.operand(f))
        if coeff is not None:
            num.insert(0, number_text(coeff, self.lang))
        text = "*".join(num) if num else "1.0"
        if den:
            d = den[0] if len(den) == 1 else "(" + "*".join(den) + ")"
            text = f"{text}/{d}"
        return text

    def power(self, b, ex):
        """``b**ex`` (``ex`` a sympy number or expression)."""
        lang = self.lang
        if ex.is_Integer and 1 <= abs(int(ex)) <= _MAX_UNROLL:
            n = abs(int(ex))
            base = self.operand(b)
            body = base if n == 1 else "(" + "*".join([base] * n) + ")"
            return body if ex > 0 else f"(1.0/{body})"
        if ex == sp.S.Half:
            return f"{lang.sqrt}({self.expr(b)})"
        if ex == -sp.S.Half:
            return f"(1.0/{lang.sqrt}({self.expr(b)}))"
        if b is sp.S.Exp1:
            return f"{lang.funcs['exp']}({self.expr(ex)})"
        return lang.pow_fmt.format(b=self.operand(b), e=self.operand(ex))

    def cond(self, c):
        lang = self.lang
        if c is sp.true:
            return lang.true
        if c is sp.false:
            return lang.false
        op = _REL.get(type(c))
        if op is not None:
            return f"({self.expr(c.args[0])} {op} {self.expr(c.args[1])})"
        if isinstance(c, sp.And):
            return "(" + f" {lang.and_} ".join(self.cond(a) for a in c.args) + ")"
        if isinstance(c, sp.Or):
            return "(" + f" {lang.or_} ".join(self.cond(a) for a in c.args) + ")"
        if isinstance(c, sp.Not):
            return f"({lang.not_}{self.cond(c.args[0])})"
        raise CodegenError(f"the condition {c} cannot be compiled")

    def function(self, e):
        lang = self.lang
        name = type(e).__name__
        if isinstance(e, sp.Abs):
            return f"{lang.abs}({self.expr(e.args[0])})"
        if isinstance(e, sp.sign):
            a = self.operand(e.args[0])
            return lang.ternary(f"{a} > 0.0", "1.0", lang.ternary(f"{a} < 0.0", "(-1.0)", "0.0"))
        if isinstance(e, sp.Heaviside):
            a = self.operand(e.args[0])
            h0 = e.args[1] if len(e.args) > 1 else sp.S.Half
            return lang.ternary(f"{a} > 0.0", "1.0",
                                lang.ternary(f"{a} < 0.0", "0.0", number_text(sp.Float(h0), lang)))
        if isinstance(e, (sp.Max, sp.Min)):
            return lang.maxmin("max" if isinstance(e, sp.Max) else "min",
                               [self.expr(a) for a in e.args])
        if isinstance(e, sp.Piecewise):
            text = lang.nan
            for ex, c in reversed(e.args):
                if c is sp.true:
                    text = self.expr(ex)
                else:
                    text = lang.ternary(self.cond(c), self.expr(ex), text)
            return text
        fn = lang.funcs.get(name)
        if fn is not None and isinstance(e, sp.Function):
            return f"{fn}({', '.join(self.expr(a) for a in e.args)})"
        return self.fallback(e)

    def fallback(self, e):
        """A node this module does not write: sympy's printer over its named arguments."""
        from sympy.printing.c import C99CodePrinter

        args = []
        for a in e.args:
            if a.is_Symbol or a.is_Number or a in self.names:
                args.append(sp.Symbol(self.expr(a)) if not a.is_Number else a)
            else:
                raise CodegenError(f"cannot compile the expression {e} (type {type(e).__name__})")
        try:
            node = e.func(*args)
            printer = (PythonCodePrinter({"fully_qualified_modules": True, "standard": "python3"})
                       if self.lang.name == "py" else C99CodePrinter())
            text = printer.doprint(node).replace("\n", " ")
        except (PrintMethodNotImplementedError, TypeError, ValueError) as err:
            raise CodegenError(
                f"an expression of type {type(e).__name__} cannot be compiled: "
                f"{str(err).splitlines()[0] if str(err) else e}") from None
        if "#" in text or "Not supported" in text:
            raise CodegenError(f"an expression of type {type(e).__name__} cannot be compiled "
                               f"to {'Python' if self.lang.name == 'py' else 'C'}: {e}")
        return f"({text})"


def render(e, names=None, lang=PY) -> str:
    """The source text of expression `e` in `lang` (:data:`PY` or :data:`C`).

    Parameters
    ----------
    e : sympy.Expr
    names : dict, optional
        Expression -> name of the nodes already assigned to variables; `e` itself is
        written as its name when it is in `names`.
    lang : {PY, C}
    """
    r = _Renderer(lang, names or {})
    return r.expr(sp.sympify(e, strict=True))


def renderer(lang, names):
    """A reusable renderer (its symbol spellings are memoised) for many statements."""
    return _Renderer(lang, names)
