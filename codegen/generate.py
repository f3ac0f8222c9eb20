"""Generation of a model's numba module as Python source text.

For a derived system ``M(x, p) xdot = F(x, u, p, t)``, ``y = g(x, xdot, u, p, t)``
and event functions ``e_k(x, xdot, u, p, t)``, the generated module holds::

    rhs(t, x, u, p, xdot) -> int        xdot = M^-1 F by an unrolled factorisation
    outputs(t, x, u, p, y) -> int       y = g(...), computing xdot first when g needs it
    events(t, x, u, p, g) -> int        g_k = e_k(...)
    rhs_c, outputs_c, events_c          the same bodies on C pointers (compiled on demand
                                        by codegen._jit.kernel_cfunc; their addresses are
                                        what the integrators call)
    rhs_void_c                          void rhs(t, x, p, xdot) with u = 0 (C callback)
    SPEC                                names, defaults, event settings (JSON-able dict)

Kernels return 0, or ``1 + i`` when the pivot of the row of state ``i`` is
singular. The parameter vector ``p`` is an argument: no value is compiled in.
The integrators are not part of the module: they are compiled once for every
model (:mod:`codegen.integrators`).
"""

from __future__ import annotations

import hashlib
import json
import pprint

import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.expressions import as_expr, check_identifier, parse_expression
from bondgraph.symbolic import quick_float_zero, symbols_in

from . import _lazyjit
from . import _symbolic as sym
from ._printers import c_comment, c_kernel_body, dyn_rows_table, py_kernel, py_kernel_body
from ._spec import EventSpec
from ._versions import GENERATOR_VERSION, versions
from .errors import CodegenError
from .params import default_code

__all__ = ["GENERATOR_VERSION", "EventSpec", "normalize_events", "model_key", "generate_module",
           "plan_all"]


def _versions():
    return versions()


def normalize_events(system, events):
    """Events as a list of :class:`EventSpec` with sympy expressions in the system's symbols.

    Output names in an event expression are replaced by their output expressions.

    Raises
    ------
    CodegenError
        On an unparsable expression, an unknown name, a bad direction or a
        duplicate event name.
    """
    result = _normalize_user_events(system, events)
    # every closed chain's singularity indicator, a terminal event in both directions: a run
    # stops where the loop loses rank instead of stepping through it (or across it, onto
    # another assembly branch) without a word
    taken = {e.name for e in result}
    for name, expr, _doc in getattr(system, "singularities", ()):
        if name not in taken:
            result.append(EventSpec(name, as_expr(expr, f"singularity {name}"), True, 0))
    return result


def singularity_docs(system) -> dict:
    """``{event name: what lost rank}`` of a system's singularity events."""
    return {name: doc for name, _expr, doc in getattr(system, "singularities", ())}


def _normalize_user_events(system, events):
    if not events:
        return []
    if isinstance(events, dict):
        items = []
        for name, spec in events.items():
            if isinstance(spec, EventSpec):
                items.append(EventSpec(name, spec.expr, spec.terminal, spec.direction))
            elif isinstance(spec, dict):
                items.append(EventSpec(name, **spec))
            else:
                items.append(EventSpec(name, spec))
    else:
        items = list(events)
    ns = {s.name: s for s in (*system.states, *system.inputs, *system.params, *system.rates)}
    ns[system.t.name] = system.t
    out_syms = {name: sp.Symbol(name) for name in system.outputs}
    local = dict(out_syms)
    local.update(ns)
    result, seen = [], set()
    for ev in items:
        if not isinstance(ev, EventSpec):
            raise CodegenError(
                f"`events` entries must be EventSpec or name -> expression pairs; got {ev!r}")
        try:
            check_identifier(ev.name, "event", reserved=())
        except ModelError as err:
            raise CodegenError(str(err)) from None
        if ev.name in seen:
            raise CodegenError(f"event `{ev.name}` is given twice; give each event one name")
        seen.add(ev.name)
        if ev.direction not in (-1, 0, 1):
            raise CodegenError(
                f"event `{ev.name}`: `direction` is {ev.direction!r}; use -1, 0 or +1")
        try:
            if isinstance(ev.expr, str):
                e = parse_expression(ev.expr, local, what=f"event `{ev.name}`")
            else:
                e = as_expr(ev.expr, f"event `{ev.name}`")
        except ModelError as err:
            raise CodegenError(str(err)) from None
        e = e.xreplace({out_syms[k]: sp.sympify(system.outputs[k], strict=True) for k in out_syms})
        # output names arrive as plain symbols from strings; substitute those by name too
        by_name = {s: sp.sympify(system.outputs[s.name], strict=True) for s in e.free_symbols
                   if s.name in system.outputs and s.name not in ns}
        if by_name:
            e = e.xreplace(by_name)
        unknown = sorted(s.name for s in e.free_symbols if s.name not in ns)
        if unknown:
            raise CodegenError(
                f"event `{ev.name}` uses {', '.join(f'`{u}`' for u in unknown)}, which is not "
                f"a state, input, parameter, output, rate or `{system.t.name}`")
        # identify symbols by name (a string parses to assumption-free symbols)
        e = e.xreplace({s: ns[s.name] for s in e.free_symbols if s.name in ns})
        result.append(EventSpec(ev.name, e, bool(ev.terminal), int(ev.direction)))
    return result


