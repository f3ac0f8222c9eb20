"""The safe expression parser: every string that becomes an expression goes through here.

``sympy.sympify`` and ``sympy.parse_expr`` call Python's ``eval``, so a model
file, a parameter default or a JSON document could run code through them. This
parser never evaluates anything: it reads the text with ``ast.parse`` (which
only parses) and builds the sympy expression itself, node by node, from a
whitelist:

- numbers: integers and decimal or scientific floats (finite, at most 1e300,
  integers at most 2**53 in magnitude);
- names from an explicit table (states, parameters, inputs, ``t``, ...), and
  dotted names ``thigh.m`` when the table holds them;
- the operators ``+ - * / **`` and unary ``-`` / ``+``;
- calls of the functions in :data:`FUNCTIONS` with positional arguments;
- ``where(condition, a, b)`` (``a`` where the condition holds, else ``b``) with
  the comparisons ``< <= > >=`` and ``and``, ``or``, ``not`` in the condition;
- the constant ``pi``.

Everything else (attributes of non-names, subscripts, strings, lambdas,
comprehensions, keywords, ``==``, ``^``, ...) is refused with its column. The
text must be ASCII (Python would silently merge ``ｍ`` with ``m``), at most
:data:`MAX_LENGTH` characters and :data:`MAX_DEPTH` levels of nesting, checked
before anything is built.

Identifiers (:func:`check_identifier`) are ASCII letters, digits and ``_``, do
not start with a digit, and are neither Python keywords nor reserved
(:data:`RESERVED`: ``t``, ``pi``, the function names).

Example
-------
>>> import sympy as sp
>>> m, k = sp.symbols("m k")
>>> parse_expression("sqrt(k/m) * 2", {"m": m, "k": k}, what="example")
2*sqrt(k/m)
"""

from __future__ import annotations

import ast
import difflib
import keyword
import math
import re

import sympy as sp

from .errors import ModelError

__all__ = [
    "parse_expression",
    "check_identifier",
    "is_identifier",
    "as_expr",
    "contract_str",
    "FUNCTIONS",
    "RESERVED",
    "MAX_LENGTH",
    "MAX_DEPTH",
]

#: Longest expression text accepted (characters).
MAX_LENGTH = 20_000
#: Deepest nesting accepted (parentheses and operator chains).
MAX_DEPTH = 60
#: Largest magnitude of a numeric literal.
MAX_NUMBER = 1e300
_MAX_INT = 2**53


def _where(cond, a, b):
    return sp.Piecewise((a, cond), (b, True))


def _heaviside(x):
    return sp.Heaviside(x, sp.S.Half)


#: Whitelisted functions: name -> (sympy callable, allowed argument counts; None = 2 or more).
FUNCTIONS = {
    "sin": (sp.sin, (1,)),
    "cos": (sp.cos, (1,)),
    "tan": (sp.tan, (1,)),
    "asin": (sp.asin, (1,)),
    "acos": (sp.acos, (1,)),
    "atan": (sp.atan, (1,)),
    "atan2": (sp.atan2, (2,)),
    "sinh": (sp.sinh, (1,)),
    "cosh": (sp.cosh, (1,)),
    "tanh": (sp.tanh, (1,)),
    "exp": (sp.exp, (1,)),
    "log": (sp.log, (1,)),
    "sqrt": (sp.sqrt, (1,)),
    "abs": (sp.Abs, (1,)),
    "sign": (sp.sign, (1,)),
    "heaviside": (_heaviside, (1,)),
    "min": (sp.Min, None),
    "max": (sp.Max, None),
    "where": (_where, (3,)),
}
#: Spellings of the same functions that sympy's printers use (accepted when reading equations).
_ALIASES = {"Abs": "abs", "Max": "max", "Min": "min", "Heaviside": "heaviside"}

#: Names no parameter, input, state or displacement may take.
RESERVED = frozenset({"t", "pi", *FUNCTIONS, *_ALIASES})

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def is_identifier(name) -> bool:
    """Whether `name` is an ASCII identifier that is not a Python keyword."""
    return isinstance(name, str) and bool(_IDENT.match(name)) and not keyword.iskeyword(name)


