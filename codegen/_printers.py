"""Printers from planned statements (:mod:`codegen._symbolic`) to Python or C source.

Both printers write small integer powers as products (``x**3 -> x*x*x``,
``x**-2 -> 1.0/(x*x)``) so that the numba kernel and the exported C agree to
rounding, and print ``Heaviside`` and ``sign`` as conditional expressions.
"""

from __future__ import annotations

import re

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter

from ._symbolic import GUARD_TOL

__all__ = ["py_expr", "c_expr", "py_kernel", "py_kernel_body", "c_kernel_body", "used_inputs"]

_MAX_UNROLL = 8


def _int_pow(printer, expr):
    """Return the product form of ``b**n`` for a small integer ``n``, else None."""
    b, e = expr.base, expr.exp
    if e.is_Integer and 1 <= abs(int(e)) <= _MAX_UNROLL:
        n = abs(int(e))
        base = printer.parenthesize(b, 100)  # always parenthesise compound bases
        body = "*".join([base] * n)
        if n > 1:
            body = f"({body})"
        return body if e > 0 else f"(1.0/{body})"
    if e == sp.S.Half:
        return f"{printer._sqrt()}({printer._print(b)})"
    if e == -sp.S.Half:
        return f"(1.0/{printer._sqrt()}({printer._print(b)}))"
    return None


class _PyPrinter(PythonCodePrinter):
    def _sqrt(self):
        return "math.sqrt"

    def _print_Pow(self, expr, rational=False):
        s = _int_pow(self, expr)
        return s if s is not None else super()._print_Pow(expr, rational)

    def _print_Integer(self, expr):
        return f"{int(expr)}.0"

    def _print_Rational(self, expr):
        return f"({int(expr.p)}.0/{int(expr.q)}.0)"

    def _print_Heaviside(self, expr):
        a = self._print(expr.args[0])
        h0 = expr.args[1] if len(expr.args) > 1 else sp.S.Half
        return f"(1.0 if {a} > 0.0 else (0.0 if {a} < 0.0 else {self._print(sp.Float(h0))}))"

    def _print_sign(self, expr):
        a = self._print(expr.args[0])
        return f"(1.0 if {a} > 0.0 else (-1.0 if {a} < 0.0 else 0.0))"

    def _print_Max(self, expr):
        return "max(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Min(self, expr):
        return "min(" + ", ".join(self._print(a) for a in expr.args) + ")"


class _CPrinter(C99CodePrinter):
    def _sqrt(self):
        return "sqrt"

    def _print_Pow(self, expr, rational=False):
        s = _int_pow(self, expr)
        return s if s is not None else super()._print_Pow(expr)

    def _print_Heaviside(self, expr):
        a = self._print(expr.args[0])
        h0 = expr.args[1] if len(expr.args) > 1 else sp.S.Half
        return f"(({a}) > 0.0 ? 1.0 : (({a}) < 0.0 ? 0.0 : {self._print(sp.Float(h0))}))"

    def _print_sign(self, expr):
        a = self._print(expr.args[0])
        return f"(({a}) > 0.0 ? 1.0 : (({a}) < 0.0 ? -1.0 : 0.0))"


_PY = _PyPrinter({"fully_qualified_modules": True, "standard": "python3"})
_C = _CPrinter()


def py_expr(e) -> str:
    """Python (numba) source of a scalar sympy expression."""
    return _PY.doprint(sp.sympify(e, strict=True))


#: Names a printed C expression may hold: generated symbols, math.h functions and constants.
_C_GENERATED = re.compile(r"(xs|us|ps|rd|cs|XD|M|C|F|B|D|iD|LD|L|U|iU|Z|S)_\d+(_\d+)?|tt|piv_tol")
_C_LIBM = frozenset(
    "sin cos tan asin acos atan atan2 sinh cosh tanh asinh acosh atanh exp exp2 expm1 log log2 "
    "log10 log1p sqrt cbrt fabs pow fmax fmin floor ceil fmod hypot erf erfc tgamma lgamma "
    "copysign M_PI M_E M_LN2 M_LN10 M_SQRT2 M_SQRT1_2 M_1_PI M_2_PI M_PI_2 M_PI_4 M_2_SQRTPI "
    "NAN INFINITY".split())
_C_NUMBER = re.compile(r"(?<![A-Za-z_0-9])\d+\.?\d*(?:[eE][+-]?\d+)?|(?<![A-Za-z_0-9])\.\d+(?:[eE][+-]?\d+)?")
_C_CHARS = re.compile(r"[^A-Za-z0-9_ .+\-*/(),<>=!?:&|]")


def check_c_text(text: str) -> str:
    """``text`` if it is a C expression over generated names only, else raise CodegenError.

    A guard for generated source: no comment, literal, preprocessor or unknown name can
    come through a printed expression.
    """
    from .errors import CodegenError

    bad = _C_CHARS.search(text)
    if bad or "//" in text or "/*" in text or "*/" in text:
        what = repr(bad.group(0)) if bad else "a comment"
        raise CodegenError(f"refusing to write C code from an expression that prints as "
                           f"{text[:80]!r}: it holds {what}")
    for name in re.findall(r"[A-Za-z_][A-Za-z_0-9]*", _C_NUMBER.sub(" ", text)):
        if name not in _C_LIBM and not _C_GENERATED.fullmatch(name):
            raise CodegenError(f"refusing to write C code with the name `{name}` (from an "
                               f"expression printed as {text[:80]!r}); only states, inputs, "
                               "parameters, t and math functions may appear")
    return text


