"""Printers from planned statements (:mod:`codegen._symbolic`) to Python (numba) or C source.

Expressions are written by :mod:`codegen._render` (the same operations in the
same order in both languages, so the numba kernel and the C kernel agree to the
last bit on the same machine); this module writes the statements around them:
the unpacking of ``x``, ``u``, ``p``, the pivot checks and loop guards, the
unrolled or looped solve, and the outputs.
"""

from __future__ import annotations

import re

import sympy as sp

from ._render import PY, C, renderer
from ._symbolic import GUARD_TOL, PIVOT_RTOL
from .errors import CodegenError

__all__ = ["py_expr", "c_expr", "py_kernel", "py_kernel_body", "c_kernel_body",
           "check_c_text", "c_identifier", "c_string", "c_comment", "dyn_rows_table"]


def py_expr(e) -> str:
    """Python (numba) source of a scalar sympy expression."""
    return renderer(PY, {}).expr(sp.sympify(e, strict=True))


#: Names a printed C expression may hold: generated symbols, math.h functions and constants.
_C_GENERATED = re.compile(r"(xs|us|ps|rd|cs|XD|M|C|F|B|D|iD|LD|L|U|iU|Z|S|G|JX|JZ|JY|JS)_\d+(_\d+)?|tt|piv_tol")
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
    return check_c_text(renderer(C, {}).expr(sp.sympify(e, strict=True)))


_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary".split())


def c_identifier(name: str) -> str:
    """``name`` made a C identifier (non-alphanumerics to ``_``, no leading digit, no keyword)."""
    s = re.sub(r"[^0-9A-Za-z_]", "_", str(name))
    if not s or s[0].isdigit() or s in _C_KEYWORDS or s.startswith("__"):
        s = "m_" + s
    return s


_LITERAL_SAFE = frozenset(chr(c) for c in range(0x20, 0x7F)) - {'"', "\\", "?"}


def c_string(text: str) -> str:
    """``text`` as a C string literal: printable ASCII kept, every other byte as ``\\ooo``.

    Quotes, backslashes and ``?`` (trigraphs) are escaped, so no text can end the
    literal or splice a line.
    """
    out = []
    for ch in str(text):
        if ch in _LITERAL_SAFE:
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


_COMMENT_SAFE = frozenset(
    "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 _.,:;+-=()[]<>^!@$%&|~{}#'\"")


def c_comment(text: str) -> str:
    """``text`` for the inside of a ``/* */`` comment: anything else than letters, digits,
    blanks and plain punctuation (``*``, ``/``, ``\\``, ``?``, control characters,
    non-ASCII) becomes ``\\xNN``, so the text can neither close the comment nor break a line."""
    return "".join(ch if ch in _COMMENT_SAFE else "".join(f"\\x{b:02x}" for b in ch.encode())
                   for ch in str(text))


def _unpack(reads, n_x, n_u, n_p):
    """(name, array, index) for every read state/input/parameter, in order."""
    out = []
    for arr, prefix, count in (("x", "xs_", n_x), ("u", "us_", n_u), ("p", "ps_", n_p)):
        for i in range(count):
            if f"{prefix}{i}" in reads:
                out.append((f"{prefix}{i}", arr, i))
    return out


def _row_status(rows, var, lang):
    """Text of ``1 + rows[var]`` (a contiguous run of rows needs no table)."""
    if all(r == rows[0] + k for k, r in enumerate(rows)):
        return f"{1 + rows[0]} + {var}"
    table = "DYN_ROWS" if lang == "py" else "bl_dyn_rows"
    return f"1 + {table}[{var}]"


def emit_pivot_tolerance(put, m: int, py: bool) -> None:
    """Lines setting ``piv_tol``: PIVOT_RTOL times the largest diagonal entry of the m x m ``A``."""
    if py:
        put(0, "piv_tol = 0.0")
        put(0, f"for ii in range({m}):")
        put(1, f"piv_tol = max(piv_tol, abs(A[ii * {m + 1}]))")
        put(0, f"piv_tol = {PIVOT_RTOL!r} * piv_tol")
    else:
        put(0, "double piv_tol = 0.0;")
        put(0, f"for (int ii = 0; ii < {m}; ++ii) piv_tol = fmax(piv_tol, fabs(A[ii * {m + 1}]));")
        put(0, f"piv_tol = {PIVOT_RTOL!r} * piv_tol;")


