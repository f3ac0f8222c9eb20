"""Planning of the scalar kernels: shared subexpressions, then the solve of ``M xdot = F``.

A derived system is in descriptor form::

    M(x, p) xdot = F(x, u, p, t)        (n rows)
    y = g(x, xdot, u, p, t)             (outputs, events)

Rows of ``M`` that are unit vectors ``e_k`` are kinematic (``xdot_k = F_k``).
The other rows ``d`` form the dynamic block ``A = M[d, d]`` (``m x m``) with the
right-hand side ``b = F[d] - M[d, k] F[k]``. ``A`` is factorised

    A = L D L^T     if A is symmetric (structurally, or numerically at random points)
    A = L U         otherwise

either by code written out entry by entry (Doolittle, no pivoting), for blocks
of at most :data:`UNROLL_MAX` rows, or, above that, by loops over a local
array in the kernel (LU then with partial pivoting): the unrolled code grows
as ``m^3`` (a 32-state chain wrote 285 kB of C for it), the loops stay the size
of ``A``. :data:`UNROLL_MAX` is measured (benchmarks/bench_compile.py, the
``solve`` section): up to it the unrolled solve runs faster.

Every pivot ``D_j`` (``U_jj``, or the largest candidate of a column with
pivoting) is checked against ``1e-12 * max_i |A_ii|``; a failing pivot makes
the kernel return ``1 + state_index`` of that row (of that column, with pivoting).
A closed chain's loop determinant is checked first (its guard, :data:`GUARD_TOL`).

``M``, ``F``, the outputs and the event functions are planned over one
expression DAG (:class:`codegen._dag.Dag`): every subexpression they share is
computed once per kernel. This module produces language-neutral statements
(:class:`KernelPlan`); :mod:`codegen._printers` writes them as Python (numba)
or C. Symbols are renamed before planning so that no user name can clash with
the generated ones::

    state i -> xs_i, input i -> us_i, parameter i -> ps_i, rate i -> rd_i, t -> tt
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import sympy as sp

from bondgraph.symbolic import Memo, memo_free_symbols, memo_rename, memo_xreplace, symbols_in

from ._dag import Dag, evaluate
from .errors import CodegenError

__all__ = ["Renamed", "rename", "plan_kernels", "is_symmetric", "kinematic_and_dynamic",
           "KernelPlan", "NumericSolve", "PIVOT_RTOL", "GUARD_TOL", "UNROLL_MAX"]

#: A pivot is singular when ``|pivot| <= PIVOT_RTOL * max_i |A_ii|``.
PIVOT_RTOL = 1e-12
#: A closed chain is at a singular configuration when its scaled loop determinant (in
#: [-1, 1]) is within this of zero; the kernel then returns ``1 + n_states + k`` (loop k).
GUARD_TOL = 1e-4
#: The largest dynamic block solved by unrolled code; larger ones are solved by loops.
#: Measured on planar chains (C kernels, -O1, rhs ns unrolled / loops, 2-core Xeon,
#: 2026-12-21): m = 4 0.48, 6 0.65, 8 0.70, 10 0.77, 12 0.73, 16 1.21: the unrolled solve
#: is faster up to 12 rows, the loops from 16 (and their code stays O(m^2)).
UNROLL_MAX = 12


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

    # one walk over all of M and F; entry by entry (to name the one) only when it fails
    if not symbols_in([*M, *F]) <= base:
        for i in range(n):
            for j in range(n):
                check(M[i, j], f"M[{i}, {j}]", base)
            check(F[i, 0], f"F[{i}]", base)
    allowed_out = set(with_rates)
    xr_cache = Memo()
    # every free symbol is checked to be a key: a one-to-one renaming of symbols, rebuilt
    # without sympy's flattening (memo_rename; the same expressions as memo_xreplace)
    plain = all(type(k) is sp.Symbol for k in with_rates) \
        and len(set(with_rates.values())) == len(with_rates)
    xreplace = memo_rename if plain else memo_xreplace
    outs = []
    out_exprs = [sp.sympify(e, strict=True) for e in system.outputs.values()]
    checked = symbols_in(out_exprs) <= allowed_out
    for name, e in zip(system.outputs, out_exprs, strict=True):
        if not checked:
            check(e, f"output `{name}`", allowed_out)
        outs.append(xreplace(e, with_rates, xr_cache))
    # expressions share large subexpressions: visit each distinct one once
    Mi = M.applyfunc(lambda e: xreplace(e, with_rates, xr_cache))
    Fi = F.applyfunc(lambda e: xreplace(e, with_rates, xr_cache))
    guards = []
    for name, e, _doc in getattr(system, "singularities", ()):
        e = sp.sympify(e, strict=True)
        check(e, f"singularity `{name}`", base)
        guards.append(xreplace(e, with_rates, xr_cache))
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
    points (every free symbol drawn from U(0.3, 1.7)) to a relative 1e-10,
    evaluating each distinct subexpression once (:func:`codegen._dag.evaluate`).
    """
    m = A.rows
    pending = [(i, j) for i in range(m) for j in range(i + 1, m) if A[i, j] != A[j, i]]
    if not pending:
        return True
    cache = Memo()
    syms = sorted(set().union(*(memo_free_symbols(A[i, j], cache)
                                | memo_free_symbols(A[j, i], cache) for i, j in pending)),
                  key=str)
    exprs = [A[i, j] for i, j in pending] + [A[j, i] for i, j in pending]
    rng = random.Random(seed)
    k = len(pending)
    for _ in range(n_points):
        vals = evaluate(exprs, {s: rng.uniform(0.3, 1.7) for s in syms})
        for a, b in zip(vals[:k], vals[k:], strict=True):
            if abs(a - b) > 1e-10 * max(1.0, abs(a)):  # a NaN (a point outside the
                return False                             # domain) proves nothing
    return True