def model_key(system, events) -> str:
    """Cache key of the generated module.

    It covers everything the module's text depends on: the system's content
    (states, parameters, inputs, outputs, M, F), the parameter defaults and
    derived-default expressions, the events with their ``terminal`` and
    ``direction`` settings, and the generator and library versions.
    """
    h = hashlib.sha256()
    payload = {
        "system": system.content_hash(),
        # the defaults are compiled into SPEC, so they are part of the module's content
        "defaults": sorted((k, repr(float(v))) for k, v in system.param_defaults.items()),
        "default_exprs": sorted((k, sp.srepr(sp.sympify(v, strict=True)))
                                for k, v in (system.param_default_exprs or {}).items()),
        "events": [(e.name, sp.srepr(e.expr), bool(e.terminal), int(e.direction))
                   for e in events],
        "singularities": sorted(singularity_docs(system).items()),
        "unroll_max": sym.UNROLL_MAX,  # which solve is written
        "versions": _versions(),
    }
    h.update(json.dumps(payload, sort_keys=True).encode())
    return h.hexdigest()


def _doc(system, what):
    states = ", ".join(f"{i}: {n}" for i, n in enumerate(system.state_names))
    params = ", ".join(f"{i}: {n}" for i, n in enumerate(system.param_names)) or "(none)"
    inputs = ", ".join(f"{i}: {n}" for i, n in enumerate(system.input_names)) or "(none)"
    return (f"{what} of {system.name!r}.\n\n"
            f"Returns 0, or 1 + i if the mass-matrix pivot of state i is singular.\n\n"
            f"x (states): {states}\n"
            f"u (inputs): {inputs}\n"
            f"p (params): {params}")


def plan_all(system, events, *, unroll_max: int | None = None):
    """Analyse ``system`` and plan its rhs, outputs and events kernels (one plan for
    the numba module, the in-process C kernels and the exported C).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    events : list of EventSpec
    unroll_max : int, optional
        Largest dynamic block solved by unrolled code (default
        :data:`codegen._symbolic.UNROLL_MAX`); larger ones are solved by loops.

    Returns
    -------
    dict
        ``renamed``, ``kin``, ``dyn``, ``symmetric``, ``numeric``, ``names`` and the
        :class:`~codegen._symbolic.KernelPlan` of ``rhs``, ``outputs``, ``events``.
    """
    with quick_float_zero():
        return _plan_all(system, events, unroll_max)


def _plan_all(system, events, unroll_max):
    R = sym.rename(system)
    kin, dyn = sym.kinematic_and_dynamic(R.M)
    A = R.M.extract(list(dyn), list(dyn)) if dyn else sp.zeros(0, 0)
    symmetric = sym.is_symmetric(A) if dyn else True
    evs = [sp.sympify(e.expr, strict=True).xreplace(R.subs) for e in events]
    plan = sym.plan_kernels(R, evs, kin=kin, dyn=dyn, symmetric=symmetric,
                            unroll_max=sym.UNROLL_MAX if unroll_max is None else unroll_max)
    plan.update(renamed=R, kin=kin, dyn=dyn, symmetric=symmetric)
    return plan


