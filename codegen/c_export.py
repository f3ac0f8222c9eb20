"""Export a derived system as standalone C99 source and header.

The exported functions evaluate, for ``M(x, p) xdot = F(x, u, p, t)``,
``y = g(x, xdot, u, p, t)`` and event functions ``g_k(x, xdot, u, p, t)``::

    int  <name>_rhs(double t, const double *x, const double *u, const double *p, double *xdot);
    int  <name>_outputs(double t, const double *x, const double *u, const double *p, double *y);
    int  <name>_events(double t, const double *x, const double *u, const double *p, double *g);
    void <name>_rhs_c(double t, const double *x, const double *p, double *xdot);   /* u = 0 */
    int  <name>_jacobian(double t, const double *x, const double *u, const double *p,
                         double *J);   /* [dxdot/dx | dxdot/du], n x (n + n_u) row major */

with the same scalar code and factorisation as the numba kernels (unrolled for
small dynamic blocks, loops over a local array above that), so they agree to the
last bit. ``<name>_rhs`` returns 0, or ``1 + i``
when the pivot of state ``i`` is singular. The header lists the state,
input, parameter and output order in its comment, as enums and as name arrays.
The source needs only ``<math.h>``: ``cc -O2 -shared -fPIC -o lib.so name.c -lm``.

With ``with_integrator=True`` the export adds bondleg's C Dormand-Prince 5(4)
with events (``bl_dopri5.c``, a port of the numba integrator) and a command-line
simulator (``bl_sim.c``, ``<name>_main.c``) that writes the CSV of
``bondleg simulate``; the model source then also defines the descriptor
``const bl_model <name>_model`` (``bl_model.h``).

User text (the system's and the variables' names, units) reaches the C text
only as sanitised identifiers (:func:`c_identifier`), escaped string literals
(:func:`c_string`) or escaped comment text (:func:`c_comment`); every printed
expression is checked to hold only generated names (:func:`codegen._printers.c_expr`).
"""

from __future__ import annotations

import tempfile
from importlib import resources
from pathlib import Path

import sympy as sp

from bondgraph.files import atomic_write

from . import _cbuild
from ._printers import c_comment, c_expr, c_identifier, c_kernel_body, c_string, dyn_rows_table
from ._spec import dependency_order
from .errors import CodegenError
from .generate import GENERATOR_VERSION, normalize_events, plan_all

__all__ = ["export_c", "c_identifier", "c_string", "c_comment", "model_c_sources",
           "csrc_files", "SIM_SOURCES"]

#: The C files of the solver and the simulator's command line (codegen/csrc).
SIM_SOURCES = ("bl_model.h", "bl_dopri5.h", "bl_dopri5.c", "bl_sim.h", "bl_sim.c")

def check_c_names(kind: str, names) -> list:
    """C identifiers of ``names``; raises if two names give the same identifier."""
    ids, seen = [], {}
    for n in names:
        c = c_identifier(n)
        if c in seen:
            raise CodegenError(
                f"the {kind} names `{seen[c]}` and `{n}` both become the C identifier `{c}`; "
                f"rename one of them")
        seen[c] = n
        ids.append(c)
    return ids


def csrc_files(names) -> dict:
    """``{name: text}`` of the static C files in ``codegen/csrc``."""
    base = resources.files("codegen") / "csrc"
    return {n: (base / n).read_text(encoding="utf-8") for n in names}


def _names_array(cname, items):
    body = ", ".join(c_string(s) for s in items) if items else ""
    entries = (body + ", " if body else "") + "0"
    return f"const char *const {cname}[] = {{{entries}}};"


def _doubles(values):
    return ", ".join(repr(float(v)) if v is not None else "NAN" for v in values) or "0.0"


def _ints(values):
    return ", ".join(str(int(v)) for v in values) or "0"


def derived_default_order(system) -> list:
    """Derived-default parameter names in evaluation order (dependencies first).

    Raises
    ------
    CodegenError
        On a name that is not a parameter, or a cycle.
    """
    exprs = dict(system.param_default_exprs or {})
    index = system.param_index
    for nm in exprs:
        if nm not in index:
            raise CodegenError(
                f"`param_default_exprs` names `{nm}`, which is not a parameter of "
                f"{system.name!r}; parameters: {', '.join(system.param_names)}")
    return dependency_order({nm: [s.name for s in sorted(sp.sympify(e, strict=True).free_symbols,
                                                         key=str)]
                             for nm, e in exprs.items()})