@dataclass(frozen=True)
class KernelPlan:
    """The statements of one kernel and the inputs they read.

    ``statements``: ``("def", node)`` (a named DAG node: ``name = node``),
    ``("let", name, expr)``, ``("tol", name, [exprs])``, ``("check", name, status)``,
    ``("guard", expr, status)``, ``("out", index, expr)``; a looped solve is
    ``("arrays", m)`` (a zeroed ``A``, ``m x m``, and ``b``), ``("store", "A" or "b",
    index, expr)``, then ``("solve", NumericSolve)``.
    ``reads``: the names of the states, inputs, parameters and ``tt`` read.
    """

    statements: tuple
    reads: frozenset


@dataclass(frozen=True)
class NumericSolve:
    """``A x = b`` solved by loops in the kernel (a dense ``m x m`` block, row major).

    ``kind`` ``"LDLT"`` (``A`` symmetric: its lower triangle is stored) or ``"LU"``
    (partial pivoting); ``rows``: the state index of each row (a failing pivot of row
    ``a`` returns ``1 + rows[a]``); ``xd``: the name each solution entry is written to.
    """

    kind: str
    m: int
    rows: tuple
    xd: tuple


def plan_kernels(R: Renamed, events, *, kin, dyn, symmetric: bool, unroll_max: int) -> dict:
    """Plan the rhs, outputs and events kernels over one DAG of all their expressions.

    The entries of ``M``, ``F``, the outputs and the event functions are one DAG
    (:class:`codegen._dag.Dag`): what they share is named once, and each kernel
    computes the named nodes it needs. ``M xdot = F`` is solved by the unrolled
    factorisation (:func:`_ldlt`, :func:`_lu`) when the dynamic block has at most
    `unroll_max` rows, else by loops in the kernel (:class:`NumericSolve`).

    Returns
    -------
    dict
        ``names`` (node -> name), ``rhs``, ``outputs``, ``events``
        (:class:`KernelPlan`), ``numeric`` (whether the solve is by loops).
    """
    n = R.M.rows
    mkeys = [(a, b) for a, i in enumerate(dyn) for b, j in enumerate(dyn)
             if not (symmetric and b > a) and R.M[i, j] != 0]
    ckeys = [(a, k) for a, i in enumerate(dyn) for k in kin if R.M[i, k] != 0]
    m_roots = [R.M[dyn[a], dyn[b]] for a, b in mkeys]
    c_roots = [R.M[dyn[a], k] for a, k in ckeys]
    f_roots = [R.F[i, 0] for i in range(n)]
    outs = list(R.outputs)
    evs = list(events)
    solve_roots = list(R.guards) + m_roots + c_roots + f_roots
    dag = Dag(solve_roots + outs + evs, rates=R.rd)
    numeric = len(dyn) > unroll_max
    ctx = dict(R=R, kin=kin, dyn=dyn, symmetric=symmetric, numeric=numeric, mkeys=mkeys,
               ckeys=ckeys, m_roots=m_roots, c_roots=c_roots, f_roots=f_roots)
    need_out = any(e in dag.rated for e in outs)
    need_ev = any(e in dag.rated for e in evs)
    return {
        "names": dag.names,
        "rhs": _kernel(dag, ctx, [], solve=True, out_xdot=True),
        "outputs": _kernel(dag, ctx, outs, solve=need_out, out_xdot=False),
        "events": _kernel(dag, ctx, evs, solve=need_ev, out_xdot=False),
        "numeric": numeric,
    }


