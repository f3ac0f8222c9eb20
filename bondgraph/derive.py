"""Deriving the causal equations of a bond graph with sympy.

The result is the descriptor form (see :mod:`bondgraph.system`)::

    M(x, p) xdot = F(x, u, p, t)

How it is formed:

1. Every bond ``b`` has an effort ``e_b`` and a flow ``f_b``. Causality says
   which element computes each: the element that receives effort on ``b``
   computes ``f_b``, the other computes ``e_b``.
2. The causal rules form a dependency graph on these variables. Its strongly
   connected components are the algebraic (zero-order) loops. Acyclic parts
   are evaluated in order; each loop is torn: tear variables are chosen first
   where a causal rule would divide by a modulus that can vanish (a TF or MTF
   in reverse causality whose modulus is not a number: a moment arm, a
   rotation), then greedily until the rest is acyclic. The tear equations are
   used in their acausal (division-free) form ``A(x) T = b``, which is linear
   for linear elements, and solved by Cramer's rule ``T = adj(A) b / det(A)``
   (fraction-free), so the only denominator is ``det(A)``: it vanishes exactly
   at the singular configurations of a closed chain, never at a regular one.
3. A storage element in derivative causality (a dependent inertia) has effort
   ``e = m d/dt f(x, t)``: its input flow is a known function of the states
   (its kinematic map), differentiated by the chain rule
   ``d/dt f = sum_j (df/dx_j) xdot_j + df/dt``. No parameter ever reaches a
   denominator this way, so a dependent inertia whose parameter is 0 drops out.
4. One residual per state: ``m v' - e`` (inertia, flow form), ``p' - e``
   (momentum form), ``q' - f`` (capacitor), ``theta' - f`` (integrated
   displacement). They are linear in ``xdot``: ``M`` is their Jacobian with
   respect to ``xdot`` and ``F`` minus their value at ``xdot = 0``. Rows that
   are explicit (``theta' = omega``) are eliminated from the others, so
   ``M = blockdiag(1, M_dyn)`` up to ordering, and never inverted.
"""

from __future__ import annotations

import graphlib

import sympy as sp
from sympy.matrices.exceptions import NonInvertibleMatrixError

from ._symbolic import Memo, linear_split, memo_xreplace, quick_float_zero, time_derivative
from .causality import Causality, assign_causality
from .digraph import DiGraph
from .errors import DerivationError, ModelError
from .graph import LAW_SYMBOLS, FrozenGraph, T, sanitize
from .system import DerivedSystem, StateInfo

_ZERO = sp.S.Zero

__all__ = ["derive_equations", "derive"]


class _Rule:
    """How one bond variable is computed: ``var = expr``; ``residual`` is its acausal form."""

    __slots__ = ("expr", "residual", "divides", "element")

    def __init__(self, expr, residual, element, divides=False):
        self.expr = expr
        self.residual = residual
        self.element = element
        self.divides = divides


def _invert_law(law, sym_in, sym_out, label: str):
    """Solve ``sym_out = law(sym_in)`` for ``sym_in``; error unless the solution is unique."""
    try:
        sols = sp.solve(sp.Eq(sym_out, law), sym_in)
    except (NotImplementedError, ValueError) as err:
        raise DerivationError(f"{label}: causality needs the inverse of its law {law}, which sympy cannot form ({err}); give the inverse law instead") from err
    if len(sols) != 1:
        raise DerivationError(
            f"{label}: causality needs the inverse of its law {law}, which has {len(sols)} solutions; "
            f"give the law in the other causal form"
        )
    return sols[0]