def emit_ldlt_solve(put, m: int, status: str, py: bool) -> None:
    """Lines factoring the m x m ``A = L D L^T`` in place (L below the diagonal, D on it,
    L_jk D_k above it) and solving ``b`` with it; a pivot at or below ``piv_tol`` returns
    ``status``. Shared by the right-hand side's solve and the Jacobian's."""
    if py:
        put(0, f"for jj in range({m}):")
        put(1, f"dd = A[jj * {m} + jj]")
        put(1, "for kk in range(jj):")
        put(2, f"lk = A[jj * {m} + kk] * A[kk * {m + 1}]")
        put(2, f"A[kk * {m} + jj] = lk")
        put(2, f"dd -= A[jj * {m} + kk] * lk")
        put(1, "if abs(dd) <= piv_tol:")
        put(2, f"return {status}")
        put(1, f"A[jj * {m + 1}] = dd")
        put(1, "idd = 1.0 / dd")
        put(1, f"for ii in range(jj + 1, {m}):")
        put(2, f"ss = A[ii * {m} + jj]")
        put(2, "for kk in range(jj):")
        put(3, f"ss -= A[ii * {m} + kk] * A[kk * {m} + jj]")
        put(2, f"A[ii * {m} + jj] = ss * idd")
        put(0, f"for ii in range({m}):")
        put(1, "ss = b[ii]")
        put(1, "for kk in range(ii):")
        put(2, f"ss -= A[ii * {m} + kk] * b[kk]")
        put(1, "b[ii] = ss")
        put(0, f"for ii in range({m - 1}, -1, -1):")
        put(1, f"ss = b[ii] / A[ii * {m + 1}]")
        put(1, f"for kk in range(ii + 1, {m}):")
        put(2, f"ss -= A[kk * {m} + ii] * b[kk]")
        put(1, "b[ii] = ss")
    else:
        put(0, f"for (int jj = 0; jj < {m}; ++jj) {{")
        put(1, f"double dd = A[jj * {m} + jj];")
        put(1, "for (int kk = 0; kk < jj; ++kk) {")
        put(2, f"const double lk = A[jj * {m} + kk] * A[kk * {m + 1}];")
        put(2, f"A[kk * {m} + jj] = lk;")
        put(2, f"dd -= A[jj * {m} + kk] * lk;")
        put(1, "}")
        put(1, f"if (fabs(dd) <= piv_tol) return {status};")
        put(1, f"A[jj * {m + 1}] = dd;")
        put(1, "const double idd = 1.0 / dd;")
        put(1, f"for (int ii = jj + 1; ii < {m}; ++ii) {{")
        put(2, f"double ss = A[ii * {m} + jj];")
        put(2, f"for (int kk = 0; kk < jj; ++kk) ss -= A[ii * {m} + kk] * A[kk * {m} + jj];")
        put(2, f"A[ii * {m} + jj] = ss * idd;")
        put(1, "}")
        put(0, "}")
        put(0, f"for (int ii = 0; ii < {m}; ++ii) {{")
        put(1, "double ss = b[ii];")
        put(1, f"for (int kk = 0; kk < ii; ++kk) ss -= A[ii * {m} + kk] * b[kk];")
        put(1, "b[ii] = ss;")
        put(0, "}")
        put(0, f"for (int ii = {m - 1}; ii >= 0; --ii) {{")
        put(1, f"double ss = b[ii] / A[ii * {m + 1}];")
        put(1, f"for (int kk = ii + 1; kk < {m}; ++kk) ss -= A[kk * {m} + ii] * b[kk];")
        put(1, "b[ii] = ss;")
        put(0, "}")


