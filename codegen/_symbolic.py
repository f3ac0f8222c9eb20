"""Symbolic planning of scalar kernels: cse, then an unrolled solve of ``M xdot = F``.

A derived system is in descriptor form::

    M(x, p) xdot = F(x, u, p, t)        (n rows)
    y = g(x, xdot, u, p, t)             (outputs, events)

Rows of ``M`` that are unit vectors ``e_k`` are kinematic (``xdot_k = F_k``).
The other rows ``d`` form the dynamic block ``A = M[d, d]`` with the right-hand
side ``b = F[d] - M[d, k] F[k]``. ``A`` is factorised without pivoting by code
written out entry by entry:

    A = L D L^T     if A is symmetric (structurally, or numerically at random points)
    A = L U         otherwise (Doolittle, unit lower L)

Every pivot ``D_j`` (or ``U_jj``) is checked against ``1e-12 * max_i |A_ii|``;
a failing pivot makes the kernel return ``1 + state_index`` of that row.

This module produces a language-neutral list of statements; the Python
(numba) and C printers in :mod:`codegen._printers` turn it into source text.
Symbols are renamed before planning so that no user name can clash with the
generated ones::

    state i -> xs_i, input i -> us_i, parameter i -> ps_i, rate i -> rd_i, t -> tt
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import sympy as sp

from bondgraph._symbolic import Memo, memo_free_symbols, memo_xreplace

from .errors import CodegenError

__all__ = ["Renamed", "rename", "plan_kernel", "is_symmetric", "kinematic_and_dynamic",
           "PIVOT_RTOL"]

#: A pivot is singular when ``|pivot| <= PIVOT_RTOL * max_i |A_ii|``.
PIVOT_RTOL = 1e-12
#: A closed chain is at a singular configuration when its scaled loop determinant (in
#: [-1, 1]) is within this of zero; the kernel then returns ``1 + n_states + k`` (loop k).
GUARD_TOL = 1e-4


@dataclass(frozen=True)
class Renamed:
    """A system with internal symbol names (see module docstring)."""

    M: sp.Matrix
    F: sp.Matrix
    outputs: tuple  # of sympy expressions, in output order
    xs: tuple
    us: tuple
    ps: tuple
    rd: tuple
    tt: sp.Symbol
    subs: dict  # user symbol -> internal symbol
    guards: tuple = ()  # the closed chains' singularity indicators, in internal names


def rename(system) -> Renamed:
    """Rename every symbol of ``system`` to its internal name and validate the symbols.

    Raises
    ------
    CodegenError
        If ``M`` is not square ``n x n``, ``F`` not ``n x 1``, or an expression
        contains a symbol that is not a state, input, parameter, (for outputs)
        rate, or ``t``.
    """
    n = len(system.states)
    if n == 0:
        raise CodegenError(f"system {system.name!r} has no states; nothing to compile")
    M = sp.Matrix(system.M)
    F = sp.Matrix(system.F)
    if M.shape != (n, n):
        raise CodegenError(
            f"system {system.name!r}: `M` has shape {M.shape}; expected ({n}, {n}) for the "
            f"{n} states {_names(system.states)}")
    if F.shape != (n, 1):
        raise CodegenError(
            f"system {system.name!r}: `F` has shape {F.shape}; expected ({n}, 1)")
    if len(system.rates) != n:
        raise CodegenError(
            f"system {system.name!r}: {len(system.rates)} rate symbols for {n} states")
    xs = tuple(sp.Symbol(f"xs_{i}") for i in range(n))
    us = tuple(sp.Symbol(f"us_{i}") for i in range(len(system.inputs)))
    ps = tuple(sp.Symbol(f"ps_{i}") for i in range(len(system.params)))
    rd = tuple(sp.Symbol(f"rd_{i}") for i in range(n))
    tt = sp.Symbol("tt")
    subs = {}
    for a, b in zip(system.states, xs, strict=False):
        subs[a] = b
    for a, b in zip(system.inputs, us, strict=False):
        subs[a] = b
    for a, b in zip(system.params, ps, strict=False):
        subs[a] = b
    subs[system.t] = tt
    base = set(subs)
    with_rates = dict(subs)
    for a, b in zip(system.rates, rd, strict=False):
        with_rates[a] = b

    fs_cache = Memo()

    def check(expr, where, allowed):
        extra = sorted((s.name for s in memo_free_symbols(expr, fs_cache) if s not in allowed),
                       key=str)
        if extra:
            raise CodegenError(
                f"system {system.name!r}: {where} contains {', '.join(f'`{e}`' for e in extra)}, "
                "which is not a state, input, parameter or t; declare it as a parameter "
                "(or input) of the system")

    for i in range(n):
        for j in range(n):
            check(M[i, j], f"M[{i}, {j}]", base)
        check(F[i, 0], f"F[{i}]", base)
    allowed_out = set(with_rates)
    xr_cache = Memo()
    outs = []
    for name, e in system.outputs.items():
        e = sp.sympify(e, strict=True)
        check(e, f"output `{name}`", allowed_out)
        outs.append(memo_xreplace(e, with_rates, xr_cache))
    # expressions share large subexpressions: visit each distinct one once
    Mi = M.applyfunc(lambda e: memo_xreplace(e, with_rates, xr_cache))
    Fi = F.applyfunc(lambda e: memo_xreplace(e, with_rates, xr_cache))
    guards = []
    for name, e, _doc in getattr(system, "singularities", ()):
        e = sp.sympify(e, strict=True)
        check(e, f"singularity `{name}`", base)
        guards.append(memo_xreplace(e, with_rates, xr_cache))
    return Renamed(Mi, Fi, tuple(outs), xs, us, ps, rd, tt, with_rates, tuple(guards))


def _names(syms):
    return "(" + ", ".join(s.name for s in syms) + ")"


def kinematic_and_dynamic(M: sp.Matrix):
    """Split row indices into kinematic (``M[k, :] == e_k``) and dynamic ones."""
    n = M.rows
    kin, dyn = [], []
    for i in range(n):
        if all(M[i, j] == (1 if i == j else 0) for j in range(n)):
            kin.append(i)
        else:
            dyn.append(i)
    return tuple(kin), tuple(dyn)


def is_symmetric(A: sp.Matrix, n_points: int = 4, seed: int = 1234) -> bool:
    """Whether the square matrix ``A`` is symmetric.

    First structurally (``A[i, j]`` and ``A[j, i]`` are the same expression),
    then, for the entries that differ, numerically at ``n_points`` random
    points (every free symbol drawn from U(0.3, 1.7)) to a relative 1e-10.
    """
    m = A.rows
    pending = [(i, j) for i in range(m) for j in range(i + 1, m) if A[i, j] != A[j, i]]
    if not pending:
        return True
    syms = sorted(set().union(*(memo_free_symbols(A[i, j]) | memo_free_symbols(A[j, i])
                                for i, j in pending)), key=str)
    # evaluate through a cse'd lambdified function: the entries share large subexpressions
    f = sp.lambdify(syms, [A[i, j] - A[j, i] for i, j in pending] + [A[i, j] for i, j in pending],
                    "math", cse=True)
    rng = random.Random(seed)
    k = len(pending)
    for _ in range(n_points):
        vals = f(*[rng.uniform(0.3, 1.7) for _ in syms])
        for d, a in zip(vals[:k], vals[k:], strict=True):
            if abs(d) > 1e-10 * max(1.0, abs(a)):
                return False
    return True


def _depends(expr, names):
    return any(s in names for s in expr.free_symbols)


def plan_kernel(R: Renamed, exprs, *, solve: bool, kin, dyn, symmetric: bool, out_xdot: bool):
    """Plan one kernel as a list of statements.

    Parameters
    ----------
    R : Renamed
    exprs : list of sympy.Expr
        Expressions written to ``out[j]`` (outputs or event functions); they may
        contain the rate symbols ``rd_i``.
    solve : bool
        Whether ``xdot`` must be computed (always for the RHS; for outputs and
        events only when an expression contains a rate).
    kin, dyn : tuple of int
        Kinematic and dynamic rows.
    symmetric : bool
        Use ``L D L^T`` on the lower triangle (else ``L U``).
    out_xdot : bool
        Write ``xdot`` to ``out`` (the RHS kernel) instead of ``exprs``.

    Returns
    -------
    list of tuple
        ``("let", name, expr)``, ``("tol", name, [exprs])``,
        ``("check", name, status)``, ``("guard", name, status)``, ``("out", index, expr)``.
        A guard returns `status` when ``|name| <= GUARD_TOL`` (a closed chain at a
        singular configuration), before the solve divides by its determinant.
    """
    n = R.M.rows
    XD = [sp.Symbol(f"XD_{i}") for i in range(n)]
    keys_m, keys_c = [], []
    pre = []
    n_guards = len(R.guards) if solve else 0
    if solve:
        pre.extend(R.guards)
        for a, i in enumerate(dyn):
            for b, j in enumerate(dyn):
                if symmetric and b > a:
                    continue
                if R.M[i, j] != 0:
                    keys_m.append((a, b))
                    pre.append(R.M[i, j])
        for a, i in enumerate(dyn):
            for k in kin:
                if R.M[i, k] != 0:
                    keys_c.append((a, k))
                    pre.append(R.M[i, k])
        pre.extend(R.F[i, 0] for i in range(n))
    rd_set = set(R.rd)
    if exprs:
        repl, red = sp.cse(pre + list(exprs), symbols=sp.numbered_symbols("cs_"))
    elif pre:
        repl, red = sp.cse(pre, symbols=sp.numbered_symbols("cs_"))
    else:
        repl, red = [], []
    # cse replacements that need xdot go after the solve
    post_names = set(rd_set)
    before, after = [], []
    for s, e in repl:
        if _depends(e, post_names):
            post_names.add(s)
            after.append((s, e))
        else:
            before.append((s, e))
    st = [("let", s.name, e) for s, e in before]
    red = list(red)
    pos = 0

    def take(prefix):
        nonlocal pos
        e = red[pos]
        pos += 1
        if e.is_Number or e.is_Symbol:
            return e
        sym = sp.Symbol(prefix)
        st.append(("let", prefix, e))
        return sym

    if solve:
        for k in range(n_guards):
            g = take(f"G_{k}")
            if g.is_Number:
                if abs(float(g)) <= GUARD_TOL:
                    st.append(("guard", "1.0", 1 + n + k))  # always singular: reported as such
                continue
            st.append(("guard", g.name, 1 + n + k))
        A = {}
        for a, b in keys_m:
            A[(a, b)] = take(f"M_{a}_{b}")
        C = {}
        for a, k in keys_c:
            C[(a, k)] = take(f"C_{a}_{k}")
        Fv = [take(f"F_{i}") for i in range(n)]
        for k in kin:
            st.append(("let", XD[k].name, Fv[k]))
        B = []
        for a, i in enumerate(dyn):
            # b_a = F_i - sum_k M[i, k] xdot_k  (kinematic rates known)
            e = Fv[i] - sum((C[(a, k)] * XD[k] for k in kin if (a, k) in C), sp.S.Zero)
            if e.is_Number or e.is_Symbol:
                B.append(e)
            else:
                st.append(("let", f"B_{a}", e))
                B.append(sp.Symbol(f"B_{a}"))
        if dyn:
            sol = (_ldlt if symmetric else _lu)(A, B, dyn, st)
            for a, i in enumerate(dyn):
                st.append(("let", XD[i].name, sol[a]))
    to_xd = {r: x for r, x in zip(R.rd, XD, strict=False)}
    for s, e in after:
        st.append(("let", s.name, e.xreplace(to_xd)))
    if out_xdot:
        for i in range(n):
            st.append(("out", i, XD[i]))
    else:
        for j, e in enumerate(red[pos:]):
            st.append(("out", j, e.xreplace(to_xd)))
    return _prune(st)


def _prune(st):
    """Drop assignments nothing later reads (e.g. unused kinematic rates in outputs)."""
    needed = set()
    kept = []
    for s in reversed(st):
        kind = s[0]
        if kind == "let" and s[1] not in needed:
            continue
        if kind == "check":
            needed.add(s[1])
            needed.add("piv_tol")
        elif kind == "guard":
            needed.add(s[1])
        elif kind == "tol":
            if s[1] not in needed:
                continue
            for e in s[2]:
                needed.update(x.name for x in sp.sympify(e, strict=True).free_symbols)
        else:
            needed.update(x.name for x in sp.sympify(s[2], strict=True).free_symbols)
        kept.append(s)
    return kept[::-1]


def _tol_statement(A, m, st):
    diag = [A[(a, a)] for a in range(m) if (a, a) in A]
    st.append(("tol", "piv_tol", diag))


def _ldlt(A, B, dyn, st):
    """Unrolled ``A = L D L^T``, then ``L z = b``, ``y = z / D``, ``L^T x = y``."""
    m = len(dyn)
    _tol_statement(A, m, st)
    Z = sp.S.Zero
    L = {}  # (i, k) -> symbol, i > k, structurally nonzero only
    D, iD = [], []
    for j in range(m):
        LD = {}
        for k in range(j):
            if (j, k) in L:
                # LD_jk = L_jk D_k
                name = f"LD_{j}_{k}"
                st.append(("let", name, L[(j, k)] * D[k]))
                LD[k] = sp.Symbol(name)
        # D_j = A_jj - sum_k L_jk^2 D_k
        e = A.get((j, j), Z) - sum((L[(j, k)] * LD[k] for k in LD), Z)
        st.append(("let", f"D_{j}", e))
        D.append(sp.Symbol(f"D_{j}"))
        st.append(("check", f"D_{j}", 1 + dyn[j]))
        st.append(("let", f"iD_{j}", 1 / D[j]))
        iD.append(sp.Symbol(f"iD_{j}"))
        for i in range(j + 1, m):
            # L_ij = (A_ij - sum_k L_ik L_jk D_k) / D_j
            e = A.get((i, j), Z) - sum((L[(i, k)] * LD[k] for k in LD if (i, k) in L), Z)
            if e == 0:
                continue
            st.append(("let", f"L_{i}_{j}", e * iD[j]))
            L[(i, j)] = sp.Symbol(f"L_{i}_{j}")
    zs = []
    for i in range(m):
        # z_i = b_i - sum_k L_ik z_k
        e = B[i] - sum((L[(i, k)] * zs[k] for k in range(i) if (i, k) in L), Z)
        st.append(("let", f"Z_{i}", e))
        zs.append(sp.Symbol(f"Z_{i}"))
    xs = [None] * m
    for i in reversed(range(m)):
        # x_i = z_i / D_i - sum_k L_ki x_k
        e = zs[i] * iD[i] - sum((L[(k, i)] * xs[k] for k in range(i + 1, m) if (k, i) in L), Z)
        st.append(("let", f"S_{i}", e))
        xs[i] = sp.Symbol(f"S_{i}")
    return xs


def _lu(A, B, dyn, st):
    """Unrolled Doolittle ``A = L U`` without pivoting, then ``L z = b``, ``U x = z``."""
    m = len(dyn)
    _tol_statement(A, m, st)
    Z = sp.S.Zero
    L, U, iU = {}, {}, []
    for k in range(m):
        for j in range(k, m):
            # U_kj = A_kj - sum_q L_kq U_qj
            e = A.get((k, j), Z) - sum((L[(k, q)] * U[(q, j)] for q in range(k)
                                        if (k, q) in L and (q, j) in U), Z)
            if e == 0 and j != k:
                continue
            st.append(("let", f"U_{k}_{j}", e))
            U[(k, j)] = sp.Symbol(f"U_{k}_{j}")
        st.append(("check", f"U_{k}_{k}", 1 + dyn[k]))
        st.append(("let", f"iU_{k}", 1 / U[(k, k)]))
        iU.append(sp.Symbol(f"iU_{k}"))
        for i in range(k + 1, m):
            # L_ik = (A_ik - sum_q L_iq U_qk) / U_kk
            e = A.get((i, k), Z) - sum((L[(i, q)] * U[(q, k)] for q in range(k)
                                        if (i, q) in L and (q, k) in U), Z)
            if e == 0:
                continue
            st.append(("let", f"L_{i}_{k}", e * iU[k]))
            L[(i, k)] = sp.Symbol(f"L_{i}_{k}")
    zs = []
    for i in range(m):
        e = B[i] - sum((L[(i, q)] * zs[q] for q in range(i) if (i, q) in L), Z)
        st.append(("let", f"Z_{i}", e))
        zs.append(sp.Symbol(f"Z_{i}"))
    xs = [None] * m
    for i in reversed(range(m)):
        # x_i = (z_i - sum_q U_iq x_q) / U_ii
        e = (zs[i] - sum((U[(i, q)] * xs[q] for q in range(i + 1, m) if (i, q) in U), Z)) * iU[i]
        st.append(("let", f"S_{i}", e))
        xs[i] = sp.Symbol(f"S_{i}")
    return xs
