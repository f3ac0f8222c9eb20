"""Printing the derivative kernels (:mod:`codegen._jacobian`) as Python (numba) or C.

The statements the model kernels share are written by :mod:`codegen._printers`
(the same text, the same operations); this module adds the looped solve whose
factors serve many columns (``jarrays_cols``, ``jfactor``, ``jsolve``) and the
function around the body.
"""

from __future__ import annotations

from ._printers import _body, _row_status, _unpack, emit_ldlt_solve, emit_pivot_tolerance
from ._symbolic import KernelPlan

__all__ = ["deriv_body", "py_function", "c_function"]

_CUSTOM = ("jarrays_cols", "jfactor", "jsolve")


def deriv_body(plan, names, n_x, n_u, n_p, lang, indent="    ") -> list:
    """Body lines of a derivative kernel with ``t, x, u, p, out`` in scope (returns a status)."""
    py = lang == "py"
    decl = "" if py else "const double "
    end = "" if py else ";"
    lines = []
    if "tt" in plan.reads:
        lines.append(f"{indent}{decl}tt = t{end}")
    for var, arr, i in _unpack(plan.reads, n_x, n_u, n_p):
        lines.append(f"{indent}{decl}{var} = {arr}[{i}]{end}")
    chunk = []

    def flush():
        if chunk:
            lines.extend(_body(KernelPlan(tuple(chunk), frozenset()), names, n_x, n_u, n_p,
                               lang, indent)[:-1])
            chunk.clear()

    for s in plan.statements:
        if s[0] in _CUSTOM:
            flush()
            lines.extend(_custom(s, lang, indent))
        else:
            chunk.append(s)
    flush()
    lines.append(f"{indent}return 0{end}")
    return lines


def _custom(s, lang, ind):
    py = lang == "py"
    out = []

    def put(depth, text):
        out.append(ind + "    " * depth + text)

    kind = s[0]
    if kind == "jarrays_cols":
        m, ncols = s[1], s[2]
        if py:
            put(0, f"JB = stack_array({m * ncols})")
            put(0, f"for ii in range({m * ncols}):")
            put(1, "JB[ii] = 0.0")
        else:
            put(0, f"double JB[{m * ncols}] = {{0.0}};")
        return out
    if kind == "jfactor":
        return _factor_lines(s[1], py, put, out)
    # jsolve: every column of JB with the factors in A (and the pivots in JPIV)
    js, ncols, names = s[1], s[2], s[3]
    m = js.m
    if py:
        put(0, f"for cc in range({ncols}):")
        put(1, f"o = cc * {m}")
        if js.kind == "LU":
            put(1, f"for kk in range({m}):")
            put(2, "pr = int(JPIV[kk])")
            put(2, "if pr != kk:")
            put(3, "tmp = JB[o + kk]")
            put(3, "JB[o + kk] = JB[o + pr]")
            put(3, "JB[o + pr] = tmp")
            put(1, f"for ii in range({m}):")
            put(2, "ss = JB[o + ii]")
            put(2, "for kk in range(ii):")
            put(3, f"ss -= A[ii * {m} + kk] * JB[o + kk]")
            put(2, "JB[o + ii] = ss")
            put(1, f"for ii in range({m - 1}, -1, -1):")
            put(2, "ss = JB[o + ii]")
            put(2, f"for jj in range(ii + 1, {m}):")
            put(3, f"ss -= A[ii * {m} + jj] * JB[o + jj]")
            put(2, f"JB[o + ii] = ss / A[ii * {m + 1}]")
        else:
            put(1, f"for ii in range({m}):")
            put(2, "ss = JB[o + ii]")
            put(2, "for kk in range(ii):")
            put(3, f"ss -= A[ii * {m} + kk] * JB[o + kk]")
            put(2, "JB[o + ii] = ss")
            put(1, f"for ii in range({m - 1}, -1, -1):")
            put(2, f"ss = JB[o + ii] / A[ii * {m + 1}]")
            put(2, f"for kk in range(ii + 1, {m}):")
            put(3, f"ss -= A[kk * {m} + ii] * JB[o + kk]")
            put(2, "JB[o + ii] = ss")
    else:
        put(0, f"for (int cc = 0; cc < {ncols}; ++cc) {{")
        put(1, f"double *col = JB + cc * {m};")
        if js.kind == "LU":
            put(1, f"for (int kk = 0; kk < {m}; ++kk) {{")
            put(2, "const int pr = JPIV[kk];")
            put(2, "if (pr != kk) { const double tmp = col[kk]; col[kk] = col[pr]; col[pr] = tmp; }")
            put(1, "}")
            put(1, f"for (int ii = 0; ii < {m}; ++ii) {{")
            put(2, "double ss = col[ii];")
            put(2, f"for (int kk = 0; kk < ii; ++kk) ss -= A[ii * {m} + kk] * col[kk];")
            put(2, "col[ii] = ss;")
            put(1, "}")
            put(1, f"for (int ii = {m - 1}; ii >= 0; --ii) {{")
            put(2, "double ss = col[ii];")
            put(2, f"for (int jj = ii + 1; jj < {m}; ++jj) ss -= A[ii * {m} + jj] * col[jj];")
            put(2, f"col[ii] = ss / A[ii * {m + 1}];")
            put(1, "}")
        else:
            put(1, f"for (int ii = 0; ii < {m}; ++ii) {{")
            put(2, "double ss = col[ii];")
            put(2, f"for (int kk = 0; kk < ii; ++kk) ss -= A[ii * {m} + kk] * col[kk];")
            put(2, "col[ii] = ss;")
            put(1, "}")
            put(1, f"for (int ii = {m - 1}; ii >= 0; --ii) {{")
            put(2, f"double ss = col[ii] / A[ii * {m + 1}];")
            put(2, f"for (int kk = ii + 1; kk < {m}; ++kk) ss -= A[kk * {m} + ii] * col[kk];")
            put(2, "col[ii] = ss;")
            put(1, "}")
        put(0, "}")
    decl = "" if py else "const double "
    end = "" if py else ";"
    for c, col in enumerate(names):
        for a, name in enumerate(col):
            put(0, f"{decl}{name} = JB[{c * m + a}]{end}")
    return out