def _solve_lines(sv, lang, ind):
    """The looped solve of a :class:`~codegen._symbolic.NumericSolve`, as source lines."""
    m = sv.m
    py = lang == "py"
    out = []

    def put(depth, text):
        out.append(ind + "    " * depth + text)

    end = "" if py else ";"
    status = _row_status(sv.rows, "jj" if sv.kind == "LDLT" else "kk", lang)
    emit_pivot_tolerance(put, m, py)
    if sv.kind == "LDLT":
        emit_ldlt_solve(put, m, status, py)
    else:
        # A = P L U with partial pivoting, b eliminated alongside, then back substitution
        if py:
            put(0, f"for kk in range({m}):")
            put(1, "pr = kk")
            put(1, f"amax = abs(A[kk * {m + 1}])")
            put(1, f"for ii in range(kk + 1, {m}):")
            put(2, f"av = abs(A[ii * {m} + kk])")
            put(2, "if av > amax:")
            put(3, "amax = av")
            put(3, "pr = ii")
            put(1, "if amax <= piv_tol:")
            put(2, f"return {status}")
            put(1, "if pr != kk:")
            put(2, f"for jj in range(kk, {m}):")
            put(3, f"tmp = A[kk * {m} + jj]")
            put(3, f"A[kk * {m} + jj] = A[pr * {m} + jj]")
            put(3, f"A[pr * {m} + jj] = tmp")
            put(2, "tmp = b[kk]")
            put(2, "b[kk] = b[pr]")
            put(2, "b[pr] = tmp")
            put(1, f"ipv = 1.0 / A[kk * {m + 1}]")
            put(1, f"for ii in range(kk + 1, {m}):")
            put(2, f"lk = A[ii * {m} + kk] * ipv")
            put(2, "if lk != 0.0:")
            put(3, f"for jj in range(kk + 1, {m}):")
            put(4, f"A[ii * {m} + jj] -= lk * A[kk * {m} + jj]")
            put(3, "b[ii] -= lk * b[kk]")
            put(0, f"for ii in range({m - 1}, -1, -1):")
            put(1, "ss = b[ii]")
            put(1, f"for jj in range(ii + 1, {m}):")
            put(2, f"ss -= A[ii * {m} + jj] * b[jj]")
            put(1, f"b[ii] = ss / A[ii * {m + 1}]")
        else:
            put(0, f"for (int kk = 0; kk < {m}; ++kk) {{")
            put(1, "int pr = kk;")
            put(1, f"double amax = fabs(A[kk * {m + 1}]);")
            put(1, f"for (int ii = kk + 1; ii < {m}; ++ii) {{")
            put(2, f"const double av = fabs(A[ii * {m} + kk]);")
            put(2, "if (av > amax) { amax = av; pr = ii; }")
            put(1, "}")
            put(1, f"if (amax <= piv_tol) return {status};")
            put(1, "if (pr != kk) {")
            put(2, f"for (int jj = kk; jj < {m}; ++jj) {{")
            put(3, f"const double tmp = A[kk * {m} + jj];")
            put(3, f"A[kk * {m} + jj] = A[pr * {m} + jj];")
            put(3, f"A[pr * {m} + jj] = tmp;")
            put(2, "}")
            put(2, "const double tmp = b[kk]; b[kk] = b[pr]; b[pr] = tmp;")
            put(1, "}")
            put(1, f"const double ipv = 1.0 / A[kk * {m + 1}];")
            put(1, f"for (int ii = kk + 1; ii < {m}; ++ii) {{")
            put(2, f"const double lk = A[ii * {m} + kk] * ipv;")
            put(2, "if (lk != 0.0) {")
            put(3, f"for (int jj = kk + 1; jj < {m}; ++jj) A[ii * {m} + jj] -= lk * A[kk * {m} + jj];")
            put(3, "b[ii] -= lk * b[kk];")
            put(2, "}")
            put(1, "}")
            put(0, "}")
            put(0, f"for (int ii = {m - 1}; ii >= 0; --ii) {{")
            put(1, "double ss = b[ii];")
            put(1, f"for (int jj = ii + 1; jj < {m}; ++jj) ss -= A[ii * {m} + jj] * b[jj];")
            put(1, f"b[ii] = ss / A[ii * {m + 1}];")
            put(0, "}")
    for a, name in enumerate(sv.xd):
        put(0, f"{'' if py else 'const double '}{name} = b[{a}]{end}")
    return out


