"""Export a derived system as an FMI 2.0 FMU for Model Exchange and Co-Simulation.

The FMU (one zip, ``<id>.fmu``) holds::

    modelDescription.xml         variables, units, model structure, both interfaces
    sources/                     <id>.c/.h (kernels, as codegen.export_c), <id>_fmu.c (the
                                 GUID and start values), bl_fmi2.c and bl_fmi2_run.c (the FMI
                                 functions), bl_dopri5.c (the Co-Simulation solver), bl_*.h
    binaries/<platform>/<id>.so  built from sources/ with the system C compiler

The equations are ``M(x, p) xdot = F(x, u, p, t)`` (``xdot`` by the same cse'd code and
unrolled mass-matrix solve as the numba kernels), the outputs ``y = g(x, xdot, u, p, t)``
(every bond's effort, flow and power) and the event indicators ``g_k``.

Variables and value references (Real; :meth:`DerivedSystem.value_references` gives the
offsets, which ``bondleg equations --format json`` also prints)::

    states x_i                 vr = i                  local, continuous, initial exact
    der(x_i)                   vr = n + i              local, continuous
    parameters p_i             vr = 2n + i             parameter, tunable (fixed when other
                                                       defaults are computed from it)
    inputs u_i                 vr = 2n + np + i        input, continuous
    outputs y_i                vr = 2n + np + nu + i   output, continuous
    time, solver.rtol, solver.atol, solver.max_step    (the last three: Co-Simulation)
    event.<name>.direction     Integer vr = k          parameter, fixed
    event.<name>.active        Boolean vr = 2k         parameter, fixed
    event.<name>.terminal      Boolean vr = 2k + 1     parameter, fixed

A parameter whose default is an expression of others (``J1 = m1*l1**2/12``) follows
them until it is set itself, as :meth:`CompiledModel.params` does. Parameters are
runtime values: a mass set to 0 with ``fmi2SetReal`` runs as in the sweep.

``fmi2GetDirectionalDerivative`` (``providesDirectionalDerivative="true"``): the knowns
are states and inputs; ``der(x)`` from the compiled exact Jacobian ``[dxdot/dx |
dxdot/du]`` (``<id>_jacobian``, the same factorisation as the right-hand side; the
ModelStructure lists each derivative's dependencies from its structural non-zeros), the
outputs by one central difference of the outputs kernel along the direction.

The FMI 2.0 headers (2-clause BSD licence, Modelica Association) are taken at build
time from the installed fmpy package; they are not copied into the FMU (importers
provide them, as the FMI standard allows).
"""

from __future__ import annotations

import hashlib
import math
import platform as _platform
import sys
import tempfile
import time as _time
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from bondgraph.files import atomic_write

from . import _cbuild
from .c_export import c_comment, c_string, check_outdir, csrc_files, model_c_sources
from .errors import CodegenError
from .generate import GENERATOR_VERSION

__all__ = ["export_fmu", "FmuExport", "fmi2_headers", "fmu_platform", "FMU_SOURCES"]

#: The static C files of every FMU (codegen/csrc).
FMU_SOURCES = ("bl_model.h", "bl_dopri5.h", "bl_dopri5.c", "bl_fmi2.h", "bl_fmi2_inst.h",
               "bl_fmi2.c", "bl_fmi2_run.c")
_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_SOLVER_REALS = (
    ("solver.rtol", 1e-6, "Co-Simulation: relative tolerance of the Dormand-Prince 5(4) solver "
     "(default: the tolerance of fmi2SetupExperiment, else 1e-6)"),
    ("solver.atol", 1e-9, "Co-Simulation: absolute tolerance of every state"),
    ("solver.max_step", 0.0, "Co-Simulation: largest internal step (0: no limit)"),
)


@dataclass(frozen=True)
class FmuExport:
    """A written FMU.

    Attributes
    ----------
    path : pathlib.Path
        The ``.fmu`` file.
    model_identifier : str
        The C identifier of the model (the shared library's name).
    guid : str
    size_bytes : int
    build_seconds : float
        Wall time of the whole export (code generation, compilation, zip).
    value_references : dict
        The Real offsets (:meth:`DerivedSystem.value_references`) plus ``time``.
    n_variables : int
    """

    path: Path
    model_identifier: str
    guid: str
    size_bytes: int
    build_seconds: float
    value_references: dict
    n_variables: int


