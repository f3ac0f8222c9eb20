"""Generation of a hybrid phase's reset kernel (numba source), keyed by content.

For the transitions of a :class:`bondgraph.model.Hybrid`, the module holds::

    reset(k, t, x, u, p, out) -> int     reset k: the new state into out[0:n], the new
                                         parameters into out[n:n + n_p], work space after
    reset_c                              the same on C pointers (its address is what the
                                         integrators call, codegen._abi's K_RESET slot)
    SPEC                                 the resets' targets and sign checks (JSON-able)

Every expression is parsed by :func:`bondgraph.expressions.parse_expression`
in the model's state, parameter, input and output names and ``t``, then renamed
to the generated names (``xs_i``, ``ps_i``, ``us_i``, ``tt``) before printing,
so no text of the model reaches the source. A reset's expressions are
evaluated at the state just before the event, all before any is written. A
linear-solve reset (:class:`bondgraph.model.LinearReset`) fills ``A`` and
``b`` into the work space and solves them by LU with partial pivoting: a pivot
at most 1e-12 times the largest entry of ``A`` returns ``RESET_SINGULAR``, a
negative unknown that must not be returns ``RESET_SIGN + j``.
"""

from __future__ import annotations

import hashlib
import json
import pprint

from bondgraph.errors import ModelError

from . import _abi
from ._versions import GENERATOR_VERSION, versions
from .errors import CodegenError

# sympy, the parser and the printers are imported by the functions that generate code: a
# cached reset kernel loads (reset_key, reset_work) without them

__all__ = ["reset_key", "generate_reset_module", "reset_work"]


def _describe(hybrid) -> list:
    """The resets as plain data (strings and numbers), in transition order."""
    out = []
    for tr in hybrid.transitions:
        ls = tr.solve
        out.append({
            "reset": sorted((k, str(v)) for k, v in tr.reset.items()),
            "solve": None if ls is None else {
                "unknowns": list(ls.unknowns), "A": [[str(a) for a in row] for row in ls.A],
                "b": [str(v) for v in ls.b], "nonnegative": list(ls.nonnegative)},
        })
    return out


def has_resets(hybrid) -> bool:
    return any(tr.reset or tr.solve is not None for tr in hybrid.transitions)


def reset_key(model_key: str, hybrid) -> str:
    """Cache key of the reset module: the model's kernel key, the resets, the versions."""
    payload = {"model": model_key, "resets": _describe(hybrid), "generator": GENERATOR_VERSION,
               "abi": [_abi.RESET_OK, _abi.RESET_SINGULAR, _abi.RESET_SIGN],
               "versions": versions(), "kind": "reset"}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def reset_work(hybrid) -> int:
    """Work entries the reset kernel needs beyond n + n_p (the largest A and b)."""
    m = max((len(tr.solve.unknowns) for tr in hybrid.transitions if tr.solve is not None),
            default=0)
    return m * m + m


def _names(system):
    ns = {s.name: s for s in (*system.states, *system.inputs, *system.params)}
    ns[system.t.name] = system.t
    return ns


def _parse(text, system, ns, what):
    """An expression of the state, parameters, inputs, rate-free outputs and t before the event."""
    import sympy as sp

    from bondgraph.expressions import parse_expression

    rates = set(system.rates)
    local = dict(ns)
    for name in system.outputs:
        if name not in local:
            local[name] = sp.Symbol(name)
    e = parse_expression(text, local, what=what)
    subs = {}
    for s in e.free_symbols:
        if s.name in system.outputs and s.name not in ns:
            oe = sp.sympify(system.outputs[s.name], strict=True)
            if oe.free_symbols & rates:
                raise ModelError(f"{what}: output {s.name!r} needs the rates (accelerations), "
                                 "which a reset cannot use; write it in the states and "
                                 "parameters")
            subs[s] = oe
    if subs:
        e = e.xreplace(subs)
    return e.xreplace({s: ns[s.name] for s in e.free_symbols if s.name in ns})