def _kernel(dag, ctx, exprs, *, solve: bool, out_xdot: bool) -> KernelPlan:
    R = ctx["R"]
    n = R.M.rows
    kin, dyn = ctx["kin"], ctx["dyn"]
    names = dag.names
    walk = dag.walker()
    st = []

    def put(stmt, *used):
        """Append `stmt` after the definitions of the named nodes `used` reads first."""
        for e in used:
            st.extend(("def", d) for d in walk.defs(e))
        st.append(stmt)

    def take(e, name):
        """`e` as an operand of the solve: a number, a symbol, or the name of a variable."""
        if e.is_Number:
            return e
        if e.is_Symbol:
            walk.defs(e)  # records that the kernel reads it
            return e
        if e in names:
            st.extend(("def", d) for d in walk.defs(e))
            return sp.Symbol(names[e])
        put(("let", name, e), e)
        return sp.Symbol(name)

    if solve:
        for k, g in enumerate(R.guards):
            if g.is_Number:
                if abs(float(g)) <= GUARD_TOL:  # always singular: reported as such
                    st.append(("guard", sp.Integer(0), 1 + n + k))
                continue
            put(("guard", g, 1 + n + k), g)
        XD = [sp.Symbol(f"XD_{i}") for i in range(n)]
        numeric = ctx["numeric"] and bool(dyn)
        m = len(dyn)
        A = {}
        if numeric:
            st.append(("arrays", m))
        for (a, b), e in zip(ctx["mkeys"], ctx["m_roots"], strict=True):
            if numeric:
                put(("store", "A", a * m + b, e), e)
            else:
                A[(a, b)] = take(e, f"M_{a}_{b}")
        C = {key: take(e, f"C_{key[0]}_{key[1]}")
             for key, e in zip(ctx["ckeys"], ctx["c_roots"], strict=True)}
        Fv = [take(e, f"F_{i}") for i, e in enumerate(ctx["f_roots"])]
        for k in kin:
            st.append(("let", XD[k].name, Fv[k]))
        B = []
        for a, i in enumerate(dyn):
            # b_a = F_i - sum_k M[i, k] xdot_k  (kinematic rates known)
            terms = [C[(a, k)] * XD[k] for k in kin if (a, k) in C]
            e = Fv[i] - sp.Add(*terms) if terms else Fv[i]
            if numeric:
                st.append(("store", "b", a, e))
            elif terms:
                st.append(("let", f"B_{a}", e))
                B.append(sp.Symbol(f"B_{a}"))
            else:
                B.append(e)
        if numeric:
            st.append(("solve", NumericSolve("LDLT" if ctx["symmetric"] else "LU", m,
                                             tuple(dyn), tuple(XD[i].name for i in dyn))))
        elif dyn:
            sol = (_ldlt if ctx["symmetric"] else _lu)(A, B, dyn, st)
            for a, i in enumerate(dyn):
                st.append(("let", XD[i].name, sol[a]))
    if out_xdot:
        st.extend(("out", i, sp.Symbol(f"XD_{i}")) for i in range(n))
    else:
        for j, e in enumerate(exprs):
            put(("out", j, e), e)
    st = _prune(st, names)
    reads, memo = set(), {}  # one memo: the reads of a node do not depend on the statement
    for stmt in st:
        reads |= _statement_reads(stmt, names, memo)
    reads = frozenset(r for r in reads if r == "tt" or r[:3] in ("xs_", "us_", "ps_"))
    return KernelPlan(tuple(st), reads)


def _reads(e, names, memo) -> frozenset:
    """The variable names the text of `e` reads: named nodes and symbols (``rd_i`` as
    ``XD_i``), looking through the nodes written inline."""
    got = memo.get(e)
    if got is not None:
        return got
    if e.is_Symbol:
        r = frozenset(("XD_" + e.name[3:],) if e.name.startswith("rd_") else (e.name,))
    elif not e.args:
        r = frozenset()
    else:
        out = set()
        for a in e.args:
            n = names.get(a)
            out |= {n} if n is not None else _reads(a, names, memo)
        r = frozenset(out)
    memo[e] = r
    return r


def _statement_reads(s, names, memo) -> set:
    kind = s[0]

    def of(e):  # a whole right-hand side: a named node is written as its name
        n = names.get(e)
        return {n} if n is not None else set(_reads(e, names, memo))

    if kind == "def":
        return set(_reads(s[1], names, memo))
    if kind == "let":
        return of(s[2])
    if kind in ("guard", "out"):
        return of(s[1] if kind == "guard" else s[2])
    if kind == "store":
        return of(s[3])
    if kind == "tol":
        return set().union(*(of(e) for e in s[2]))
    if kind == "check":
        return {s[1], "piv_tol"}
    return set()


def _prune(st, names):
    """Drop the assignments nothing later reads (e.g. unused kinematic rates in outputs)."""
    needed, kept, memo = set(), [], {}
    for s in reversed(st):
        kind = s[0]
        if kind == "def" and names[s[1]] not in needed:
            continue
        if kind in ("let", "tol") and s[1] not in needed:
            continue
        if kind == "solve":
            if not any(x in needed for x in s[1].xd):
                continue  # no solution entry is read: nor are the stores before it
            needed |= {"A", "b"}
        if kind == "store" and s[1] not in needed:
            continue
        if kind == "arrays" and "A" not in needed:
            continue
        needed |= _statement_reads(s, names, memo)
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