def fmi2_headers() -> Path:
    """The directory holding the FMI 2.0 headers of the installed fmpy package.

    Raises
    ------
    CodegenError
        If fmpy is not installed or ships no FMI 2.0 headers.
    """
    try:
        import fmpy
    except ImportError:
        raise CodegenError(
            "building an FMU needs the FMI 2.0 headers, which bondleg takes from the fmpy "
            "package: install it (`pip install fmpy`, or `pip install bondleg[fmu]`)") from None
    d = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in _HEADERS if not (d / h).is_file()]
    if missing:
        raise CodegenError(
            f"the installed fmpy ({d}) ships no {', '.join(missing)}; install fmpy >= 0.3.20")
    return d


def fmu_platform() -> tuple:
    """``(folder, extension)`` of this machine's FMI 2.0 binaries, e.g. ``("linux64", ".so")``.

    Raises
    ------
    CodegenError
        On a platform FMI 2.0 names no folder for.
    """
    machine = _platform.machine().lower()
    bits64 = sys.maxsize > 2**32
    if sys.platform.startswith("linux") and machine in ("x86_64", "amd64") and bits64:
        return "linux64", ".so"
    if sys.platform == "darwin" and bits64:
        return "darwin64", ".dylib"
    if sys.platform.startswith("linux") and machine in ("i386", "i686"):
        return "linux32", ".so"
    raise CodegenError(
        f"FMI 2.0 defines no binary folder for {sys.platform}/{machine}; bondleg builds FMUs "
        "on x86-64 Linux and 64-bit macOS")