def derive_equations(
    fg: FrozenGraph,
    causality: Causality | None = None,
    *,
    simplify: bool = False,
    states: list | None = None,
    dependent: list | None = None,
) -> DerivedSystem:
    """Derive ``M(x, p) xdot = F(x, u, p, t)`` and every bond's effort, flow and power.

    Parameters
    ----------
    fg : FrozenGraph
    causality : Causality, optional
        From :func:`assign_causality`; computed (with `states`/`dependent`) when omitted.
    simplify : bool
        Apply ``sympy.simplify`` to ``M`` and ``F`` (for small models and display).

    Returns
    -------
    DerivedSystem

    Raises
    ------
    DerivationError
        For a nonlinear algebraic loop, a law that cannot be inverted as the
        causality needs, or derivative causality needing a derivative of an input.
    """
    if causality is None:
        causality = assign_causality(fg, states=states, dependent=dependent)
    eff = causality.effort_in
    els = fg.elements
    nb = fg.n_bonds
    bsafe = [sanitize(n) for n in fg.bond_names]
    E = [sp.Symbol(f"e_{bsafe[b]}", real=True) for b in range(nb)]
    Fv = [sp.Symbol(f"f_{bsafe[b]}", real=True) for b in range(nb)]

    # ---- states -----------------------------------------------------------------------------
    state_syms: list[sp.Symbol] = []
    state_info: list[StateInfo] = []
    storage_state: dict[int, sp.Symbol] = {}
    for i in causality.integral:
        el = els[i]
        if el.kind == "I":
            form = el.form
            nm = el.state or (f"v_{sanitize(el.name)}" if form == "flow" else f"p_{sanitize(el.name)}")
            kind = "flow" if form == "flow" else "momentum"
        else:
            nm = el.state or f"q_{sanitize(el.name)}"
            kind = "displacement"
        sym = sp.Symbol(nm, real=True)
        storage_state[i] = sym
        state_syms.append(sym)
        state_info.append(StateInfo(nm, kind, el.name))
    for sym, ei, _dname in fg.displacements:
        state_syms.append(sym)
        state_info.append(StateInfo(sym.name, "displacement", els[ei].name))
    names = [s.name for s in state_syms]
    param_names = {p.symbol.name for p in fg.params}
    input_names = {s.name for s in fg.inputs}
    clash = [n for n in names if n in param_names or n in input_names]
    if len(set(names)) != len(names) or clash:
        dup = sorted({n for n in names if names.count(n) > 1} | set(clash))
        raise ModelError(
            f"state names {dup} collide with each other or with parameters/inputs; give the storage "
            f"elements explicit `state=` names"
        )
    rates = [sp.Symbol(f"{s.name}_dot", real=True) for s in state_syms]

    # ---- causal rules -----------------------------------------------------------------------
    rules: dict[sp.Symbol, _Rule] = {}
    Dsyms: dict[int, sp.Symbol] = {}  # derivative-causality storage -> symbol for d/dt(input)

    for i, el in enumerate(els):
        inc = fg.incidence[i]
        k = el.kind
        lab = el.label
        if k in ("Se", "Sf", "C", "I", "R"):
            b, sign = inc[0]
            s = sign if k in ("C", "I", "R") else -sign  # element flow = s * f_b
            recv = eff[b] == i
            if k == "Se":
                rules[E[b]] = _Rule(el.effort, E[b] - el.effort, i)
            elif k == "Sf":
                rules[Fv[b]] = _Rule(s * el.flow, s * Fv[b] - el.flow, i)
            elif k == "I":
                if recv:  # integral
                    x = storage_state[i]
                    if el.form == "flow":
                        fl = x
                    elif el.law is not None:
                        fl = el.law.xreplace({LAW_SYMBOLS["p"]: x})
                    else:
                        fl = x / el.inertance
                    rules[Fv[b]] = _Rule(s * fl, s * Fv[b] - fl, i)
                else:  # derivative: e = m d/dt(f_el)
                    if el.law is not None:
                        raise DerivationError(
                            f"{lab}: in derivative causality, but its law is nonlinear; make it a "
                            f"state (prefer='state') or give it a linear inertance"
                        )
                    D = sp.Symbol(f"D__{sanitize(el.name)}", real=True)
                    Dsyms[i] = D
                    rules[E[b]] = _Rule(el.inertance * D, E[b] - el.inertance * D, i)
            elif k == "C":
                if not recv:  # integral: effort from the displacement
                    x = storage_state[i]
                    if el.law is not None:
                        ef = el.law.xreplace({LAW_SYMBOLS["q"]: x})
                    elif el.stiffness is not None:
                        ef = el.stiffness * x
                    else:
                        ef = x / el.compliance
                    rules[E[b]] = _Rule(ef, E[b] - ef, i)
                else:  # derivative: f = c d/dt(e)
                    if el.law is not None:
                        raise DerivationError(
                            f"{lab}: in derivative causality, but its law is nonlinear; make it a state"
                        )
                    comp = el.compliance if el.compliance is not None else 1 / el.stiffness
                    D = sp.Symbol(f"D__{sanitize(el.name)}", real=True)
                    Dsyms[i] = D
                    rules[Fv[b]] = _Rule(s * comp * D, s * Fv[b] - comp * D, i)
            elif k == "R":
                fe = s * Fv[b]
                if not recv:  # resistance causality: effort out
                    if el.resistance is not None:
                        ex = el.resistance * fe
                    elif el.law is not None:
                        ex = el.law.xreplace({LAW_SYMBOLS["f"]: fe})
                    else:
                        ex = _invert_law(el.conductance_law, LAW_SYMBOLS["e"], LAW_SYMBOLS["f"], lab).xreplace(
                            {LAW_SYMBOLS["f"]: fe})
                    rules[E[b]] = _Rule(ex, E[b] - ex, i)
                else:  # conductance causality: flow out
                    if el.resistance is not None:
                        fl = E[b] / el.resistance
                        res = E[b] - el.resistance * fe
                    elif el.conductance_law is not None:
                        fl = el.conductance_law.xreplace({LAW_SYMBOLS["e"]: E[b]})
                        res = fe - fl
                    else:
                        fl = _invert_law(el.law, LAW_SYMBOLS["f"], LAW_SYMBOLS["e"], lab).xreplace(
                            {LAW_SYMBOLS["e"]: E[b]})
                        res = E[b] - el.law.xreplace({LAW_SYMBOLS["f"]: fe})
                    rules[Fv[b]] = _Rule(s * fl, res, i, divides=el.resistance is not None)
        elif el.is_two_port:
            (b0, _), (b1, _) = inc if inc[0][1] > 0 else (inc[1], inc[0])
            n = el.modulus
            # a rule that divides by a modulus that can vanish (any non-numeric modulus:
            # a modulated one, or a parameter such as a moment arm) is torn instead
            divides = not sp.sympify(n, strict=True).is_Number
            if k in ("TF", "MTF"):
                r0 = E[b0] - n * E[b1]
                r1 = Fv[b1] - n * Fv[b0]
                if eff[b1] == i:  # forward
                    rules[E[b0]] = _Rule(n * E[b1], r0, i)
                    rules[Fv[b1]] = _Rule(n * Fv[b0], r1, i)
                else:
                    rules[E[b1]] = _Rule(E[b0] / n, r0, i, divides=divides)
                    rules[Fv[b0]] = _Rule(Fv[b1] / n, r1, i, divides=divides)
            else:
                r0 = E[b0] - n * Fv[b1]
                r1 = E[b1] - n * Fv[b0]
                if eff[b0] != i:  # receives flow on both: impedance causality
                    rules[E[b0]] = _Rule(n * Fv[b1], r0, i)
                    rules[E[b1]] = _Rule(n * Fv[b0], r1, i)
                else:
                    rules[Fv[b1]] = _Rule(E[b0] / n, r0, i, divides=divides)
                    rules[Fv[b0]] = _Rule(E[b1] / n, r1, i, divides=divides)
        elif k == "0":
            kb, ks = next((b, sg) for b, sg in inc if eff[b] == i)
            total = sum(sg * Fv[b] for b, sg in inc)
            others = sum(sg * Fv[b] for b, sg in inc if b != kb)
            rules[Fv[kb]] = _Rule(-ks * others, total, i)
            for b, _ in inc:
                if b != kb:
                    rules[E[b]] = _Rule(E[kb], E[b] - E[kb], i)
        elif k == "1":
            kb, ks = next((b, sg) for b, sg in inc if eff[b] != i)
            total = sum(sg * E[b] for b, sg in inc)
            others = sum(sg * E[b] for b, sg in inc if b != kb)
            rules[E[kb]] = _Rule(-ks * others, total, i)
            for b, _ in inc:
                if b != kb:
                    rules[Fv[b]] = _Rule(Fv[kb], Fv[b] - Fv[kb], i)

    # probes (flow_of / effort_of) stand for bond variables
    def element_flow(i):
        el = els[i]
        inc = fg.incidence[i]
        if el.kind == "1":
            b = next(b for b, _ in inc if eff[b] != i)
            return Fv[b]
        b, sign = inc[0]
        s = sign if el.kind in ("C", "I", "R") else -sign
        return s * Fv[b]

    def element_effort(i):
        el = els[i]
        inc = fg.incidence[i]
        if el.kind == "0":
            b = next(b for b, _ in inc if eff[b] == i)
            return E[b]
        return E[inc[0][0]]

    probe_map = {}
    for sym, var, ei in fg.probes:
        probe_map[sym] = element_flow(ei) if var == "f" else element_effort(ei)
    if probe_map:
        for r in rules.values():
            r.expr = sp.sympify(r.expr, strict=True).xreplace(probe_map)
            r.residual = sp.sympify(r.residual, strict=True).xreplace(probe_map)

    # ---- evaluate in causal order, tearing loops ---------------------------------------------
    allvars = set(rules)
    if len(allvars) != 2 * nb:
        missing = [str(v) for v in E + Fv if v not in rules]
        raise DerivationError(f"internal: bond variables without a causal rule: {missing[:6]}")
    preds = {v: sp.sympify(r.expr, strict=True).free_symbols & allvars for v, r in rules.items()}
    value: dict = {}
    loops = []
    indicators = []  # (elements, det / scale) of every loop whose matrix moves
    order = _acyclic_order(preds)
    if order is not None:  # no algebraic loop: any causal order gives the same values
        for v in order:
            value[v] = sp.sympify(rules[v].expr, strict=True).xreplace(value)
        order = ()
    else:
        dep = DiGraph(rules)
        for v in rules:
            for s_ in preds[v]:
                dep.add_edge(s_, v)  # s_ must be known before v
        order = dep.condensation_order()
    moving = set(state_syms) | {T} | set(fg.inputs) | {pr[0] for pr in fg.probes}
    for members in order:
        if len(members) == 1:
            (v,) = members
            if not dep.has_edge(v, v):
                value[v] = sp.sympify(rules[v].expr, strict=True).xreplace(value)
                continue
        solved, indicator = _solve_loop(members, rules, dep, value, els, fg, moving)
        value.update(solved)
        loops.append(tuple(sorted(str(m) for m in members)))
        if indicator is not None:
            indicators.append(indicator)

    # ---- derivative causality: d/dt of the kinematic maps -------------------------------------
    Dsub = {}
    rate_of = dict(zip(state_syms, rates))
    dcache = Memo()
    for i, D in Dsyms.items():
        el = els[i]
        inp = element_flow(i) if el.kind == "I" else element_effort(i)
        f_expr = sp.sympify(inp, strict=True).xreplace(value)
        bad = f_expr.free_symbols & (set(Dsyms.values()) | set(fg.inputs))
        if bad:
            what = ", ".join(sorted(str(s) for s in bad))
            raise DerivationError(
                f"{el.label}: in derivative causality its input depends on {what}, whose time "
                f"derivative is not available; give the input as an expression of t, or make "
                f"{el.label} a state"
            )
        Dsub[D] = time_derivative(f_expr, rate_of, T, dcache)
    if Dsub:
        xcache = Memo()
        value = {k: memo_xreplace(v, Dsub, xcache) for k, v in value.items()}

    # ---- one residual per state ----------------------------------------------------------------
    residuals = []
    for i in causality.integral:
        el = els[i]
        b, _ = fg.incidence[i][0]
        x = storage_state[i]
        xd = rate_of[x]
        if el.kind == "I":
            e_el = value[E[b]]
            if el.form == "flow":
                residuals.append(el.inertance * xd - e_el)
            else:
                residuals.append(xd - e_el)
        else:
            residuals.append(xd - sp.sympify(element_flow(i), strict=True).xreplace(value))
    for sym, ei, _ in fg.displacements:
        residuals.append(rate_of[sym] - sp.sympify(element_flow(ei), strict=True).xreplace(value))
    n = len(state_syms)
    M = sp.zeros(n, n)
    Fm = sp.zeros(n, 1)
    lcache = Memo()
    for row, r in enumerate(residuals):
        c0, co = linear_split(r, rates, lcache, what=f"the equation of state {names[row]!r}")
        Fm[row] = -c0
        for j, rt in enumerate(rates):
            if rt in co:
                M[row, j] = co[rt]
    # eliminate explicit (kinematic) rows from the others
    explicit = [i for i in range(n) if all(M[i, j] == (1 if i == j else 0) for j in range(n))]
    for i in explicit:
        for k in range(n):
            if k != i and M[k, i] != 0:
                Fm[k] = Fm[k] - M[k, i] * Fm[i]
                M[k, i] = 0
    rate_known = {rates[i]: Fm[i] for i in explicit}
    if simplify:
        M = M.applyfunc(sp.simplify)
        Fm = Fm.applyfunc(sp.simplify)

    # ---- outputs: every bond's effort, flow, power ---------------------------------------------
    outputs = {}
    ocache = Memo()
    for b in range(nb):
        e_ = memo_xreplace(value[E[b]], rate_known, ocache)
        f_ = memo_xreplace(value[Fv[b]], rate_known, ocache)
        outputs[f"e_{bsafe[b]}"] = e_
        outputs[f"f_{bsafe[b]}"] = f_
        # 0 * x asks sympy whether x is finite, recursively: a power is 0 when either is
        outputs[f"P_{bsafe[b]}"] = _ZERO if e_ is _ZERO or f_ is _ZERO else e_ * f_

    # ---- parameters ----------------------------------------------------------------------------
    params = tuple(p.symbol for p in fg.params)
    defaults, default_exprs = _param_defaults(fg)
    bonds = tuple(
        {
            "index": b,
            "name": fg.bond_names[b],
            "tail": els[fg.bonds[b][0]].name,
            "head": els[fg.bonds[b][1]].name,
            "effort_in": els[eff[b]].name,
        }
        for b in range(nb)
    )
    return DerivedSystem(
        name=fg.name,
        states=tuple(state_syms),
        state_info=tuple(state_info),
        rates=tuple(rates),
        inputs=tuple(fg.inputs),
        params=params,
        param_defaults=defaults,
        t=T,
        M=sp.ImmutableMatrix(M),
        F=sp.ImmutableMatrix(Fm),
        outputs=outputs,
        bonds=bonds,
        dependent=tuple(els[i].name for i in causality.derivative),
        loops=tuple(loops),
        singularities=tuple(
            (f"singular_{k}", expr, _loop_description(elems))
            for k, (elems, expr) in enumerate(indicators)),
        param_default_exprs=default_exprs,
        param_units={p.symbol.name: p.unit for p in fg.params if p.unit},
    )


