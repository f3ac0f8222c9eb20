"""Planning of the derivative kernels: exact Jacobians of ``M(x, p) xdot = F(x, u, p, t)``.

For a variable ``z`` (a state, an input or a parameter) the rates' derivative
follows from differentiating the descriptor system, never from ``M^-1``::

    M dxdot/dz = dF/dz - (dM/dz) xdot

The kinematic rows (``M[k, :] = e_k``) give ``dxdot_k/dz = dF_k/dz`` at once;
the dynamic rows ``d`` are solved with the factors the rhs kernel computes
for ``xdot`` itself (the unrolled ``L D L^T`` or ``L U`` of
:mod:`codegen._symbolic`, whose named factors are reused: a forward and a back
substitution per column), or, for a block solved by loops, with the same
factorisation done once in the kernel with its pivots kept::

    b_z = dF_d/dz - (dM_d/dz) xdot - M[d, k] dxdot_k/dz,     A dxdot_d/dz = b_z

A closed chain's loop solve and the drift hold are part of ``F`` (and ``M``),
so they enter the derivative like every other term. The outputs and event
functions ``g(x, xdot, u, p, t)`` are differentiated in total:
``dg/dz = dg/dz|_xdot + (dg/dxdot) dxdot/dz``.

Partial derivatives are taken on the expression DAG by the chain rule, each
distinct node once per variable and only where the variable occurs
(:class:`Differentiator`); what they share with ``M``, ``F`` and each other is
named once in the kernel (:class:`codegen._dag.Dag`).

Kernels (the signature of every model kernel, ``int f(t, x, u, p, out)``):

``jac``
    ``out[i n + j] = dxdot_i/dx_j`` (row major, ``n x n``): the integrators' slot.
``jac_all``
    ``out[i W + c]``, ``W = n + n_u + n_p``, the columns ``x, u, p``.
``jac_xu``
    ``out[i (n + n_u) + c]``: the columns ``x, u`` alone (``[A | B]``, the C export's
    ``<model>_jacobian`` and the FMU's directional derivatives).
``jac_out`` / ``jac_ev``
    The same columns for the selected outputs / every event function.
``var``
    The variational system of the state, ``z = [x, Phi]`` (``Phi = dx/dx0``, n x n row
    major after ``x``), with ``k`` parameters that depend on ``x0`` (a reset wrote them):
    ``out = [xdot, J_x Phi + J_p Pi]``, ``Pi = dp/dx0`` (k x n) read from ``p`` after
    its ``n_p`` entries.
``sens``
    The forward-sensitivity system of ``k`` parameters on the state
    ``z = [x, S~]`` (``S~[i, j] = dx_i/dp_j s_j`` row major after ``x``, with the
    scales ``s_j = |p_j|`` (1 where ``p_j = 0``) where the flag ``p[n_p]`` (after the
    parameters) is not 0, else 1): ``out = [xdot, J_x S~ + J_p s]``.

Statements are those of :class:`codegen._symbolic.KernelPlan` plus, for a block
solved by loops: ``("jarrays", m, ncols)``, ``("jfactor", JSolve)`` (factor ``A``
with its pivots kept, solve ``b``, name ``xdot``) and ``("jsolve", JSolve, ncols,
names)`` (solve the columns stored in ``JB``); :mod:`codegen._jacobian_print`
writes them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import sympy as sp

from bondgraph.symbolic import Memo, memo_free_symbols

from . import _symbolic as sym
from ._dag import Dag
from .errors import CodegenError

__all__ = ["Differentiator", "JSolve", "plan_derivatives", "KINDS"]

#: The derivative kernels a module may hold.
KINDS = ("jac", "jac_all", "jac_out", "jac_ev", "sens", "var", "jac_xu")

_ZERO = sp.Integer(0)


class Differentiator:
    """Partial derivatives on an expression DAG, memoised per variable.

    ``d(e, z)`` visits only the nodes of ``e`` in which ``z`` occurs (by memoised
    free symbols), each once per ``z``. ``sign``, ``Heaviside`` and the
    conditions of a ``Piecewise`` are piecewise constant: their derivative is 0
    (a ``Piecewise`` is differentiated branch by branch).
    """

    def __init__(self):
        self._fs = Memo()
        self._memo: dict = {}  # z -> Memo of node -> derivative

    def free(self, e) -> frozenset:
        return memo_free_symbols(e, self._fs)

    def d(self, e, z):
        """``de/dz`` (a sympy expression, ``0`` when ``z`` does not occur in ``e``)."""
        if z not in self.free(e):
            return _ZERO
        memo = self._memo.setdefault(z, Memo())
        hit = memo.get(e)
        if hit is not None:
            return hit
        # iterative post-order over the nodes that contain z
        stack = [(e, False)]
        while stack:
            node, done = stack.pop()
            if node in memo:
                continue
            if not done:
                stack.append((node, True))
                for a in _args(node):
                    if a not in memo and z in self.free(a):
                        stack.append((a, False))
                continue
            memo[node] = self._rule(node, z, memo)
        return memo[e]

    def gradient(self, root, variables) -> dict:
        """``{z: d root/dz}`` for every `z` of `variables` that occurs in `root`, by reverse
        accumulation over the DAG (one pass for every variable at once).

        The adjoint of each node is the sum of its parents' contributions, kept as a node
        of its own (unevaluated sums and products: no term is copied into another
        sum), so the gradient shares what the expression shares.
        """
        V = frozenset(variables)
        if not (self.free(root) & V):
            return {}
        order, seen = [], set()
        stack = [(root, False)]
        while stack:  # post-order over the nodes that contain a variable
            node, done = stack.pop()
            if done:
                order.append(node)
                continue
            if node in seen:
                continue
            seen.add(node)
            stack.append((node, True))
            if node in V:
                continue
            for a in _args(node):
                if a not in seen and self.free(a) & V:
                    stack.append((a, False))
        contrib: dict = {root: [sp.Integer(1)]}
        out = {}
        for node in reversed(order):
            terms = [c for c in contrib.pop(node, ()) if c != 0]
            if not terms:
                continue
            adj = terms[0] if len(terms) == 1 else sp.Add(*terms, evaluate=False)
            if node in V:
                out[node] = adj
                continue
            for a, local in self._locals(node, V):
                contrib.setdefault(a, []).append(_times(adj, local))
        return out

    def _locals(self, e, V):
        """``(argument, d e/d argument)`` of node `e` for the arguments that hold a variable."""
        def live(a):
            return bool(self.free(a) & V)

        if e.is_Add:
            return [(a, sp.Integer(1)) for a in e.args if live(a)]
        if e.is_Mul:
            args = e.args
            return [(a, sp.Mul(*(args[:i] + args[i + 1:]))) for i, a in enumerate(args)
                    if live(a)]
        if e.is_Pow:
            b, x = e.args
            out = []
            if live(b):
                out.append((b, x * b ** (x - 1)))
            if live(x):
                out.append((x, e * sp.log(b)))
            return out
        if isinstance(e, (sp.sign, sp.Heaviside)) or not e.args:
            return []
        if isinstance(e, sp.Piecewise):
            out = []
            for k, (ex, c) in enumerate(e.args):
                if live(ex):
                    ind = [(sp.Integer(0), cj) for _, cj in e.args[:k]]
                    ind.append((sp.Integer(1), c))
                    if c is not sp.true:
                        ind.append((sp.Integer(0), sp.true))
                    out.append((ex, sp.Piecewise(*ind)))
            return out
        if isinstance(e, sp.Abs):
            a = e.args[0]
            return [(a, sp.sign(a))] if live(a) else []
        if isinstance(e, (sp.Max, sp.Min)):
            out = []
            for a in e.args:
                if not live(a):
                    continue
                others = [b for b in e.args if b is not a]
                cond = sp.And(*[(a >= b) if isinstance(e, sp.Max) else (a <= b) for b in others])
                out.append((a, sp.Piecewise((sp.Integer(1), cond), (sp.Integer(0), True))))
            return out
        if isinstance(e, sp.Function):
            out = []
            for i, a in enumerate(e.args):
                if live(a):
                    out.append((a, _fdiff(e, i)))
            return out
        if isinstance(e, (sp.core.relational.Relational, sp.logic.boolalg.Boolean)):
            return []
        raise CodegenError(f"cannot differentiate an expression of type {type(e).__name__}; "
                           "the analytic Jacobian is not available for this model")

    def _of(self, a, z, memo):
        if z not in self.free(a):
            return _ZERO
        return memo[a]

    def _rule(self, e, z, memo):
        if e == z:
            return sp.Integer(1)
        if e.is_Symbol or e.is_Number or not e.args:
            return _ZERO
        if e.is_Add:
            return sp.Add(*[self._of(a, z, memo) for a in e.args])
        if e.is_Mul:
            args = e.args
            terms = []
            for i, a in enumerate(args):
                da = self._of(a, z, memo)
                if da != 0:
                    terms.append(sp.Mul(*(args[:i] + (da,) + args[i + 1:])))
            return sp.Add(*terms)
        if e.is_Pow:
            b, x = e.args
            db, dx = self._of(b, z, memo), self._of(x, z, memo)
            out = _ZERO
            if db != 0:
                out = x * b ** (x - 1) * db
            if dx != 0:
                out = out + e * sp.log(b) * dx
            return out
        if isinstance(e, (sp.sign, sp.Heaviside)):
            return _ZERO
        if isinstance(e, sp.Piecewise):
            return sp.Piecewise(*[(self._of(ex, z, memo), c) for ex, c in e.args])
        if isinstance(e, sp.Abs):
            a = e.args[0]
            return sp.sign(a) * self._of(a, z, memo)
        if isinstance(e, (sp.Max, sp.Min)):
            # the derivative of the argument that is selected (ties: the first)
            pick = sp.Max if isinstance(e, sp.Max) else sp.Min
            pairs = []
            for a in e.args:
                others = [b for b in e.args if b is not a]
                cond = sp.And(*[(a >= b) if pick is sp.Max else (a <= b) for b in others])
                pairs.append((self._of(a, z, memo), cond))
            pairs[-1] = (pairs[-1][0], sp.true)
            return sp.Piecewise(*pairs)
        if isinstance(e, sp.Function):
            terms = []
            for i, a in enumerate(e.args):
                da = self._of(a, z, memo)
                if da != 0:
                    terms.append(_fdiff(e, i) * da)
            return sp.Add(*terms)
        if isinstance(e, (sp.core.relational.Relational, sp.logic.boolalg.Boolean)):
            return _ZERO
        raise CodegenError(f"cannot differentiate an expression of type {type(e).__name__}; "
                           "the analytic Jacobian is not available for this model")


def _m(R, i, j, symmetric, dyn_set):
    """``M[i, j]``; of a symmetric dynamic block, the lower-triangle entry for both."""
    if symmetric and j in dyn_set and j > i:
        return R.M[j, i]
    return R.M[i, j]


def _fdiff(e, i):
    """``d e/d e.args[i]`` of a function node (CodegenError without a derivative rule)."""
    try:
        f = e.fdiff(i + 1)
    except (sp.ArgumentIndexError, TypeError, ValueError):
        f = None
    if f is None or f.has(sp.DiracDelta) or f.has(sp.Derivative) or f.has(sp.Subs):
        raise CodegenError(
            f"cannot differentiate `{type(e).__name__}` (in the equations): no derivative "
            "rule; the analytic Jacobian is not available for this model (finite differences "
            "still are)")
    return f


def _times(adj, local):
    """``adj * local`` without distributing a number over a sum (which would copy the sum)."""
    if local == 1:
        return adj
    if adj == 1:
        return local
    if adj.is_Add and local.is_Rational or local.is_Add and adj.is_Rational:
        return sp.Mul(local, adj, evaluate=False) if local.is_Rational else \
            sp.Mul(adj, local, evaluate=False)
    return sp.Mul(adj, local)


def _args(e):
    if isinstance(e, sp.Piecewise):
        return [ex for ex, _ in e.args]  # conditions are piecewise constant
    if isinstance(e, (sp.sign, sp.Heaviside, sp.core.relational.Relational)):
        return ()
    return e.args


@dataclass(frozen=True)
class JSolve:
    """A looped solve of ``A`` (``m x m``, row major) whose factors are kept for more columns.

    ``kind``: ``"LDLT"`` (lower triangle of a symmetric ``A``) or ``"LU"`` (partial
    pivoting, the pivots kept); ``rows``: the state index of each row (a failing pivot
    of row ``a`` returns ``1 + rows[a]``); ``xd``: the names of ``xdot``'s dynamic entries.
    """

    kind: str
    m: int
    rows: tuple
    xd: tuple


_FACTOR = re.compile(r"^(L|U)_(\d+)_(\d+)$")
_INV = re.compile(r"^(iD|iU)_(\d+)$")


def _context(R, kin, dyn, symmetric, numeric):
    """The solve context of :func:`codegen._symbolic.plan_kernels` (same keys and roots)."""
    n = R.M.rows
    mkeys = [(a, b) for a, i in enumerate(dyn) for b, j in enumerate(dyn)
             if not (symmetric and b > a) and R.M[i, j] != 0]
    ckeys = [(a, k) for a, i in enumerate(dyn) for k in kin if R.M[i, k] != 0]
    return dict(R=R, kin=kin, dyn=dyn, symmetric=symmetric, numeric=numeric, mkeys=mkeys,
                ckeys=ckeys, m_roots=[R.M[dyn[a], dyn[b]] for a, b in mkeys],
                c_roots=[R.M[dyn[a], k] for a, k in ckeys],
                f_roots=[R.F[i, 0] for i in range(n)])


def plan_derivatives(plan: dict, events, kinds, *, outputs=None, sens_params=()) -> dict:
    """Plan the derivative kernels `kinds` of a model planned by :func:`codegen.generate.plan_all`.

    Parameters
    ----------
    plan : dict
        From :func:`codegen.generate.plan_all` (``renamed``, ``kin``, ``dyn``, ...).
    events : list of sympy.Expr
        The event functions in internal names (as the events kernel has them).
    kinds : iterable of str
        Among :data:`KINDS`.
    outputs : sequence of int, optional
        The outputs whose Jacobian ``jac_out`` writes (default: all).
    sens_params : sequence of int
        The parameters of ``sens``.

    Returns
    -------
    dict
        ``names`` (node -> name) and one :class:`codegen._symbolic.KernelPlan` per kind.
    """
    R = plan["renamed"]
    kin, dyn, symmetric = plan["kin"], plan["dyn"], plan["symmetric"]
    numeric = bool(plan["numeric"]) and bool(dyn)
    n = R.M.rows
    outs = list(R.outputs) if outputs is None else [R.outputs[i] for i in outputs]
    evs = list(events)
    ctx = _context(R, kin, dyn, symmetric, numeric)
    D = Differentiator()
    cols_all = list(R.xs) + list(R.us) + list(R.ps)
    kinds = tuple(kinds)
    need_cols = set()
    if "jac" in kinds:
        need_cols |= set(R.xs)
    if "jac_xu" in kinds:
        need_cols |= set(R.xs) | set(R.us)
    if any(k in kinds for k in ("jac_all", "jac_out", "jac_ev")):
        need_cols |= set(cols_all)
    sp_syms = [R.ps[i] for i in sens_params]
    if "sens" in kinds or "var" in kinds:
        need_cols |= set(R.xs) | set(sp_syms)
    # the residual's gradient for every row (reverse accumulation: all columns in one pass):
    # r_i = F_i - sum_j M_ij xdot_j (xdot held) on a dynamic row, F_k on a kinematic one
    V = [z for z in cols_all if z in need_cols]
    dyn_set = set(dyn)
    dR = {}
    for i in range(n):
        r = R.F[i, 0]
        if i in dyn_set:
            # a symmetric block: the lower triangle (the one the factorisation reads) for both
            r = r - sp.Add(*[_m(R, i, j, symmetric, dyn_set) * R.rd[j] for j in range(n)
                             if R.M[i, j] != 0])
        # forward (per column: what the rows share is differentiated once; on the Linkage
        # Leg 5.5k operations, reverse accumulation per row took 6.1k)
        for z in V:
            dR[(i, z)] = D.d(r, z)
    dG = {}
    for tag, exprs in (("out", outs if "jac_out" in kinds else []),
                       ("ev", evs if "jac_ev" in kinds else [])):
        for r, g in enumerate(exprs):
            grad = D.gradient(g, (*cols_all, *R.rd))
            for z in (*cols_all, *R.rd):
                dG[(tag, r, z)] = grad.get(z, _ZERO)
    solve_roots = list(R.guards) + ctx["m_roots"] + ctx["c_roots"] + ctx["f_roots"]
    extra = [e for e in (*dR.values(), *dG.values()) if e != 0]
    dag = Dag(solve_roots + outs + evs + extra, rates=R.rd)
    ctx.update(dR=dR, dG=dG, outs=outs, evs=evs)
    result = {"names": dag.names}
    W = len(cols_all)
    for kind in kinds:
        if kind == "jac":
            result[kind] = _deriv_kernel(dag, ctx, list(R.xs), "xdot", None)
        elif kind == "jac_all":
            result[kind] = _deriv_kernel(dag, ctx, cols_all, "xdot", None)
        elif kind == "jac_xu":
            result[kind] = _deriv_kernel(dag, ctx, list(R.xs) + list(R.us), "xdot", None)
        elif kind == "jac_out":
            result[kind] = _deriv_kernel(dag, ctx, cols_all, "out", None)
        elif kind == "jac_ev":
            result[kind] = _deriv_kernel(dag, ctx, cols_all, "ev", None)
        elif kind in ("sens", "var"):
            result[kind] = _deriv_kernel(dag, ctx, list(R.xs) + sp_syms, kind,
                                         len(sens_params))
        else:
            raise CodegenError(f"unknown derivative kernel {kind!r}; kinds: {', '.join(KINDS)}")
    result["width"] = W
    return result


def _deriv_kernel(dag, ctx, cols, rows, k_sens):
    """One derivative kernel: the solve for xdot, the columns ``dxdot/dz`` for `cols`, and
    its outputs (`rows`: ``"xdot"``, ``"out"``, ``"ev"`` or ``"sens"``)."""
    R = ctx["R"]
    n = R.M.rows
    kin, dyn = ctx["kin"], ctx["dyn"]
    names = dag.names
    numeric = ctx["numeric"]
    gkey = {"out": "out", "ev": "ev"}.get(rows)
    gexprs = ctx["outs"] if rows == "out" else ctx["evs"] if rows == "ev" else []
    # is the solve needed? the rates' derivatives always are, except for outputs/events
    # that read no rate
    need_solve = True
    if gkey is not None:
        need_solve = any(ctx["dG"][(gkey, r, rd)] != 0 for r in range(len(gexprs)) for rd in R.rd)
    walk = dag.walker()
    if need_solve and not numeric:
        base = sym._kernel(dag, ctx, [], solve=True, out_xdot=True)
        st = [s for s in base.statements if s[0] != "out"]
        for s in st:
            if s[0] == "def":
                walk.seen.add(s[1])
    else:
        st = []

    def put(stmt, *used):
        for e in used:
            st.extend(("def", d) for d in walk.defs(e))
        st.append(stmt)

    def let(name, e):
        """`e` as a named value (a number stays a number)."""
        if e.is_Number:
            return e
        if e.is_Symbol:
            walk.defs(e)
            return e
        put(("let", name, e), e)
        return sp.Symbol(name)

    XD = [sp.Symbol(f"XD_{i}") for i in range(n)]
    m = len(dyn)
    JX = {}
    if need_solve and numeric:
        _numeric_base(ctx, st, put, XD)
    if need_solve:
        factors = _factors(st) if not numeric else None
        Mfull = R.M
        colvals = []
        for c, z in enumerate(cols):
            col = {}
            for k in kin:
                col[k] = let(f"JX_{k}_{c}", ctx["dR"][(k, z)])
            B = []
            for i in dyn:
                e = ctx["dR"][(i, z)]
                terms = [Mfull[i, k] * col[k] for k in kin if Mfull[i, k] != 0 and col[k] != 0]
                B.append(e - sp.Add(*terms) if terms else e)
            colvals.append((col, B))
        if numeric:
            put(("jarrays_cols", m, len(cols)))
            for c, (_col, B) in enumerate(colvals):
                for a, b in enumerate(B):
                    if b != 0:
                        put(("store", "JB", c * m + a, b), b)
            js = JSolve("LDLT" if ctx["symmetric"] else "LU", m, tuple(dyn),
                        tuple(f"XD_{i}" for i in dyn))
            outn = tuple(tuple(f"JX_{i}_{c}" for i in dyn) for c in range(len(cols)))
            st.append(("jsolve", js, len(cols), outn))
            for c, (col, _B) in enumerate(colvals):
                for i in dyn:
                    col[i] = sp.Symbol(f"JX_{i}_{c}")
                JX[c] = col
        elif rows == "sens":
            _sens_after_product(colvals, cols, len(R.ps), k_sens, n, kin, dyn, factors,
                                ctx["symmetric"], XD, put, let)
            rows = "done"
        else:
            for c, (col, B) in enumerate(colvals):
                sol = _substitute(factors, B, c, ctx["symmetric"], let)
                for a, i in enumerate(dyn):
                    col[i] = sol[a]
                JX[c] = col
    # the kernel's outputs
    if rows == "done":
        pass
    elif rows == "xdot":
        W = len(cols)
        for i in range(n):
            for c in range(W):
                v = JX[c][i]
                put(("out", i * W + c, v), v)
    elif rows in ("out", "ev"):
        W = len(cols)
        for r in range(len(gexprs)):
            for c, z in enumerate(cols):
                e = ctx["dG"][(gkey, r, z)]
                terms = []
                if need_solve:
                    for i, rd in enumerate(R.rd):
                        g_rd = ctx["dG"][(gkey, r, rd)]
                        if g_rd != 0 and JX[c][i] != 0:
                            terms.append(g_rd * JX[c][i])
                v = e + sp.Add(*terms) if terms else e
                put(("out", r * W + c, v), v)
    elif rows == "var":  # [xdot, J_x Phi + J_p Pi], Phi n x n in x, Pi k x n in p after n_p
        k = k_sens
        n_p = len(R.ps)
        for i in range(n):
            put(("out", i, XD[i]), XD[i])
        Phi = [[sp.Symbol(f"xs_{n + i * n + c}") for c in range(n)] for i in range(n)]
        Pi = [[sp.Symbol(f"ps_{n_p + j * n + c}") for c in range(n)] for j in range(k)]
        for i in range(n):
            for c in range(n):
                terms = [JX[l][i] * Phi[l][c] for l in range(n) if JX[l][i] != 0]
                terms += [JX[n + j][i] * Pi[j][c] for j in range(k) if JX[n + j][i] != 0]
                v = sp.Add(*terms) if terms else _ZERO
                put(("out", n + i * n + c, v), v)
    else:  # sens: [xdot, J_x S~ + J_p s]
        k = k_sens
        for i in range(n):
            put(("out", i, XD[i]), XD[i])
        S = [[sp.Symbol(f"xs_{n + i * k + j}") for j in range(k)] for i in range(n)]
        for j in range(k):
            sj = _scale_name(j, cols[n + j], len(R.ps), let)
            for i in range(n):
                terms = [JX[l][i] * S[l][j] for l in range(n) if JX[l][i] != 0]
                if JX[n + j][i] != 0:
                    terms.append(JX[n + j][i] * sj)
                v = sp.Add(*terms) if terms else _ZERO
                put(("out", n + i * k + j, v), v)
    st = _prune(st, names)
    reads = set()
    memo: dict = {}
    for s in st:
        reads |= _reads_of(s, names, memo)
    reads = frozenset(r for r in reads if r == "tt" or r[:3] in ("xs_", "us_", "ps_"))
    return sym.KernelPlan(tuple(st), reads)


def _scale_name(j, col, n_p, let):
    """``JS_j``, the scale of sensitivity column `j` (parameter `col`): ``|p_j|`` (1 where
    ``p_j = 0``) where the flag ``p[n_p]`` is not 0, else 1. (The scales themselves read
    from ``p`` made the leg's kernel 9 % slower: 1,875 against 1,726 ns.)"""
    flag = sp.Symbol(f"ps_{n_p}")
    return let(f"JS_{j}", sp.Piecewise((sp.Abs(col), sp.Ne(col, 0) & sp.Ne(flag, 0)),
                                       (sp.Integer(1), True)))


def _sens_after_product(colvals, cols, n_p, k, n, kin, dyn, factors, symmetric, XD, put,
                        let):
    """The outputs of ``sens`` on an unrolled solve, the product before the solve.

    The dynamic rows of ``J_x S~ + J_p s`` are ``A^-1 (B_x S~ + B_p s)``, ``B`` the
    right-hand sides of the columns before the solve: ``k`` solves instead of one per
    column (``n + k``), and ``B`` is sparser than its solution (the factors of ``A`` fill
    every dynamic row). The kinematic rows are the product itself.
    """
    S = [[sp.Symbol(f"xs_{n + i * k + j}") for j in range(k)] for i in range(n)]
    for i in range(n):
        put(("out", i, XD[i]), XD[i])
    # each column's right-hand side named once (it serves every parameter); on a dynamic
    # row i the name JX_i_c holds the value before the solve
    B = [[let(f"JX_{i}_{c}", b) for i, b in zip(dyn, Bc, strict=True)]
         for c, (_col, Bc) in enumerate(colvals)]
    for j in range(k):
        sj = _scale_name(j, cols[n + j], n_p, let)
        comb = []
        for a in range(len(dyn)):
            terms = [B[c][a] * S[c][j] for c in range(n) if B[c][a] != 0]
            if B[n + j][a] != 0:
                terms.append(B[n + j][a] * sj)
            comb.append(sp.Add(*terms) if terms else _ZERO)
        sol = _substitute(factors, comb, j, symmetric, let)
        for a, i in enumerate(dyn):
            put(("out", n + i * k + j, sol[a]), sol[a])
        for i in kin:
            col = [colvals[c][0][i] for c in range(n + k)]
            terms = [col[c] * S[c][j] for c in range(n) if col[c] != 0]
            if col[n + j] != 0:
                terms.append(col[n + j] * sj)
            v = sp.Add(*terms) if terms else _ZERO
            put(("out", n + i * k + j, v), v)


def _numeric_base(ctx, st, put, XD):
    """The looped block's statements: A and b stored, factored with pivots kept, xdot named."""
    R = ctx["R"]
    kin, dyn = ctx["kin"], ctx["dyn"]
    m = len(dyn)
    n = R.M.rows
    for k, g in enumerate(R.guards):
        if g.is_Number:
            if abs(float(g)) <= sym.GUARD_TOL:
                st.append(("guard", sp.Integer(0), 1 + n + k))
            continue
        put(("guard", g, 1 + n + k), g)
    st.append(("arrays", m))
    for (a, b), e in zip(ctx["mkeys"], ctx["m_roots"], strict=True):
        put(("store", "A", a * m + b, e), e)
    Fv = ctx["f_roots"]
    for k in kin:
        put(("let", f"XD_{k}", Fv[k]), Fv[k])
    for a, i in enumerate(dyn):
        terms = [R.M[i, k] * XD[k] for k in kin if R.M[i, k] != 0]
        e = Fv[i] - sp.Add(*terms) if terms else Fv[i]
        put(("store", "b", a, e), e)
    st.append(("jfactor", JSolve("LDLT" if ctx["symmetric"] else "LU", m, tuple(dyn),
                                 tuple(f"XD_{i}" for i in dyn))))


def _factors(st):
    """The named factors of the unrolled solve in `st`: ``L``, ``U`` (dicts of (i, j)) and
    the inverse pivots ``inv`` (index -> symbol)."""
    L, U, inv = {}, {}, {}
    for s in st:
        if s[0] != "let":
            continue
        got = _FACTOR.match(s[1])
        if got:
            (L if got.group(1) == "L" else U)[(int(got.group(2)), int(got.group(3)))] = \
                sp.Symbol(s[1])
            continue
        got = _INV.match(s[1])
        if got:
            inv[int(got.group(2))] = sp.Symbol(s[1])
    return L, U, inv


def _substitute(factors, B, c, symmetric, let):
    """Forward and back substitution of the column `B` with the unrolled factors."""
    L, U, inv = factors
    m = len(B)
    zs = []
    for i in range(m):
        terms = [L[(i, q)] * zs[q] for q in range(i) if (i, q) in L and zs[q] != 0]
        e = B[i] - sp.Add(*terms) if terms else B[i]
        zs.append(let(f"JZ_{i}_{c}", e) if e != 0 else _ZERO)
    xs = [None] * m
    for i in reversed(range(m)):
        if symmetric:  # x_i = z_i / D_i - sum_k L_ki x_k
            terms = [L[(q, i)] * xs[q] for q in range(i + 1, m) if (q, i) in L and xs[q] != 0]
            e = zs[i] * inv[i] - sp.Add(*terms) if terms else zs[i] * inv[i]
        else:  # x_i = (z_i - sum_q U_iq x_q) / U_ii
            terms = [U[(i, q)] * xs[q] for q in range(i + 1, m) if (i, q) in U and xs[q] != 0]
            e = (zs[i] - sp.Add(*terms)) * inv[i] if terms else zs[i] * inv[i]
        xs[i] = let(f"JY_{i}_{c}", e) if e != 0 else _ZERO
    return xs


def _reads_of(s, names, memo):
    kind = s[0]
    if kind == "jfactor":
        return {"A", "b"}
    if kind == "jsolve":
        return {"A", "JB", "JPIV"}
    if kind in ("arrays", "jarrays_cols"):
        return set()
    return sym._statement_reads(s, names, memo)


def _prune(st, names):
    """Drop the assignments nothing later reads (:func:`codegen._symbolic._prune` with the
    looped multi-column solve)."""
    needed, kept, memo = set(), [], {}
    for s in reversed(st):
        kind = s[0]
        if kind == "def" and names[s[1]] not in needed:
            continue
        if kind in ("let", "tol") and s[1] not in needed:
            continue
        if kind == "jsolve":
            if not any(x in needed for col in s[3] for x in col):
                continue
            needed |= {"A", "JB", "JPIV"}
        if kind == "jfactor":
            if not (any(x in needed for x in s[1].xd) or "A" in needed):
                continue
            needed |= {"A", "b"}
        if kind == "store" and s[1] not in needed:
            continue
        if kind == "arrays" and "A" not in needed:
            continue
        if kind == "jarrays_cols" and "JB" not in needed:
            continue
        needed |= _reads_of(s, names, memo)
        kept.append(s)
    return kept[::-1]