def check_identifier(name, what: str, *, dotted: bool = False, reserved=RESERVED) -> str:
    """Check a user-given name; return it, or raise :class:`ModelError` saying what to change.

    Parameters
    ----------
    name : str
    what : str
        What the name is for, e.g. ``"parameter"`` or ``"model file field bodies.crank"``.
    dotted : bool
        Allow namespaced names ``thigh.m`` (each part an identifier).
    reserved : collection of str
        Names refused (default :data:`RESERVED`); each dotted part is checked.
    """
    if not isinstance(name, str) or not name:
        raise ModelError(f"{what}: a name must be a non-empty string, got {name!r}")
    shown = name if len(name) <= 60 else name[:57] + "..."
    if not name.isascii():
        bad = next(ch for ch in name if not ch.isascii())
        raise ModelError(
            f"{what} {shown!r}: names must be ASCII (letters, digits, '_'); found {bad!r} "
            f"(U+{ord(bad):04X}); rename it")
    parts = name.split(".") if dotted else [name]
    for part in parts:
        if not _IDENT.match(part):
            rule = ("letters, digits and '_' (and '.' between parts)" if dotted
                    else "letters, digits and '_'")
            raise ModelError(
                f"{what} {shown!r}: names may use {rule} and may not start with a digit; "
                f"rename it")
        if keyword.iskeyword(part):
            raise ModelError(f"{what} {shown!r}: {part!r} is a Python keyword; rename it")
        if part in reserved:
            raise ModelError(
                f"{what} {shown!r}: {part!r} is reserved (time `t`, the constant `pi` and the "
                f"function names {', '.join(sorted(FUNCTIONS))}); rename it")
    return name


def as_expr(value, what: str = "value"):
    """A sympy object from a number or sympy object; strings are refused (never parsed here).

    Use this instead of ``sympy.sympify`` for values that are already built.
    """
    if isinstance(value, str):
        raise ModelError(
            f"{what}: got the string {value[:60]!r} where an expression object was expected; "
            "parse text with bondgraph.expressions.parse_expression")
    if isinstance(value, bool):
        raise ModelError(f"{what}: expected a number or an expression, got {value!r}")
    try:
        return sp.sympify(value, strict=True)
    except sp.SympifyError as err:
        raise ModelError(f"{what}: expected a number or an expression, got {value!r}") from err


def _shorten(text: str, n: int = 80) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


class _Refused(Exception):
    def __init__(self, message: str, node=None):
        super().__init__(message)
        self.message = message
        self.col = getattr(node, "col_offset", None)


def _depth(text: str) -> int:
    depth = best = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            best = max(best, depth)
        elif ch in ")]}":
            depth -= 1
    return best


def parse_expression(text, names, *, what: str = "expression", functions=None,
                     max_length: int = MAX_LENGTH, unknown=None):
    """Parse `text` into a sympy expression without evaluating any code.

    Parameters
    ----------
    text : str, int or float
        The expression (numbers are accepted as they are).
    names : mapping of str -> sympy.Basic
        The names in scope and what each stands for. Dotted keys (``thigh.m``)
        are reachable as dotted names.
    what : str
        What is parsed, for messages (``"C 'spring' `stiffness`"``).
    functions : collection of str, optional
        Function names allowed (default: all of :data:`FUNCTIONS`).
    max_length : int
        Longest text accepted (default :data:`MAX_LENGTH`, for text people write;
        machine-written equations may pass more).
    unknown : callable (name) -> str, optional
        The message for an unknown name (default ``"unknown name 'x'"``); a
        close match from `names` is suggested after it.

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ModelError
        Naming `what`, the problem, its column and the text.
    """
    if isinstance(text, bool):
        raise ModelError(f"{what}: expected a number or an expression, got {text!r}")
    if isinstance(text, int):
        return _number(text, what)
    if isinstance(text, float):
        return _number(text, what)
    if not isinstance(text, str):
        raise ModelError(f"{what}: expected an expression string or a number, got "
                         f"{type(text).__name__}")
    if len(text) > max_length:
        raise ModelError(f"{what}: the expression is {len(text)} characters long; the limit is "
                         f"{max_length}; split it with intermediate parameters")
    if not text.isascii():
        i, ch = next((i, ch) for i, ch in enumerate(text) if not ch.isascii())
        raise ModelError(
            f"{what}: non-ASCII character {ch!r} (U+{ord(ch):04X}) at column {i + 1} of "
            f"{_shorten(text)!r}; expressions use ASCII only")
    if not text.strip():
        raise ModelError(f"{what}: the expression is empty")
    if _depth(text) > MAX_DEPTH:
        raise ModelError(f"{what}: the expression nests deeper than {MAX_DEPTH} levels; "
                         "simplify it")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as err:
        col = f" at column {err.offset}" if err.offset else ""
        raise ModelError(f"{what}: cannot parse {_shorten(text)!r}{col} ({err.msg})") from None
    except (RecursionError, MemoryError, ValueError) as err:
        raise ModelError(f"{what}: cannot parse {_shorten(text)!r} ({type(err).__name__})") from None
    allowed = set(FUNCTIONS) if functions is None else set(functions)
    builder = _Builder(names, allowed, unknown, text.strip())
    try:
        return builder.build(tree.body, 0)
    except _Refused as err:
        col = f" at column {err.col + 1}" if err.col is not None else ""
        raise ModelError(f"{what}: {err.message}{col} in {_shorten(text)!r}") from None
    except RecursionError:
        raise ModelError(f"{what}: the expression nests too deeply; simplify it") from None