def generate_reset_module(system, hybrid, key: str) -> str:
    """Source text of the reset module of `hybrid` on `system` (see the module docstring).

    Raises
    ------
    bondgraph.errors.ModelError
        On an expression that does not parse or names something unknown.
    """
    import sympy as sp

    from . import _symbolic as sym
    from ._printers import py_expr

    R = sym.rename(system)
    ns = _names(system)
    n, n_p = system.n_states, max(system.n_params, 1)
    state_index = {s.name: i for i, s in enumerate(system.states)}
    param_index = {s.name: i for i, s in enumerate(system.params)}
    allowed = set(R.subs.values())
    lines = []
    spec = []
    for k, tr in enumerate(hybrid.transitions):
        where = f"hybrid phase {hybrid.name!r}, transition {tr.label!r}"
        exprs, targets = [], []
        for name, text in tr.reset.items():
            exprs.append(_parse(text, system, ns, f"{where}, reset of `{name}`"))
            targets.append(("x", state_index[name]) if name in state_index
                           else ("p", param_index[name]))
        ls = tr.solve
        m = 0 if ls is None else len(ls.unknowns)
        if ls is not None:
            for i, row in enumerate(ls.A):
                for j, a in enumerate(row):
                    exprs.append(_parse(a, system, ns, f"{where}, A[{i}][{j}]"))
            for i, b in enumerate(ls.b):
                exprs.append(_parse(b, system, ns, f"{where}, b[{i}]"))
        renamed = [sp.sympify(e, strict=True).xreplace(R.subs) for e in exprs]
        for e in renamed:
            bad = sorted(s.name for s in e.free_symbols if s not in allowed)
            if bad:
                raise CodegenError(f"{where}: the reset uses {bad}, which are not states, "
                                   "inputs, parameters or t")
        shared, reduced = sp.cse(renamed, symbols=sp.numbered_symbols(f"cs_{k}_"))
        used = set()
        for _, v in shared:
            used |= {s.name for s in v.free_symbols}
        for e in reduced:
            used |= {s.name for s in e.free_symbols}
        body = [f"    {'if' if k == 0 else 'elif'} k == {k}:"]
        if "tt" in used:
            body.append("        tt = t")
        for i in range(n):
            if f"xs_{i}" in used:
                body.append(f"        xs_{i} = x[{i}]")
        for i in range(system.n_inputs):
            if f"us_{i}" in used:
                body.append(f"        us_{i} = u[{i}]")
        for i in range(system.n_params):
            if f"ps_{i}" in used:
                body.append(f"        ps_{i} = p[{i}]")
        for s_, v in shared:
            body.append(f"        {s_} = {py_expr(v)}")
        n_direct = len(targets)
        for j in range(n_direct):
            body.append(f"        v_{j} = {py_expr(reduced[j])}")
        if ls is not None:
            w0 = n + n_p
            wb = w0 + m * m
            for i in range(m):
                for j in range(m):
                    body.append(f"        out[{w0 + i * m + j}] = "
                                f"{py_expr(reduced[n_direct + i * m + j])}")
            for i in range(m):
                body.append(f"        out[{wb + i}] = {py_expr(reduced[n_direct + m * m + i])}")
            body.append(f"        if not solve(out, {w0}, {wb}, {m}):")
            body.append(f"            return {_abi.RESET_SINGULAR}")
            for c, z in enumerate(ls.nonnegative):
                i = list(ls.unknowns).index(z)
                body.append(f"        if out[{wb + i}] < 0.0:")
                body.append(f"            return {_abi.RESET_SIGN + c}")
        for j, (kind, i) in enumerate(targets):
            body.append(f"        out[{i if kind == 'x' else n + i}] = v_{j}")
        if ls is not None:
            for i, z in enumerate(ls.unknowns):
                if z in state_index:
                    body.append(f"        out[{state_index[z]}] = out[{n + n_p + m * m + i}]")
        body.append(f"        return {_abi.RESET_OK}")
        lines.extend(body)
        spec.append({"transition": tr.label, "checks": [f"`{z}` < 0" for z in
                                                        (ls.nonnegative if ls else ())]})
    n_out = n + n_p + reset_work(hybrid)
    doc = (f"Reset kernel of hybrid phase {hybrid.name!r} of {system.name!r}, generated by "
           f"bondleg codegen {GENERATOR_VERSION}. Do not edit.")
    parts = [
        repr(doc),
        "import math",
        "",
        "import numpy as np",
        "",
        "from codegen._jit import carray, leaf_kernel",
        "",
        f"SPEC = {pprint.pformat({'key': key, 'resets': spec}, width=100, sort_dicts=False)}",
        f"N_STATES = {n}",
        f"_NU = {max(system.n_inputs, 1)}",
        f"_NP = {n_p}",
        f"N_OUT = {n_out}",
        "",
        "",
        "@leaf_kernel",
        "def solve(a, w0, wb, m):",
        '    """A z = b in place (A at a[w0:], row-major m x m; b at a[wb:]); False if singular."""',
        "    big = 0.0",
        "    for i in range(m * m):",
        "        big = max(big, abs(a[w0 + i]))",
        "    tol = 1e-12 * big",
        "    for c in range(m):",
        "        piv = c",
        "        for r in range(c + 1, m):",
        "            if abs(a[w0 + r * m + c]) > abs(a[w0 + piv * m + c]):",
        "                piv = r",
        "        if not abs(a[w0 + piv * m + c]) > tol:",
        "            return False",
        "        if piv != c:",
        "            for j in range(m):",
        "                tmp = a[w0 + c * m + j]",
        "                a[w0 + c * m + j] = a[w0 + piv * m + j]",
        "                a[w0 + piv * m + j] = tmp",
        "            tmp = a[wb + c]",
        "            a[wb + c] = a[wb + piv]",
        "            a[wb + piv] = tmp",
        "        for r in range(c + 1, m):",
        "            f = a[w0 + r * m + c] / a[w0 + c * m + c]",
        "            for j in range(c, m):",
        "                a[w0 + r * m + j] -= f * a[w0 + c * m + j]",
        "            a[wb + r] -= f * a[wb + c]",
        "    for c in range(m - 1, -1, -1):",
        "        acc = a[wb + c]",
        "        for j in range(c + 1, m):",
        "            acc -= a[w0 + c * m + j] * a[wb + j]",
        "        a[wb + c] = acc / a[w0 + c * m + c]",
        "    return True",
        "",
        "",
        "@leaf_kernel",
        "def reset(k, t, x, u, p, out):",
        '    """Reset k at (t, x, u, p): the new x into out[:N_STATES], the new p after it."""',
        "    for i in range(N_STATES):",
        "        out[i] = x[i]",
        "    for i in range(_NP):",
        "        out[N_STATES + i] = p[i]",
        *lines,
        f"    return {_abi.RESET_OK}",
        "",
        "",
        "def reset_c(k, t, x_ptr, u_ptr, p_ptr, out_ptr):",
        "    return reset(k, t, carray(x_ptr, (N_STATES,)), carray(u_ptr, (_NU,)),",
        "                 carray(p_ptr, (_NP,)), carray(out_ptr, (N_OUT,)))",
        "",
    ]
    return "\n".join(parts)