def _loop_description(labels) -> str:
    """``the closed loop through foot, tendon, thigh, tibia``: its submodels, else elements."""
    names = [lab.split(" ", 1)[1].strip("'") for lab in labels]
    spaces = sorted({n.split(".", 1)[0] for n in names if "." in n})
    if spaces:
        return f"the closed loop through {', '.join(spaces)}"
    shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
    return f"the closed loop through {shown}"


def _param_defaults(fg: FrozenGraph):
    exprs = {}
    values = {}
    missing = []
    for p in fg.params:
        if p.default is None:
            missing.append(p.name)
        elif isinstance(p.default, (int, float)):
            values[p.symbol] = float(p.default)
        else:
            d = sp.sympify(p.default, strict=True)
            if d.free_symbols:
                exprs[p.name] = d
            else:
                values[p.symbol] = float(d)
    if missing:
        raise ModelError(
            f"parameters {missing} have no default value; declare them with a default, e.g. "
            f"graph.param({missing[0]!r}, 1.0), or bind them when adding the submodel"
        )
    pending = dict(exprs)
    by_name = {p.name: p.symbol for p in fg.params}
    for _ in range(len(pending) + 1):
        progressed = False
        for nm, d in list(pending.items()):
            if d.free_symbols <= set(values):
                values[by_name[nm]] = float(d.xreplace(values))
                del pending[nm]
                progressed = True
        if not pending or not progressed:
            break
    if pending:
        raise ModelError(
            f"parameter defaults {sorted(pending)} depend on each other in a cycle or on unknown "
            f"symbols; give one of them a number"
        )
    return {p.symbol.name: values[p.symbol] for p in fg.params}, {
        by_name[nm].name: d for nm, d in exprs.items()
    }