def c_expr(e) -> str:
    """C99 source of a scalar sympy expression (checked by :func:`check_c_text`)."""
    from sympy.printing.codeprinter import PrintMethodNotImplementedError

    from .errors import CodegenError

    try:
        text = _C.doprint(sp.sympify(e, strict=True)).replace("\n", " ")
    except PrintMethodNotImplementedError as err:
        raise CodegenError(f"an expression cannot be written in C: {str(err).splitlines()[0]}") \
            from None
    return check_c_text(text)


def used_inputs(statements):
    """Names of ``xs_i``, ``us_i``, ``ps_i`` and ``tt`` that the statements read."""
    used = set()
    for s in statements:
        if s[0] in ("let", "out"):
            exprs = [s[2]]
        elif s[0] == "tol":
            exprs = s[2]
        elif s[0] in ("check", "guard"):
            used.add(s[1])
            continue
        else:
            continue
        for e in exprs:
            for sym in sp.sympify(e, strict=True).free_symbols:
                used.add(sym.name)
    return used


def _unpack(used, n_x, n_u, n_p):
    """(name, array, index) for every used state/input/parameter, in order."""
    out = []
    for arr, prefix, count in (("x", "xs_", n_x), ("u", "us_", n_u), ("p", "ps_", n_p)):
        for i in range(count):
            if f"{prefix}{i}" in used:
                out.append((f"{prefix}{i}", arr, i))
    return out


def py_kernel_body(statements, n_x, n_u, n_p) -> list:
    """Body lines (indented) of a Python kernel with ``t, x, u, p, out`` in scope."""
    used = used_inputs(statements)
    lines = []
    if "tt" in used:
        lines.append("    tt = t")
    for var, arr, i in _unpack(used, n_x, n_u, n_p):
        lines.append(f"    {var} = {arr}[{i}]")
    for s in statements:
        kind = s[0]
        if kind == "let":
            lines.append(f"    {s[1]} = {py_expr(s[2])}")
        elif kind == "tol":
            terms = [f"abs({py_expr(e)})" for e in s[2]]
            if not terms:
                lines.append(f"    {s[1]} = 0.0")
            elif len(terms) == 1:
                lines.append(f"    {s[1]} = {1e-12!r} * {terms[0]}")
            else:
                lines.append(f"    {s[1]} = {1e-12!r} * max({', '.join(terms)})")
        elif kind == "check":
            lines.append(f"    if abs({s[1]}) <= piv_tol:")
            lines.append(f"        return {s[2]}")
        elif kind == "guard":  # a closed chain at a singular configuration
            lines.append(f"    if not abs({s[1]}) > {GUARD_TOL!r}:")
            lines.append(f"        return {s[2]}")
        elif kind == "out":
            lines.append(f"    out[{s[1]}] = {py_expr(s[2])}")
    lines.append("    return 0")
    return lines


def py_kernel(name, statements, n_x, n_u, n_p, doc, c_abi=None, body=None):
    """Source of one numba kernel ``name(t, x, u, p, out) -> int``.

    With ``c_abi = (nx, nu, np, nout)`` (names or numbers of the array sizes), the
    kernel is a plain function ``name(t, x_ptr, u_ptr, p_ptr, out_ptr)`` on C
    pointers (wrapped with ``carray``), to be compiled as a numba ``cfunc``; the
    body is the same. ``body``: the lines of :func:`py_kernel_body`, if already printed.
    """
    if c_abi is None:
        lines = [
            "@leaf_kernel",
            f"def {name}(t, x, u, p, out):",
            "    " + repr(doc),  # user names reach generated source only through repr()
        ]
    else:
        lines = [
            f"def {name}(t, x_ptr, u_ptr, p_ptr, out_ptr):",
            "    " + repr(doc),
            f"    x = carray(x_ptr, ({c_abi[0]},))",
            f"    u = carray(u_ptr, ({c_abi[1]},))",
            f"    p = carray(p_ptr, ({c_abi[2]},))",
            f"    out = carray(out_ptr, ({c_abi[3]},))",
        ]
    lines.extend(py_kernel_body(statements, n_x, n_u, n_p) if body is None else body)
    return "\n".join(lines) + "\n"


def c_kernel_body(statements, n_x, n_u, n_p, indent="    "):
    """Body of a C function with ``t, x, u, p, out`` in scope, returning an int status."""
    used = used_inputs(statements)
    lines = []
    if "tt" in used:
        lines.append(f"{indent}const double tt = t;")
    for var, arr, i in _unpack(used, n_x, n_u, n_p):
        lines.append(f"{indent}const double {var} = {arr}[{i}];")
    for s in statements:
        kind = s[0]
        if kind == "let":
            lines.append(f"{indent}const double {s[1]} = {c_expr(s[2])};")
        elif kind == "tol":
            terms = [f"fabs({c_expr(e)})" for e in s[2]]
            if not terms:
                lines.append(f"{indent}const double {s[1]} = 0.0;")
            else:
                acc = terms[0]
                for tm in terms[1:]:
                    acc = f"fmax({acc}, {tm})"
                lines.append(f"{indent}const double {s[1]} = 1e-12 * {acc};")
        elif kind == "check":
            lines.append(f"{indent}if (fabs({s[1]}) <= piv_tol) return {s[2]};")
        elif kind == "guard":  # a closed chain at a singular configuration
            lines.append(f"{indent}if (!(fabs({s[1]}) > {GUARD_TOL!r})) return {s[2]};")
        elif kind == "out":
            lines.append(f"{indent}out[{s[1]}] = {c_expr(s[2])};")
    lines.append(f"{indent}return 0;")
    return "\n".join(lines) + "\n"