def _derived_defaults_c(system, R, prefix):
    """C function recomputing the derived defaults not given, in dependency order."""
    index = system.param_index
    exprs = system.param_default_exprs or {}
    lines = [f"static void {prefix}_derived_defaults(double *p, const int *given)", "{",
             "    (void)p; (void)given;"]
    for nm in derived_default_order(system):
        e = sp.sympify(exprs[nm], strict=True)
        bad = sorted(s.name for s in e.free_symbols if s.name not in index)
        if bad:
            raise CodegenError(
                f"derived default of `{nm}` uses {', '.join(bad)}, which are not parameters")
        e = e.xreplace({s: R.ps[index[s.name]] for s in e.free_symbols})
        i = index[nm]
        deps = sorted(int(s.name[3:]) for s in e.free_symbols)
        unpack = " ".join(f"const double ps_{d} = p[{d}];" for d in deps)
        lines.append(f"    if (!given[{i}]) {{ {unpack} p[{i}] = {c_expr(e)}; }}"
                     f"  /* {c_comment(nm)} */")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _base_params(system):
    """Names of parameters that some derived default is computed from."""
    out = set()
    for e in (system.param_default_exprs or {}).values():
        out.update(s.name for s in sp.sympify(e, strict=True).free_symbols)
    return out


def model_c_sources(system, events=None, name: str | None = None, *,
                    descriptor: bool = False, x0=None, named_outputs: int = 0,
                    jacobian: bool = False) -> dict:
    """The header and source text of ``system``'s kernels (no file is written).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    events : dict or list of EventSpec, optional
        As :func:`codegen.compile_model`.
    name : str, optional
        Prefix of the C symbols (default: the system's name), made an identifier.
    descriptor : bool
        Also define ``const bl_model <prefix>_model`` (needs ``bl_model.h``).
    x0 : array_like or dict, optional
        The default initial state the descriptor carries (zeros by default).
    named_outputs : int
        How many leading outputs are the model's named ones (written by default).
    jacobian : bool
        Also define ``<prefix>_jacobian``: ``[dxdot/dx | dxdot/du]`` (``n x (n + n_u)``,
        row major), the exact Jacobian (:func:`codegen.derivatives.state_input_jacobian_c`).

    Returns
    -------
    dict
        ``prefix``, ``header``, ``source`` (text), ``events`` (normalised),
        ``plan`` (from :func:`codegen.generate.plan_all`), and with `jacobian`
        ``jacobian_nonzero`` (the Jacobian's structural non-zeros, ``(row, column)``).
    """
    prefix = c_identifier(name or system.name)
    up = prefix.upper()
    evs = normalize_events(system, events)
    outs = list(system.outputs)
    for kind, items in (("state", system.state_names), ("input", system.input_names),
                        ("parameter", system.param_names), ("output", outs),
                        ("event", [e.name for e in evs])):
        check_c_names(kind, items)
    plan = plan_all(system, evs)
    R = plan["renamed"]
    n, nu, np_ = system.n_states, system.n_inputs, system.n_params
    ny, ne = len(outs), len(evs)
    sname = c_comment(system.name)

    def listing(items):
        return "\n".join(f" *   {i:3d}  {c_comment(s)}" for i, s in enumerate(items)) or " *   (none)"

    defaults = [system.param_defaults.get(p) for p in system.param_names]
    units = getattr(system, "param_units", None) or {}
    ev_list = [f"{e.name} (terminal={int(e.terminal)}, direction={e.direction:+d})" for e in evs]
    fact = ('LDL^T' if plan['symmetric'] else 'LU') if plan['dyn'] else 'none'
    how = "a looped" if plan["numeric"] else "an unrolled"
    head = f"""/* Generated by bondleg codegen {GENERATOR_VERSION} for {sname}. Do not edit.
 *
 *   M(x, p) xdot = F(x, u, p, t)       xdot by {how} {fact} solve
 *   y = g(x, xdot, u, p, t)
 *
 * Functions return 0, or 1 + i when the mass-matrix pivot of state i is
 * below 1e-12 times the largest diagonal entry (singular M).
 *
 * states x:
{listing(system.state_names)}
 * inputs u:
{listing(system.input_names)}
 * params p:
{listing(system.param_names)}
 * outputs y:
{listing(outs)}
 * events g:
{listing(ev_list)}
 */
#ifndef {up}_H
#define {up}_H
{'''
#include "bl_model.h"
''' if descriptor else ''}
#ifdef __cplusplus
extern "C" {{
#endif

enum {{ {up}_N_STATES = {n}, {up}_N_INPUTS = {nu}, {up}_N_PARAMS = {np_}, {up}_N_OUTPUTS = {ny}, {up}_N_EVENTS = {ne} }};
"""
    jac_text, jac_nz, jac_decl = "", None, ""
    if jacobian:
        from .derivatives import state_input_jacobian_c

        jac_text, jac_nz = state_input_jacobian_c(system, evs, prefix, plan)
        jac_decl = (f"/* the exact Jacobian [dxdot/dx | dxdot/du]: {n} x {n + nu}, row major, "
                    f"out[i*{n + nu} + j]; 0 or 1 + the state of a singular pivot */\n"
                    f"int {prefix}_jacobian(double t, const double *x, const double *u, "
                    "const double *p, double *out);\n")
    enums = []
    for tag, kind, items in (("X", "state", system.state_names), ("U", "input", system.input_names),
                             ("P", "parameter", system.param_names), ("Y", "output", outs),
                             ("E", "event", [e.name for e in evs])):
        if items:
            ids = check_c_names(kind, items)
            body = ", ".join(f"{up}_{tag}_{c} = {i}" for i, c in enumerate(ids))
            enums.append(f"enum {{ {body} }};")
    decl = f"""
/* names in order, each array ends with a null pointer */
extern const char *const {prefix}_state_names[];
extern const char *const {prefix}_input_names[];
extern const char *const {prefix}_param_names[];
extern const char *const {prefix}_output_names[];
extern const char *const {prefix}_event_names[];
extern const char *const {prefix}_param_units[];   /* "" where unknown */
/* default parameter values (NaN where the system gives none) */
extern const double {prefix}_param_defaults[];
/* compile-time event settings: terminal (0/1), direction (-1 falling, +1 rising, 0 both) */
extern const int {prefix}_event_terminal[];
extern const int {prefix}_event_direction[];

int {prefix}_rhs(double t, const double *x, const double *u, const double *p, double *xdot);
int {prefix}_outputs(double t, const double *x, const double *u, const double *p, double *y);
int {prefix}_events(double t, const double *x, const double *u, const double *p, double *g);
void {prefix}_rhs_c(double t, const double *x, const double *p, double *xdot);
{jac_decl}{f'''
/* the model for bondleg's C solver, FMU and simulator (bl_model.h) */
extern const bl_model {prefix}_model;
''' if descriptor else ''}
#ifdef __cplusplus
}}
#endif

#endif /* {up}_H */
"""
    header = head + "\n".join(enums) + "\n" + decl
    uses_t = "tt" in plan["rhs"].reads
    base = _base_params(system)
    derived = set(system.param_default_exprs or {})
    tail = ""
    if descriptor:
        if x0 is None:
            xd = [0.0] * n
        elif isinstance(x0, dict):
            xd = [float(x0.get(s_, 0.0)) for s_ in system.state_names]
        else:
            xd = [float(v) for v in x0]
        if len(xd) != n:
            raise CodegenError(f"`x0` has {len(xd)} entries; the system has {n} states")
        if not 0 <= named_outputs <= ny:
            raise CodegenError(f"`named_outputs` = {named_outputs} is not in 0..{ny}")
        tail = f"""
{_derived_defaults_c(system, R, prefix)}
static const double {prefix}_state_defaults[] = {{{_doubles(xd)}}};
static const int {prefix}_param_is_base[] = {{{_ints(p in base for p in system.param_names)}}};
static const int {prefix}_param_is_derived[] = {{{_ints(p in derived for p in system.param_names)}}};

const bl_model {prefix}_model = {{
    {c_string(system.name)},
    {n}, {nu}, {np_}, {ny}, {ne},
    {int((not uses_t) and nu == 0)},
    {prefix}_rhs, {prefix}_outputs, {prefix}_events,
    {prefix}_derived_defaults,
    {prefix}_state_names, {prefix}_input_names, {prefix}_param_names, {prefix}_output_names,
    {prefix}_event_names, {prefix}_param_units,
    {prefix}_param_defaults, {prefix}_param_is_base, {prefix}_param_is_derived,
    {prefix}_event_terminal, {prefix}_event_direction,
    {prefix}_state_defaults, {int(named_outputs)},
    {f"{prefix}_jacobian" if jacobian else "0"},
}};
"""
    src = f"""/* Generated by bondleg codegen {GENERATOR_VERSION} for {sname}. Do not edit.
 * See {prefix}.h for the state, input, parameter and output order. */
#include <math.h>
#include "{prefix}.h"

{dyn_rows_table(plan, plan["dyn"], "c")}{_names_array(f"{prefix}_state_names", system.state_names)}
{_names_array(f"{prefix}_input_names", system.input_names)}
{_names_array(f"{prefix}_param_names", system.param_names)}
{_names_array(f"{prefix}_output_names", outs)}
{_names_array(f"{prefix}_event_names", [e.name for e in evs])}
{_names_array(f"{prefix}_param_units", [units.get(p, "") for p in system.param_names])}
const double {prefix}_param_defaults[] = {{{_doubles(defaults)}}};
const int {prefix}_event_terminal[] = {{{_ints(e.terminal for e in evs)}}};
const int {prefix}_event_direction[] = {{{_ints(e.direction for e in evs)}}};

/* xdot = M^-1 F */
int {prefix}_rhs(double t, const double *x, const double *u, const double *p, double *out)
{{
    (void)t; (void)x; (void)u; (void)p;
{c_kernel_body(plan['rhs'], plan['names'], n, nu, np_)}}}

/* y = g(x, xdot, u, p, t) */
int {prefix}_outputs(double t, const double *x, const double *u, const double *p, double *out)
{{
    (void)t; (void)x; (void)u; (void)p; (void)out;
{c_kernel_body(plan['outputs'], plan['names'], n, nu, np_)}}}

/* g_k(x, xdot, u, p, t), in the order of {prefix}_event_names */
int {prefix}_events(double t, const double *x, const double *u, const double *p, double *out)
{{
    (void)t; (void)x; (void)u; (void)p; (void)out;
{c_kernel_body(plan['events'], plan['names'], n, nu, np_)}}}

/* the C ABI of bondleg: inputs held at zero, NaN in xdot when M is singular */
void {prefix}_rhs_c(double t, const double *x, const double *p, double *xdot)
{{
    double u[{max(nu, 1)}] = {{0.0}};
    if ({prefix}_rhs(t, x, u, p, xdot) != 0) {{
        for (int i = 0; i < {n}; ++i) xdot[i] = NAN;
    }}
}}
{jac_text}{tail}"""
    out = {"prefix": prefix, "header": header, "source": src, "events": evs, "plan": plan}
    if jacobian:
        out["jacobian_nonzero"] = jac_nz
    return out