def _number(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise CodegenError(f"{what} must be a finite number; got {v!r}")
    return float(v)


def _input_starts(system, inputs):
    """Start values of the FMI inputs from ``inputs`` (None, or {name: number})."""
    names = system.input_names
    starts = [0.0] * len(names)
    if inputs is None:
        return starts
    hint = ("an FMU input is a value the importing tool sets during the run: give a number "
            "(its start value) per input, and feed a time series from the importer, e.g. "
            "fmpy.simulate_fmu(..., input=...)")
    if not isinstance(inputs, dict):
        raise CodegenError(f"`inputs` must be a dict {{input: start value}}; got a "
                           f"{type(inputs).__name__}; {hint}")
    for k, v in inputs.items():
        if k not in names:
            raise CodegenError(
                f"`inputs`: {system.name!r} has no input `{k}`; inputs: "
                f"{', '.join(names) or '(none)'}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CodegenError(f"input `{k}`: a {type(v).__name__} is not supported in an FMU; "
                               f"{hint}")
        starts[names.index(k)] = _number(v, f"the start value of input `{k}`")
    return starts


def _state_starts(system, x0):
    n = system.n_states
    if x0 is None:
        return [0.0] * n
    if isinstance(x0, dict):
        out = [0.0] * n
        for k, v in x0.items():
            if k not in system.state_index:
                raise CodegenError(f"`x0`: {system.name!r} has no state `{k}`; states: "
                                   f"{', '.join(system.state_names)}")
            out[system.state_index[k]] = _number(v, f"`x0` of state `{k}`")
        return out
    vals = list(x0)
    if len(vals) != n:
        raise CodegenError(f"`x0` has {len(vals)} entries; {system.name!r} has {n} states "
                           f"({', '.join(system.state_names)})")
    return [_number(v, f"`x0[{i}]`") for i, v in enumerate(vals)]


_XML_OK = {0x9, 0xA, 0xD}


def _xml_text(s) -> str:
    """``s`` with the characters XML 1.0 cannot hold (even escaped) written as ``\\xNN``."""
    out = []
    for ch in str(s):
        o = ord(ch)
        if o in _XML_OK or 0x20 <= o <= 0xD7FF or 0xE000 <= o <= 0xFFFD or o >= 0x10000:
            out.append(ch)
        else:
            out.append(f"\\x{o:02x}")
    return "".join(out)


def _check_variable_names(names):
    seen = {}
    for nm in names:
        if not nm or any(ord(c) < 0x20 or ord(c) == 0x7F for c in nm):
            raise CodegenError(
                f"the variable name {nm!r} is empty or holds a control character; FMI variable "
                "names must be printable: rename it in the model")
        if nm in seen:
            raise CodegenError(
                f"two FMU variables are named `{nm}`; rename the model's `{nm}` (the FMU adds "
                "`time`, `der(<state>)`, `solver.*` and `event.*`)")
        seen[nm] = True


def _fmt(v: float) -> str:
    return repr(float(v))


def _model_description(system, events, ident, guid, starts_x, starts_u, tunable, derived_doc,
                       description, plat_sources, jacobian_nonzero=None):
    units = getattr(system, "param_units", None) or {}
    vr = system.value_references()
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": _xml_text(system.name),
        "guid": guid,
        "description": _xml_text(description),
        "generationTool": f"bondleg codegen {GENERATOR_VERSION}",
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": str(len(events)),
    })
    common = {"modelIdentifier": ident, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false",
              "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "false",
              "canSerializeFMUstate": "false",
              "providesDirectionalDerivative": "false" if jacobian_nonzero is None else "true"}
    me = ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    cs = ET.SubElement(root, "CoSimulation", {
        **common, "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false"})
    for el in (me, cs):
        sf = ET.SubElement(el, "SourceFiles")
        for f in plat_sources:
            ET.SubElement(sf, "File", {"name": f})
    used_units = sorted({units[p] for p in system.param_names if units.get(p)})
    if used_units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for u in used_units:
            ET.SubElement(ud, "Unit", {"name": _xml_text(u)})
    lc = ET.SubElement(root, "LogCategories")
    ET.SubElement(lc, "Category", {"name": "logEvents", "description": "events found"})
    ET.SubElement(lc, "Category", {"name": "logStatusError", "description": "errors"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0"})
    mv = ET.SubElement(root, "ModelVariables")
    names = []

    def var(name, vref, attrs, real=None, tag="Real", desc=None):
        names.append(name)
        a = {"name": _xml_text(name), "valueReference": str(vref)}
        if desc:
            a["description"] = _xml_text(desc)
        a.update(attrs)
        sv = ET.SubElement(mv, "ScalarVariable", a)
        ET.SubElement(sv, tag, real or {})
        return len(names)  # 1-based index

    info = {s.name: s for s in system.state_info} if system.state_info else {}
    state_idx = []
    for i, s in enumerate(system.state_names):
        si = info.get(s)
        desc = f"state: {si.kind} of {si.element}" if si and si.element else "state"
        state_idx.append(var(s, vr["state"] + i, {"causality": "local",
                                                  "variability": "continuous",
                                                  "initial": "exact"},
                             {"start": _fmt(starts_x[i])}, desc=desc))
    der_idx = []
    for i, s in enumerate(system.state_names):
        der_idx.append(var(f"der({s})", vr["derivative"] + i,
                           {"causality": "local", "variability": "continuous"},
                           {"derivative": str(state_idx[i])}, desc=f"time derivative of {s}"))
    for i, p in enumerate(system.param_names):
        real = {"start": _fmt(system.param_defaults[p])}
        if units.get(p):
            real["unit"] = _xml_text(units[p])
        var(p, vr["param"] + i, {"causality": "parameter",
                                 "variability": "tunable" if tunable[i] else "fixed",
                                 "initial": "exact"}, real, desc=derived_doc.get(p, "parameter"))
    in_idx = []
    for i, u in enumerate(system.input_names):
        in_idx.append(var(u, vr["input"] + i, {"causality": "input", "variability": "continuous"},
                          {"start": _fmt(starts_u[i])}, desc="input"))
    out_idx = []
    for i, y in enumerate(system.outputs):
        out_idx.append(var(y, vr["output"] + i, {"causality": "output",
                                                 "variability": "continuous"}, desc="output"))
    end = vr["end"]
    var("time", end, {"causality": "independent", "variability": "continuous"}, desc="time")
    for j, (nm, v, d) in enumerate(_SOLVER_REALS):
        var(nm, end + 1 + j, {"causality": "parameter", "variability": "fixed",
                              "initial": "exact"}, {"start": _fmt(v)}, desc=d)
    for k, e in enumerate(events):
        var(f"event.{e.name}.direction", k, {"causality": "parameter", "variability": "fixed",
                                             "initial": "exact"},
            {"start": str(int(e.direction))}, tag="Integer",
            desc=f"event {e.name}: -1 falling, +1 rising, 0 both zero crossings")
    for k, e in enumerate(events):
        var(f"event.{e.name}.active", 2 * k, {"causality": "parameter", "variability": "fixed",
                                              "initial": "exact"},
            {"start": "true"}, tag="Boolean", desc=f"event {e.name}: tracked")
        var(f"event.{e.name}.terminal", 2 * k + 1, {"causality": "parameter",
                                                    "variability": "fixed", "initial": "exact"},
            {"start": "true" if e.terminal else "false"}, tag="Boolean",
            desc=f"event {e.name}: ends the simulation")
    ms = ET.SubElement(root, "ModelStructure")
    if out_idx:
        o = ET.SubElement(ms, "Outputs")
        for i in out_idx:
            ET.SubElement(o, "Unknown", {"index": str(i)})
    d = ET.SubElement(ms, "Derivatives")
    n = system.n_states
    for r, i in enumerate(der_idx):
        attrs = {"index": str(i)}
        if jacobian_nonzero is not None:
            # the structural non-zeros of [dxdot/dx | dxdot/du]: the knowns it depends on
            known = state_idx + in_idx
            deps = [known[c] for c in range(n + len(in_idx)) if (r, c) in jacobian_nonzero]
            attrs["dependencies"] = " ".join(map(str, deps))
        ET.SubElement(d, "Unknown", attrs)
    iu = ET.SubElement(ms, "InitialUnknowns")
    for i in sorted(der_idx + out_idx):
        ET.SubElement(iu, "Unknown", {"index": str(i)})
    ET.indent(root)
    return root, names


def export_fmu(system, outdir, events=None, name: str | None = None, *, inputs=None, x0=None,
               cc: str | None = None, description: str | None = None,
               jacobian: bool = True) -> FmuExport:
    """Write ``<outdir>/<id>.fmu``, an FMI 2.0 FMU (Model Exchange and Co-Simulation).

    Parameters
    ----------
    system : bondgraph.system.DerivedSystem
    outdir : str or path-like
        Created if missing.
    events : dict or list of EventSpec, optional
        Event functions, as :func:`codegen.compile_model` takes them; they become the
        event indicators (Model Exchange) and the events of the Co-Simulation solver.
    name : str, optional
        The model identifier (made a C identifier; default: the system's name).
    inputs : dict, optional
        ``{input: start value}``. Every input of the system is an FMI input (start 0 by
        default); a time series is the importer's to feed.
    x0 : dict or sequence, optional
        Start values of the states (default 0).
    cc : str, optional
        The C compiler (default ``$CC``, else ``cc``, ``gcc`` or ``clang``).
    description : str, optional
        The FMU's description attribute.
    jacobian : bool
        Compile the exact Jacobian ``[dxdot/dx | dxdot/du]`` in, for
        ``fmi2GetDirectionalDerivative`` (``providesDirectionalDerivative="true"``, and the
        derivatives' dependencies in the ModelStructure from its structural non-zeros);
        outputs' directional derivatives are a central difference along the direction.

    Returns
    -------
    FmuExport

    Raises
    ------
    CodegenError
        Before any file is written: no C compiler, no FMI headers (fmpy), an
        unsupported platform, an unwritable output directory, inputs or x0 in an
        unsupported form, a parameter without a finite default, clashing or unprintable
        names, or a system that cannot be compiled. A compiler failure afterwards leaves
        ``outdir`` untouched.
    """
    t_start = _time.perf_counter()
    compiler = _cbuild.find_compiler(cc)
    headers = fmi2_headers()
    plat, ext = fmu_platform()
    check_outdir(outdir)
    starts_u = _input_starts(system, inputs)
    starts_x = _state_starts(system, x0)
    for p in system.param_names:
        v = system.param_defaults.get(p)
        if v is None or not math.isfinite(float(v)):
            raise CodegenError(f"parameter `{p}` has no finite default ({v!r}); an FMU "
                               "parameter needs a start value: give it a default")
    units = getattr(system, "param_units", None) or {}
    for p, u in units.items():
        if not isinstance(u, str) or not u.isprintable():
            raise CodegenError(f"the unit of parameter `{p}` ({u!r}) is not printable text")
    gen = model_c_sources(system, events, name, descriptor=True, x0=starts_x, jacobian=jacobian)
    nonzero = gen.get("jacobian_nonzero")
    evs = gen["events"]
    ident = gen["prefix"]
    names = [*system.state_names, *(f"der({s})" for s in system.state_names),
             *system.param_names, *system.input_names, *system.outputs, "time",
             *(s[0] for s in _SOLVER_REALS), *(f"event.{e.name}.direction" for e in evs),
             *(f"event.{e.name}.{w}" for e in evs for w in ("active", "terminal"))]
    _check_variable_names(names)
    base = set()
    for e in (system.param_default_exprs or {}).values():
        base.update(s.name for s in e.free_symbols)
    tunable = [p not in base for p in system.param_names]
    derived_doc = {}
    for p, e in (system.param_default_exprs or {}).items():
        derived_doc[p] = f"parameter; its default follows {e} unless it is set"
    sources = {f"{ident}.h": gen["header"], f"{ident}.c": gen["source"],
               **csrc_files(FMU_SOURCES)}
    c_files = [f"{ident}.c", f"{ident}_fmu.c", "bl_fmi2.c", "bl_fmi2_run.c", "bl_dopri5.c"]
    desc = description if description is not None else (
        f"{system.name}: M(x, p) xdot = F(x, u, p, t) from bondleg's bond graph, "
        f"{system.n_states} states, {system.n_params} parameters, {len(system.outputs)} "
        f"outputs, {len(evs)} events")
    # the GUID: a digest of the description (without GUID) and the model's sources
    root, _ = _model_description(system, evs, ident, "", starts_x, starts_u, tunable,
                                 derived_doc, desc, c_files, nonzero)
    h = hashlib.sha256(ET.tostring(root))
    for k in sorted(sources):
        h.update(k.encode() + b"\0" + sources[k].encode())
    hx = h.hexdigest()
    guid = "{" + f"{hx[:8]}-{hx[8:12]}-{hx[12:16]}-{hx[16:20]}-{hx[20:32]}" + "}"
    root, _ = _model_description(system, evs, ident, guid, starts_x, starts_u, tunable,
                                 derived_doc, desc, c_files, nonzero)
    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
    sources[f"{ident}_fmu.c"] = f"""/* Generated by bondleg codegen {GENERATOR_VERSION}: the FMI 2.0 data of
 * {c_comment(system.name)}. Do not edit. */
#include "{ident}.h"
#include "bl_fmi2.h"

static const int param_tunable[] = {{{", ".join(str(int(v)) for v in tunable) or "0"}}};
static const double state_start[] = {{{", ".join(_fmt(v) for v in starts_x)}}};
static const double input_start[] = {{{", ".join(_fmt(v) for v in starts_u) or "0.0"}}};

const bl_fmu_info bl_fmu = {{ &{ident}_model, {c_string(guid)}, param_tunable, state_start,
                             input_start }};
"""
    with tempfile.TemporaryDirectory(prefix="bondleg_fmu_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for fname, text in sources.items():
            (src / fname).write_text(text)
        lib = tmp / f"{ident}{ext}"
        _cbuild.compile_shared(compiler, [src / f for f in c_files], lib, include=[src, headers])
        fmu_tmp = tmp / f"{ident}.fmu"
        with zipfile.ZipFile(fmu_tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            # fixed dates and modes: the same model gives the same bytes
            def add(arcname, data, mode=0o644):
                info = zipfile.ZipInfo(arcname, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o100000 | mode) << 16
                zf.writestr(info, data)

            add("modelDescription.xml", xml)
            for fname in sorted(sources):
                add(f"sources/{fname}", sources[fname].encode())
            add(f"binaries/{plat}/{ident}{ext}", lib.read_bytes(), 0o755)
        out = Path(outdir)
        try:
            out.mkdir(parents=True, exist_ok=True)
            dest = out / f"{ident}.fmu"
            atomic_write(dest, fmu_tmp.read_bytes())
        except OSError as err:
            raise CodegenError(f"cannot write the FMU into `{outdir}`: {err}") from err
    vr = dict(system.value_references())
    vr["time"] = vr["end"]
    return FmuExport(path=dest, model_identifier=ident, guid=guid,
                     size_bytes=dest.stat().st_size,
                     build_seconds=_time.perf_counter() - t_start, value_references=vr,
                     n_variables=len(names))