def _unused_params(system, events) -> list:
    """Parameters that no equation, output, event or used default expression reads."""
    used = {s.name for s in symbols_in(
        (*system.M, *system.F, *system.outputs.values(), *(ev.expr for ev in events)))}
    exprs = dict(system.param_default_exprs or {})
    changed = True
    while changed:  # a parameter read by the default of a used one is used
        changed = False
        for name, e in exprs.items():
            if name in used:
                for s in sp.sympify(e, strict=True).free_symbols:
                    if s.name not in used:
                        used.add(s.name)
                        changed = True
    return [p for p in system.param_names if p not in used]


def _default_exprs(system, R):
    """Derived parameter defaults as Python expressions in ``ps_i`` names (:mod:`codegen.params`)."""
    exprs = system.param_default_exprs or {}
    for name in exprs:
        if name not in system.param_index:
            raise CodegenError(
                f"`param_default_exprs` names `{name}`, which is not a parameter of "
                f"{system.name!r}; parameters: {', '.join(system.param_names)}")
    return default_code(system.param_names, exprs)


_C_RHS_VOID = '''

def rhs_void_c(t, x_ptr, p_ptr, xd_ptr):
    """void rhs(t, x, p, xdot) with u = 0 (NaN in xdot on a singular M), for C callers."""
    xd = carray(xd_ptr, (N_STATES,))
    st = rhs(t, carray(x_ptr, (N_STATES,)), ZERO_U, carray(p_ptr, (_NP,)), xd)
    if st != 0:
        for i in range(N_STATES):
            xd[i] = np.nan
'''


def kernel_c_sources(plan, name: str, n: int, nu: int, np_: int) -> dict:
    """C99 texts of the kernels of a plan: ``{"rhs": bl_rhs and bl_events, "outputs":
    bl_outputs}`` (two libraries: a run without outputs never builds the outputs kernel,
    often the largest, with every bond's effort and flow).

    The signature of each function is :data:`codegen._jit.C_KERNEL_SIG`,
    ``int f(double t, const double *x, const double *u, const double *p, double *out)``,
    the one the integrators call. Needs only ``<math.h>``; the model's name reaches the
    text only as an escaped comment.
    """
    names = plan["names"]
    head = (f"/* bondleg {GENERATOR_VERSION}: kernels of {c_comment(name)} (generated, do not "
            "edit) */\n#include <math.h>\n\n" + dyn_rows_table(plan, plan["dyn"], "c") + "\n")

    def func(kind):
        return (f"int bl_{kind}(double t, const double *x, const double *u, const double *p, "
                f"double *out)\n{{\n    (void)t; (void)x; (void)u; (void)p; (void)out;\n"
                f"{c_kernel_body(plan[kind], names, n, nu, np_)}}}\n")

    return {"rhs": head + func("rhs") + "\n" + func("events"), "outputs": head + func("outputs")}