def _factor_lines(js, py, put, out):
    """Factor A in place (pivots kept in JPIV for LU), solve b, name xdot's dynamic entries."""
    m = js.m
    status = _row_status(js.rows, "jj" if js.kind == "LDLT" else "kk", "py" if py else "c")
    emit_pivot_tolerance(put, m, py)
    if js.kind == "LDLT":
        emit_ldlt_solve(put, m, status, py)
    else:
        # P A = L U, whole rows swapped (L below the diagonal, U on and above), pivots kept
        if py:
            put(0, f"JPIV = stack_array({m})")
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
            put(1, "JPIV[kk] = pr")
            put(1, "if pr != kk:")
            put(2, f"for jj in range({m}):")
            put(3, f"tmp = A[kk * {m} + jj]")
            put(3, f"A[kk * {m} + jj] = A[pr * {m} + jj]")
            put(3, f"A[pr * {m} + jj] = tmp")
            put(2, "tmp = b[kk]")
            put(2, "b[kk] = b[pr]")
            put(2, "b[pr] = tmp")
            put(1, f"ipv = 1.0 / A[kk * {m + 1}]")
            put(1, f"for ii in range(kk + 1, {m}):")
            put(2, f"lk = A[ii * {m} + kk] * ipv")
            put(2, f"A[ii * {m} + kk] = lk")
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
            put(0, f"int JPIV[{m}];")
            put(0, f"for (int kk = 0; kk < {m}; ++kk) {{")
            put(1, "int pr = kk;")
            put(1, f"double amax = fabs(A[kk * {m + 1}]);")
            put(1, f"for (int ii = kk + 1; ii < {m}; ++ii) {{")
            put(2, f"const double av = fabs(A[ii * {m} + kk]);")
            put(2, "if (av > amax) { amax = av; pr = ii; }")
            put(1, "}")
            put(1, f"if (amax <= piv_tol) return {status};")
            put(1, "JPIV[kk] = pr;")
            put(1, "if (pr != kk) {")
            put(2, f"for (int jj = 0; jj < {m}; ++jj) {{")
            put(3, f"const double tmp = A[kk * {m} + jj];")
            put(3, f"A[kk * {m} + jj] = A[pr * {m} + jj];")
            put(3, f"A[pr * {m} + jj] = tmp;")
            put(2, "}")
            put(2, "const double tmp = b[kk]; b[kk] = b[pr]; b[pr] = tmp;")
            put(1, "}")
            put(1, f"const double ipv = 1.0 / A[kk * {m + 1}];")
            put(1, f"for (int ii = kk + 1; ii < {m}; ++ii) {{")
            put(2, f"const double lk = A[ii * {m} + kk] * ipv;")
            put(2, f"A[ii * {m} + kk] = lk;")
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
    end = "" if py else ";"
    decl = "" if py else "const double "
    for a, name in enumerate(js.xd):
        put(0, f"{decl}{name} = b[{a}]{end}")
    return out


def py_function(name, doc, sizes, body) -> str:
    """A kernel on C pointers ``name(t, x_ptr, u_ptr, p_ptr, out_ptr)`` (for numba's cfunc);
    ``sizes = (nx, nu, np, nout)``."""
    lines = [f"def {name}(t, x_ptr, u_ptr, p_ptr, out_ptr):", "    " + repr(doc),
             f"    x = carray(x_ptr, ({sizes[0]},))", f"    u = carray(u_ptr, ({sizes[1]},))",
             f"    p = carray(p_ptr, ({sizes[2]},))", f"    out = carray(out_ptr, ({sizes[3]},))"]
    lines.extend(body)
    return "\n".join(lines) + "\n"


def c_function(name, comment, body) -> str:
    """``int name(double t, const double *x, const double *u, const double *p, double *out)``."""
    return (f"/* {comment} */\nint {name}(double t, const double *x, const double *u, "
            f"const double *p, double *out)\n{{\n    (void)t; (void)x; (void)u; (void)p; "
            f"(void)out;\n" + "\n".join(body) + "\n}\n")