def _body(plan, names, n_x, n_u, n_p, lang, indent):
    """The statements of a kernel with ``t, x, u, p, out`` in scope, returning its status."""
    py = lang == "py"
    r = renderer(PY if py else C, names)
    lines = []
    decl = "" if py else "const double "
    end = "" if py else ";"
    chk = (lambda s: s) if py else check_c_text
    if "tt" in plan.reads:
        lines.append(f"{indent}{decl}tt = t{end}")
    for var, arr, i in _unpack(plan.reads, n_x, n_u, n_p):
        lines.append(f"{indent}{decl}{var} = {arr}[{i}]{end}")
    for s in plan.statements:
        kind = s[0]
        if kind == "def":
            lines.append(f"{indent}{decl}{names[s[1]]} = {chk(r.node(s[1]))}{end}")
        elif kind == "let":
            lines.append(f"{indent}{decl}{s[1]} = {chk(r.expr(s[2]))}{end}")
        elif kind == "tol":
            terms = [chk(r.expr(e)) for e in s[2]]
            if py:
                terms = [f"abs({t})" for t in terms]
                if not terms:
                    value = "0.0"
                elif len(terms) == 1:
                    value = f"{PIVOT_RTOL!r} * {terms[0]}"
                else:
                    value = f"{PIVOT_RTOL!r} * max({', '.join(terms)})"
            else:
                terms = [f"fabs({t})" for t in terms]
                acc = terms[0] if terms else "0.0"
                for t in terms[1:]:
                    acc = f"fmax({acc}, {t})"
                value = f"{PIVOT_RTOL!r} * {acc}" if terms else "0.0"
            lines.append(f"{indent}{decl}{s[1]} = {value}{end}")
        elif kind == "check":
            if py:
                lines.append(f"{indent}if abs({s[1]}) <= piv_tol:")
                lines.append(f"{indent}    return {s[2]}")
            else:
                lines.append(f"{indent}if (fabs({s[1]}) <= piv_tol) return {s[2]};")
        elif kind == "guard":  # a closed chain at a singular configuration
            g = chk(r.expr(s[1]))
            if py:
                lines.append(f"{indent}if not abs({g}) > {GUARD_TOL!r}:")
                lines.append(f"{indent}    return {s[2]}")
            else:
                lines.append(f"{indent}if (!(fabs({g}) > {GUARD_TOL!r})) return {s[2]};")
        elif kind == "arrays":
            m = s[1]
            if py:
                lines += [f"{indent}A = stack_array({m * m})", f"{indent}b = stack_array({m})",
                          f"{indent}for ii in range({m * m}):", f"{indent}    A[ii] = 0.0"]
            else:
                lines += [f"{indent}double A[{m * m}] = {{0.0}};", f"{indent}double b[{m}];"]
        elif kind == "store":
            lines.append(f"{indent}{s[1]}[{s[2]}] = {chk(r.expr(s[3]))}{end}")
        elif kind == "solve":
            lines.extend(_solve_lines(s[1], lang, indent))
        elif kind == "out":
            lines.append(f"{indent}out[{s[1]}] = {chk(r.expr(s[2]))}{end}")
    lines.append(f"{indent}return 0{end}")
    return lines


def py_kernel_body(plan, names, n_x, n_u, n_p) -> list:
    """Body lines (indented) of a Python kernel with ``t, x, u, p, out`` in scope."""
    return _body(plan, names, n_x, n_u, n_p, "py", "    ")


def py_kernel(name, n_x, n_u, n_p, doc, body, c_abi=None):
    """Source of one numba kernel ``name(t, x, u, p, out) -> int``.

    With ``c_abi = (nx, nu, np, nout)`` (names or numbers of the array sizes), the
    kernel is a plain function ``name(t, x_ptr, u_ptr, p_ptr, out_ptr)`` on C
    pointers (wrapped with ``carray``), to be compiled as a numba ``cfunc``; the
    body is the same. ``body``: the lines of :func:`py_kernel_body`.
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
    lines.extend(body)
    return "\n".join(lines) + "\n"


def c_kernel_body(plan, names, n_x, n_u, n_p, indent="    ") -> str:
    """Body of a C function with ``t, x, u, p, out`` in scope, returning an int status."""
    return "\n".join(_body(plan, names, n_x, n_u, n_p, "c", indent)) + "\n"


def dyn_rows_table(plan_kernels_result, dyn, lang) -> str:
    """The ``DYN_ROWS`` table of a looped solve whose rows are not contiguous, else ``""``."""
    if not plan_kernels_result.get("numeric") or not dyn:
        return ""
    if all(r == dyn[0] + k for k, r in enumerate(dyn)):
        return ""
    if lang == "py":
        return f"DYN_ROWS = {tuple(int(r) for r in dyn)!r}\n"
    return f"static const int bl_dyn_rows[{len(dyn)}] = {{{', '.join(str(int(r)) for r in dyn)}}};\n"