def generate_module(system, events, key: str) -> str:
    """Source text of the numba module of ``system`` (see module docstring).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    events : list of EventSpec
        From :func:`normalize_events`.
    key : str
        From :func:`model_key`; recorded in the module.
    """
    plan = plan_all(system, events)
    R = plan["renamed"]
    n, nu, np_ = system.n_states, system.n_inputs, system.n_params
    uses_t = "tt" in plan["rhs"].reads
    spec = {
        "name": system.name,
        "key": key,
        "generator": GENERATOR_VERSION,
        "state_names": list(system.state_names),
        "param_names": list(system.param_names),
        "input_names": list(system.input_names),
        "output_names": list(system.outputs),
        "event_names": [e.name for e in events],
        "singularity_events": singularity_docs(system),
        "event_terminal": [bool(e.terminal) for e in events],
        "event_direction": [int(e.direction) for e in events],
        "param_defaults": [
            (float(system.param_defaults[p]) if p in system.param_defaults else None)
            for p in system.param_names],
        "param_default_exprs": _default_exprs(system, R),
        "kinematic_rows": list(plan["kin"]),
        "dynamic_rows": list(plan["dyn"]),
        "factorisation": ("LDLT" if plan["symmetric"] else "LU") if plan["dyn"] else "none",
        "solve": ("loops" if plan["numeric"] else "unrolled") if plan["dyn"] else "none",
        "unused_params": _unused_params(system, events),
        "autonomous": (not uses_t) and nu == 0,
    }
    # user text (names) reaches the module only through repr(): a valid literal whatever it holds
    doc = (f"Generated by bondleg codegen {GENERATOR_VERSION} for {system.name!r}. Do not edit.\n\n"
           "    M(x, p) xdot = F(x, u, p, t),   y = g(x, xdot, u, p, t)\n\n"
           f"states: {', '.join(system.state_names)}\n"
           f"params: {', '.join(system.param_names) or '(none)'}\n"
           f"inputs: {', '.join(system.input_names) or '(none)'}\n"
           f"factorisation of the dynamic block: {spec['factorisation']} ({spec['solve']})\n")
    rhs_doc = _doc(system, "xdot = M^-1 F")
    out_doc = (_doc(system, "Outputs y = g(x, xdot, u, p, t)") + "\ny: "
               + ", ".join(f"{i}: {k}" for i, k in enumerate(system.outputs)))
    ev_doc = (_doc(system, "Event functions") + "\ng: "
              + ", ".join(f"{i}: {e.name}" for i, e in enumerate(events)))
    names = plan["names"]
    body = {k: py_kernel_body(plan[k], names, n, nu, np_) for k in ("rhs", "outputs", "events")}
    c_sources = kernel_c_sources(plan, system.name, n, nu, np_)
    parts = [
        repr(doc),
        "import math",
        "",
        "import numpy as np",
        "",
        "from codegen._lazyjit import carray, leaf_kernel, stack_array",
        "",
        f"SPEC = {pprint.pformat(spec, width=100, sort_dicts=False)}",
        f"N_STATES = {n}",
        f"N_INPUTS = {nu}",
        f"N_PARAMS = {np_}",
        f"N_OUTPUTS = {len(system.outputs)}",
        f"N_EVENTS = {len(events)}",
        f"AUTONOMOUS = {bool(spec['autonomous'])}",
        "ZERO_U = np.zeros(max(N_INPUTS, 1))",
        "_NU = max(N_INPUTS, 1)",
        "_NP = max(N_PARAMS, 1)",
        "_NY = max(N_OUTPUTS, 1)",
        "_NE = max(N_EVENTS, 1)",
        dyn_rows_table(plan, plan["dyn"], "py"),
        "# the same kernels in C (bl_rhs and bl_events; bl_outputs), built by the system C",
        "# compiler into the kernel cache when one is found (codegen._ckernels)",
        f"C_SOURCES = {c_sources!r}",
        "",
        "",
    ]
    numba = [
        py_kernel("rhs", n, nu, np_, rhs_doc, body["rhs"]),
        "",
        py_kernel("outputs", n, nu, np_, out_doc, body["outputs"]),
        "",
        py_kernel("events", n, nu, np_, ev_doc, body["events"]),
        "",
        "# the same kernels on C pointers: compiled on demand as numba cfuncs",
        "# (codegen._jit.kernel_cfunc) when no C compiler is found",
        py_kernel("rhs_c", n, nu, np_, rhs_doc, body["rhs"],
                  c_abi=("N_STATES", "_NU", "_NP", "N_STATES")),
        "",
        py_kernel("outputs_c", n, nu, np_, out_doc, body["outputs"],
                  c_abi=("N_STATES", "_NU", "_NP", "_NY")),
        "",
        py_kernel("events_c", n, nu, np_, ev_doc, body["events"],
                  c_abi=("N_STATES", "_NU", "_NP", "_NE")),
        _C_RHS_VOID,
    ]
    return "\n".join(parts) + _lazyjit.numba_section("\n".join(numba))