def _number(v, what):
    if isinstance(v, int):
        if abs(v) > _MAX_INT:
            raise ModelError(f"{what}: the integer {_shorten(str(v), 30)} is too large "
                             f"(limit 2**53); write it as a float, e.g. 1e20")
        return sp.Integer(v)
    if not math.isfinite(v):
        raise ModelError(f"{what}: the number {v!r} is not finite")
    if abs(v) > MAX_NUMBER:
        raise ModelError(f"{what}: the number {v!r} is too large (limit {MAX_NUMBER:g})")
    return sp.Float(v)


_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CMPOPS = {ast.Lt: sp.StrictLessThan, ast.LtE: sp.LessThan, ast.Gt: sp.StrictGreaterThan,
           ast.GtE: sp.GreaterThan}
_HINTS = {ast.BitXor: "use ** for powers", ast.FloorDiv: "use / for division",
          ast.Mod: "the remainder is not supported", ast.MatMult: "matrix products are not supported"}


def _constant_problem(e) -> str | None:
    """Why the constant (free of symbols) `e` is not a finite real double, else None."""
    if e.is_Number:
        if e in (sp.nan, sp.zoo, sp.oo, -sp.oo):
            return "is not a finite number"
        v = float(e)
        return None if math.isfinite(v) and abs(v) <= _MAX_DOUBLE else (
            "is beyond the range of a double (about 1.8e308)")
    try:
        v = complex(sp.N(e, 17))
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return "is not a finite real number"
    if not (math.isfinite(v.real) and math.isfinite(v.imag)):
        return "is not finite (or beyond the range of a double, about 1.8e308)"
    if v.imag != 0 and abs(v.imag) > 1e-12 * max(abs(v.real), 1.0):
        return f"is not a real number (it is {v.real:.6g}{v.imag:+.6g}i)"
    return None


_MAX_DOUBLE = 1.7976931348623157e308
_LITERAL_OK = re.compile(r"[0-9.eE+-]*\Z")


class _Later:
    """The text of a node, or `default`, found only when a message needs it."""

    __slots__ = ("builder", "node", "default")

    def __init__(self, builder, node, default):
        self.builder, self.node, self.default = builder, node, default

    def __str__(self) -> str:
        return self.builder.literal_text(self.node) or self.default