def _prepare_outdir(outdir) -> Path:
    """Create ``outdir`` (if needed) and check it is a writable directory, writing nothing."""
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise CodegenError(f"the output directory `{outdir}` is a file; give a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CodegenError(f"cannot create the output directory `{outdir}`: {err}") from err
    return out


def check_outdir(outdir) -> None:
    """Raise unless ``outdir`` is, or can be created as, a writable directory.

    Nothing is left behind: the check opens (and at once removes) a temporary file in
    ``outdir``, or in its nearest existing parent when ``outdir`` does not exist yet.
    """
    p = Path(outdir)
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if p.exists() and not p.is_dir():
        raise CodegenError(f"`{outdir}`: `{p}` is a file, not a directory; give a directory")
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as err:
        raise CodegenError(f"the output directory `{outdir}` is not writable (`{p}`: "
                           f"{err.strerror or err}); choose another --out") from None


def export_c(system, outdir, name: str | None = None, *, events=None,
             with_integrator: bool = False, build: bool = False, cc: str | None = None,
             x0=None, named_outputs: int = 0, tolerances=None, jacobian: bool = True) -> dict:
    """Write ``<name>.h`` and ``<name>.c`` for ``system`` into ``outdir``.

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    outdir : str or path-like
        Created if missing.
    name : str, optional
        Prefix of the C symbols and the file names (default: the system's name).
    events : dict or list of EventSpec, optional
        Event functions, as :func:`codegen.compile_model` takes them.
    with_integrator : bool
        Also write the C solver and the simulator (``bl_*.c``, ``<name>_main.c``) and a
        ``Makefile``; see :mod:`codegen.csrc` ``bl_sim.c`` for the simulator's options.
    tolerances : (float, float), optional
        The simulator's default ``(rtol, atol)``: give the model's, so that it writes the
        same CSV as ``bondleg simulate`` without flags (default 1e-6 and 1e-9).
    build : bool
        With ``with_integrator``, compile the simulator ``<name>_sim`` with the system C
        compiler (``cc`` or ``$CC``).
    x0 : array_like or dict, optional
        The simulator's default initial state (zeros by default).
    named_outputs : int
        The simulator writes this many leading outputs by default (all with ``--outputs``).
    jacobian : bool
        Also write ``<name>_jacobian`` (see :func:`model_c_sources`; default True).

    Returns
    -------
    dict
        ``{"header": Path, "source": Path, "prefix": str}``, plus ``"files"`` (every
        file written) and, when built, ``"executable"``.

    Raises
    ------
    CodegenError
        If the system cannot be compiled, the directory is not writable, or (``build``)
        no C compiler is found; all before any file is written.
    """
    compiler = _cbuild.find_compiler(cc) if (build and with_integrator) else None
    check_outdir(outdir)
    gen = model_c_sources(system, events, name, descriptor=with_integrator, x0=x0,
                          named_outputs=named_outputs, jacobian=jacobian)
    prefix = gen["prefix"]
    texts = {f"{prefix}.h": gen["header"], f"{prefix}.c": gen["source"]}
    if with_integrator:
        texts.update(csrc_files(SIM_SOURCES))
        texts[f"{prefix}_main.c"] = (
            f"/* Generated by bondleg codegen {GENERATOR_VERSION}: the simulator of "
            f"{c_comment(system.name)}. Options: see bl_sim.c. */\n"
            f'#include "{prefix}.h"\n#include "bl_sim.h"\n\n'
            + ("" if tolerances is None else
               "\n/* the model's default tolerances (those of `bondleg simulate`) */\n")
            + (f"int main(int argc, char **argv) {{ return bl_sim_main(&{prefix}_model, argc, argv); }}\n"
               if tolerances is None else
               f"int main(int argc, char **argv) {{ return bl_sim_main_tol(&{prefix}_model, "
               f"{float(tolerances[0])!r}, {float(tolerances[1])!r}, argc, argv); }}\n"))
        srcs = f"{prefix}.c bl_dopri5.c bl_sim.c {prefix}_main.c"
        texts["Makefile"] = (
            f"# Generated by bondleg codegen {GENERATOR_VERSION}. `make` builds the simulator.\n"
            f"CC ?= cc\nCFLAGS ?= -O2 -std=c99\n\n{prefix}_sim: {srcs} {prefix}.h bl_model.h "
            f"bl_dopri5.h bl_sim.h\n\t$(CC) $(CFLAGS) -o $@ {srcs} -lm\n")
    out = _prepare_outdir(outdir)
    written = []
    for fname, text in texts.items():
        p = out / fname
        try:
            atomic_write(p, text)
        except OSError as err:
            raise CodegenError(f"cannot write `{p}`: {err}") from err
        written.append(p)
    result = {"header": out / f"{prefix}.h", "source": out / f"{prefix}.c", "prefix": prefix,
              "files": written}
    if with_integrator and build:
        exe = out / f"{prefix}_sim"
        _cbuild.compile_executable(compiler, [out / s for s in srcs.split()], exe, include=[out])
        result["executable"] = exe
    return result