def _acyclic_order(preds: dict):
    """The variables in an order where each comes after those it reads (``preds``), or
    None when some of them form an algebraic loop (a cycle, or a variable reading itself)."""
    try:
        return list(graphlib.TopologicalSorter(preds).static_order())
    except graphlib.CycleError:
        return None


def _solve_loop(members, rules, dep, value, els, fg, moving=frozenset()):
    """Tear and solve one algebraic loop (a strongly connected set of bond variables)."""
    members = set(members)
    sub = dep.subgraph(members)
    tears = [v for v in members if rules[v].divides]
    for v in tears:
        sub.remove_node(v)
    while True:
        cyc_nodes = sub.find_cycle()
        if cyc_nodes is None:
            break
        best = max(cyc_nodes, key=lambda v: (sub.in_degree(v) * sub.out_degree(v), str(v)))
        tears.append(best)
        sub.remove_node(best)
    tears = sorted(set(tears), key=str)
    local = dict(value)
    for v in sub.topological_order():
        local[v] = sp.sympify(rules[v].expr, strict=True).xreplace(local)
    torn = set(tears)
    known = {k: w for k, w in local.items() if k not in torn}  # once, not once per tear
    resid = [sp.sympify(rules[t].residual, strict=True).xreplace(known) for t in tears]
    # every other variable of the loop is now in terms of the tears: R(T) = A T - b = 0
    elems = sorted({els[rules[v].element].label for v in members})
    lcache = Memo()
    n_t = len(tears)
    A = sp.zeros(n_t, n_t)
    b = sp.zeros(n_t, 1)
    try:
        for i, r in enumerate(resid):
            c0, co = linear_split(r, tears, lcache, what="loop equation")
            b[i] = -c0
            for j, tj in enumerate(tears):
                if tj in co:
                    A[i, j] = co[tj]
    except DerivationError as err:
        raise DerivationError(
            f"a nonlinear algebraic loop through {', '.join(elems)}; the causal equations "
            f"cannot be solved symbolically; break it with a storage element or linearise the law"
        ) from err
    # Cramer's rule, fraction-free: T = adj(A) b / det(A). The only denominator is det(A),
    # which vanishes exactly where the loop's equations stop determining its variables (a
    # singular configuration of the mechanism). An LU solve would divide by its pivots, which
    # can vanish at regular configurations (a coupler passing through horizontal).
    try:
        if n_t == 1:
            det = A[0, 0]
            sol = [b[0]]
        else:
            det = A.det(method="bareiss")
            sol = list(A.adjugate(method="bareiss") * b)
        if det == 0:
            raise ZeroDivisionError
        sol = [s_ / det for s_ in sol]
    except (ZeroDivisionError, ValueError, NonInvertibleMatrixError) as err:
        raise DerivationError(
            f"the algebraic loop through {', '.join(elems)} is structurally singular: its "
            f"equations do not determine {', '.join(str(t) for t in tears)}; the constraint is "
            f"redundant or the loop has no resistance"
        ) from err
    solmap = dict(zip(tears, sol))
    out = {}
    xcache = Memo()
    for v in members:
        out[v] = solmap[v] if v in solmap else memo_xreplace(local[v], solmap, xcache)
    indicator = None
    if det.free_symbols & moving:
        # det(A) scaled by the product of A's row lengths (Hadamard: |det| <= that), so
        # the indicator lies in [-1, 1] whatever the units; it crosses 0 exactly where the
        # loop loses rank (a singular configuration of the closed chain)
        rows = [sp.sqrt(sum(A[i, j] ** 2 for j in range(n_t))) for i in range(n_t)]
        indicator = (tuple(elems), det / sp.Mul(*rows))
    return out, indicator



def derive(graph, *, states=None, dependent=None, simplify: bool = False) -> DerivedSystem:
    """Freeze, assign causality and derive in one call (``graph`` is a BondGraph or FrozenGraph)."""
    fg = graph if isinstance(graph, FrozenGraph) else graph.freeze()
    c = assign_causality(fg, states=states, dependent=dependent)
    with quick_float_zero():
        return derive_equations(fg, c, simplify=simplify)