class _Builder:
    def __init__(self, names, functions, unknown=None, text=""):
        self.names = names
        self.functions = functions
        self.unknown = unknown
        self.text = text

    def literal_text(self, node) -> str:
        # the text is ASCII (checked before), so the offsets count characters; on one line
        # (nearly always) a slice, where ast.get_source_segment splits the text each call
        if "\n" not in self.text and "\r" not in self.text:
            a, b = node.col_offset, node.end_col_offset
            if getattr(node, "lineno", 1) == 1 == getattr(node, "end_lineno", 1) and \
                    a is not None and b is not None:
                return self.text[a:b]
        try:
            return ast.get_source_segment(self.text, node) or ""
        except (TypeError, ValueError, IndexError):
            return ""

    def checked(self, result, node, what):
        """`result` if each number in it (and the whole, when constant) is a finite real
        double; else refused, naming `what` (the text of the part)."""
        if getattr(result, "is_Boolean", False) or isinstance(result, sp.logic.boolalg.Boolean):
            return result
        if result.is_number:
            problem = _constant_problem(result)
        else:  # the numeric coefficient sympy folded in (m * 1e300 * 1e300 -> 1e600*m)
            coeff = (result.as_coeff_Mul()[0] if result.is_Mul else
                     result.as_coeff_Add()[0] if result.is_Add else None)
            problem = None if coeff is None else _constant_problem(coeff)
        if problem:
            raise _Refused(f"{_shorten(str(what), 60)!r} {problem}", node)
        return result

    def lookup(self, name, node):
        if name in self.names:
            v = self.names[name]
            return v if isinstance(v, sp.Basic) else as_expr(v, f"name {name!r}")
        if name == "pi":
            return sp.pi
        if name in self.functions or name in _ALIASES:
            raise _Refused(f"{name!r} is a function; call it, e.g. {name}(x)", node)
        known = [k for k in self.names if isinstance(k, str)]
        close = difflib.get_close_matches(name, known, n=3)
        hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
        head = self.unknown(name) if self.unknown else f"unknown name {name!r}"
        raise _Refused(f"{head}{hint}", node)

    def dotted(self, node):
        parts = []
        while isinstance(node, ast.Attribute):
            parts.append(node.attr)
            node = node.value
        if not isinstance(node, ast.Name):
            return None
        parts.append(node.id)
        return ".".join(reversed(parts))

    def build(self, node, depth, condition=False):
        if depth > MAX_DEPTH:
            raise _Refused(f"nesting deeper than {MAX_DEPTH} levels", node)
        d = depth + 1
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                kind = "a string" if isinstance(v, str) else repr(v)
                raise _Refused(f"{kind} is not allowed in an expression", node)
            seg = self.literal_text(node)
            if seg and not _LITERAL_OK.match(seg):
                raise _Refused(f"the number {seg!r} is not a plain decimal: hexadecimal, octal "
                               "and binary literals and '_' digit separators are not accepted; "
                               f"write it as {v!r}", node)
            try:
                return _number(v, "literal")
            except ModelError as err:
                raise _Refused(str(err).removeprefix("literal: "), node) from None
        if isinstance(node, ast.Name):
            return self.lookup(node.id, node)
        if isinstance(node, ast.Attribute):
            name = self.dotted(node)
            if name is None:
                raise _Refused("attribute access is not allowed", node)
            return self.lookup(name, node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return -self.build(node.operand, d)
            if isinstance(node.op, ast.UAdd):
                return self.build(node.operand, d)
            if isinstance(node.op, ast.Not) and condition:
                return sp.Not(self.build(node.operand, d, condition=True))
            raise _Refused(f"the operator {type(node.op).__name__} is not allowed", node)
        if isinstance(node, ast.BinOp):
            op = type(node.op)
            if op not in _BINOPS:
                hint = _HINTS.get(op, "allowed are + - * / **")
                raise _Refused(f"the operator {type(node.op).__name__} is not allowed ({hint})",
                               node)
            a = self.build(node.left, d)
            b = self.build(node.right, d)
            what = _Later(self, node, "the expression")  # the text only for a message
            if op is ast.Add:
                return self.checked(a + b, node, what)
            if op is ast.Sub:
                return self.checked(a - b, node, what)
            if op is ast.Mult:
                return self.checked(a * b, node, what)
            if op is ast.Div:
                if b == 0:
                    raise _Refused("division by zero", node)
                return self.checked(a / b, node, what)
            return self.checked(self.power(a, b, node), node, what)
        if isinstance(node, ast.Call):
            return self.call(node, d)
        if isinstance(node, ast.Compare) and condition:
            if len(node.ops) != 1:
                raise _Refused("chained comparisons are not allowed; use `and`", node)
            op = type(node.ops[0])
            if op not in _CMPOPS:
                raise _Refused("only the comparisons < <= > >= are allowed", node)
            return _CMPOPS[op](self.build(node.left, d), self.build(node.comparators[0], d))
        if isinstance(node, ast.BoolOp) and condition:
            args = [self.build(v, d, condition=True) for v in node.values]
            return sp.And(*args) if isinstance(node.op, ast.And) else sp.Or(*args)
        if isinstance(node, (ast.Compare, ast.BoolOp)):
            raise _Refused("comparisons are only allowed in the condition of where(c, a, b)", node)
        kind = {ast.Subscript: "subscripts", ast.Lambda: "lambdas", ast.IfExp: "if-expressions "
                "(use where(c, a, b))", ast.Tuple: "tuples", ast.List: "lists", ast.Dict: "dicts",
                ast.Set: "sets", ast.ListComp: "comprehensions", ast.GeneratorExp: "generators",
                ast.JoinedStr: "f-strings", ast.NamedExpr: "assignments", ast.Starred: "starred "
                "arguments", ast.Await: "await", ast.Yield: "yield"}.get(type(node))
        raise _Refused(f"{kind or type(node).__name__} not allowed in an expression", node)

    def power(self, a, b, node):
        if a.is_Number and b.is_Number:
            # sympy would evaluate 2**10**10 exactly: bound it
            fa, fb = float(a), float(b)
            if b.is_Integer and abs(int(b)) <= 64 and abs(fa) <= 1e6:
                return a ** b
            try:
                v = math.pow(fa, fb)
            except (OverflowError, ValueError):
                raise _Refused(f"the power {fa!r}**{fb!r} is not a finite real number",
                               node) from None
            if not math.isfinite(v) or abs(v) > MAX_NUMBER:
                raise _Refused(f"the power {fa!r}**{fb!r} is too large", node)
            return sp.Float(v)
        if b.is_Number and abs(float(b)) > 1e6:
            raise _Refused(f"the exponent {float(b)!r} is too large", node)
        return a ** b

    def call(self, node, d):
        fname = self.dotted(node.func) if isinstance(node.func, (ast.Name, ast.Attribute)) else None
        if fname is None:
            raise _Refused("only calls of named functions are allowed", node)
        canon = _ALIASES.get(fname, fname)
        if canon not in FUNCTIONS or canon not in self.functions:
            allowed = ", ".join(sorted(self.functions))
            close = difflib.get_close_matches(fname, list(self.functions), n=2)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise _Refused(f"unknown function {fname!r}{hint}; allowed: {allowed}", node)
        if node.keywords:
            raise _Refused(f"{fname}(): keyword arguments are not allowed", node)
        fn, arity = FUNCTIONS[canon]
        n = len(node.args)
        if (arity is None and n < 2) or (arity is not None and n not in arity):
            want = "2 or more" if arity is None else " or ".join(map(str, arity))
            raise _Refused(f"{fname}() takes {want} argument(s), got {n}", node)
        if canon == "where":
            cond = self.build(node.args[0], d, condition=True)
            if not isinstance(cond, (sp.core.relational.Relational, sp.logic.boolalg.Boolean)):
                raise _Refused("the first argument of where() must be a comparison", node)
            return fn(cond, self.build(node.args[1], d), self.build(node.args[2], d))
        args = [self.build(a, d) for a in node.args]
        return self.checked(fn(*args), node, _Later(self, node, f"{fname}(...)"))


class _ContractPrinter(sp.printing.str.StrPrinter):
    """Prints what :func:`parse_expression` reads back: ``abs``, ``max``, ``where(c, a, b)``."""

    def _print_Abs(self, expr):
        return f"abs({self._print(expr.args[0])})"

    def _print_Max(self, expr):
        return "max(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Min(self, expr):
        return "min(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Heaviside(self, expr):
        return f"heaviside({self._print(expr.args[0])})"

    def _print_Exp1(self, expr):
        return "exp(1)"

    def _print_Piecewise(self, expr):
        *pairs, (last, cond) = expr.args
        out = self._print(last) if cond == sp.true else None
        if out is None:
            raise ModelError(f"a piecewise expression without a default branch: {expr}")
        for e, c in reversed(pairs):
            out = f"where({self._print(c)}, {self._print(e)}, {out})"
        return out

    def _print_And(self, expr):
        return "(" + " and ".join(self._print(a) for a in expr.args) + ")"

    def _print_Or(self, expr):
        return "(" + " or ".join(self._print(a) for a in expr.args) + ")"

    def _print_Not(self, expr):
        return f"(not {self._print(expr.args[0])})"

    def _print_Float(self, expr):
        return repr(float(expr))


_CONTRACT = _ContractPrinter({"order": "none"})


def contract_str(expr) -> str:
    """The text of an expression in the form :func:`parse_expression` reads back exactly."""
    return _CONTRACT.doprint(as_expr(expr))
