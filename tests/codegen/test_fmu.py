"""FMI 2.0 FMUs from `codegen.export_fmu`, checked with fmpy (an independent FMI importer).

References: fmpy.validate_fmu (schema, model structure, units); fmpy's CVode (Model
Exchange) and fmpy's co-simulation master against bondleg's compiled integrator; the
closed form of a forced undamped oscillator for the inputs.
"""

from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from scipy.integrate import solve_ivp

fmpy = pytest.importorskip("fmpy")  # a dev dependency (pyproject [dev])
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model, FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import codegen  # noqa: E402
from bondgraph import C, I, One, Se, derive  # noqa: E402
from bondgraph.graph import BondGraph  # noqa: E402
from bondleg.cli import main  # noqa: E402
from bondleg.runtime import get_model  # noqa: E402
from codegen import CodegenError, export_fmu  # noqa: E402

X0 = {"link1_theta": 0.9, "link2_theta": -0.4}
T_END = 3.0


@pytest.fixture(scope="module")
def dp():
    return get_model("double-pendulum")


@pytest.fixture(scope="module")
def dp_model(dp):
    return codegen.compile_model(dp)


@pytest.fixture(scope="module")
def dp_fmu(dp, tmp_path_factory):
    return export_fmu(dp, tmp_path_factory.mktemp("dp_fmu"))


def x0_vector(names, x0):
    x = np.zeros(len(names))
    for k, v in x0.items():
        x[list(names).index(k)] = v
    return x


def run_fmu(path, fmi_type, names, start, rtol, stop=T_END, dt=0.01, **kw):
    r = fmpy.simulate_fmu(str(path), fmi_type=fmi_type, stop_time=stop, output_interval=dt,
                          start_values=start, output=list(names), relative_tolerance=rtol, **kw)
    return r["time"], np.column_stack([r[n] for n in names])


def test_double_pendulum_fmu_validates_and_describes_the_model(dp, dp_fmu):
    assert validate_fmu(str(dp_fmu.path)) == []
    with zipfile.ZipFile(dp_fmu.path) as zf:
        files = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
    ident = dp_fmu.model_identifier
    assert {"modelDescription.xml", f"binaries/linux64/{ident}.so", f"sources/{ident}.c",
            "sources/bl_fmi2.c", "sources/bl_fmi2_run.c", "sources/bl_fmi2_inst.h",
            "sources/bl_dopri5.c"} <= files
    assert root.find("ModelExchange") is not None and root.find("CoSimulation") is not None
    md = read_model_description(str(dp_fmu.path))
    by_name = {v.name: v for v in md.modelVariables}
    vr = dp.value_references()
    # the value-reference layout is the one the JSON contract prints
    assert json.loads(json.dumps(dp.to_json_dict()))["value_references"] == vr
    for i, s in enumerate(dp.state_names):
        assert by_name[s].valueReference == vr["state"] + i
        d = by_name[f"der({s})"]
        assert d.valueReference == vr["derivative"] + i and d.derivative is by_name[s]
    for i, p in enumerate(dp.param_names):
        v = by_name[p]
        assert (v.valueReference, v.causality) == (vr["param"] + i, "parameter")
        assert float(v.start) == dp.param_defaults[p]
        assert v.unit == dp.param_units[p]
        # l1, l2, m1, m2 feed the derived defaults J1, J2: fixed; the others tunable
        assert v.variability == ("fixed" if p in ("l1", "l2", "m1", "m2") else "tunable")
    assert by_name["l1"].unit == "m" and by_name["J1"].unit == "kg m^2"
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outs == list(dp.outputs)
    n_power = sum(o.startswith("P_") for o in outs)
    assert n_power == len(dp.bonds) > 0  # every bond's power is an output
    assert [u.variable.name for u in md.derivatives] == [f"der({s})" for s in dp.state_names]
    assert md.numberOfEventIndicators == 0


def test_model_exchange_with_cvode_reproduces_bondleg(dp, dp_model, dp_fmu):
    names = dp.state_names
    te = np.linspace(0.0, T_END, 301)
    ref = dp_model.simulate(x0_vector(names, X0), te, rtol=1e-12, atol=1e-12)
    t, X = run_fmu(dp_fmu.path, "ModelExchange", names, X0, rtol=1e-12)
    np.testing.assert_allclose(t, te, rtol=0, atol=1e-12)
    ang = [names.index("link1_theta"), names.index("link2_theta")]
    # measured: angles 1.4e-7 rad, rates 6.3e-7 rad/s (fmpy's CVode, BDF, rtol = atol = 1e-12)
    assert np.abs(X[:, ang] - ref.x[:, ang]).max() < 1e-6
    assert np.abs(X - ref.x).max() < 1e-5


def test_co_simulation_dopri5_reproduces_bondleg(dp, dp_model, dp_fmu):
    names = dp.state_names
    te = np.linspace(0.0, T_END, 301)
    ref = dp_model.simulate(x0_vector(names, X0), te, rtol=1e-12, atol=1e-12)
    t, X = run_fmu(dp_fmu.path, "CoSimulation", names, {**X0, "solver.atol": 1e-12}, rtol=1e-12)
    np.testing.assert_allclose(t, te, rtol=0, atol=1e-12)
    # measured 3.6e-10: the solver clips its steps at every communication point (0.01 s)
    assert np.abs(X - ref.x).max() < 1e-8
    # with one communication step over the whole run, the step sequence is bondleg's own
    ref10 = dp_model.simulate(x0_vector(names, X0), te, rtol=1e-10, atol=1e-12)
    t1, X1 = run_fmu(dp_fmu.path, "CoSimulation", names, {**X0, "solver.atol": 1e-12},
                     rtol=1e-10, dt=T_END)
    np.testing.assert_allclose(X1[-1], ref10.x[-1], rtol=0, atol=1e-13)  # measured 0.0


def test_zeroed_mass_through_set_real_runs_as_in_the_sweep(dp, dp_model, dp_fmu):
    """m1 = 0 (its derived inertia J1 follows to 0), as `model.params(m1=0)`."""
    names = dp.state_names
    te = np.linspace(0.0, T_END, 301)
    p = dp_model.params(m1=0.0)
    assert p[dp.param_index["J1"]] == 0.0
    ref = dp_model.simulate(x0_vector(names, X0), te, p=p, rtol=1e-12, atol=1e-12)
    start = {**X0, "m1": 0.0}
    _, Xme = run_fmu(dp_fmu.path, "ModelExchange", names, start, rtol=1e-12)
    _, Xcs = run_fmu(dp_fmu.path, "CoSimulation", names, {**start, "solver.atol": 1e-12},
                     rtol=1e-12)
    ang = [names.index("link1_theta"), names.index("link2_theta")]
    # measured: ME 2.1e-7 rad, CS 3.9e-10 rad
    assert np.abs(Xme[:, ang] - ref.x[:, ang]).max() < 1e-6
    assert np.abs(Xcs - ref.x).max() < 1e-9
    # and the trajectory really changed: the zeroed link moves differently
    full = dp_model.simulate(x0_vector(names, X0), te, rtol=1e-12, atol=1e-12)
    assert np.abs(full.x[:, ang] - ref.x[:, ang]).max() > 0.1


def _instance(path, cls, md, name="x"):
    ident = (md.coSimulation if cls is FMU2Slave else md.modelExchange).modelIdentifier
    fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=ident,
              instanceName=name)
    fmu.instantiate(loggingOn=True)
    return fmu


def test_parameters_derived_defaults_and_variability(dp, dp_model, dp_fmu, capsys):
    md = read_model_description(str(dp_fmu.path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = _instance(dp_fmu.path, FMU2Slave, md)
    fmu.setupExperiment(startTime=0.0)
    j1 = vr["J1"]
    assert fmu.getReal([j1]) == [dp.param_defaults["J1"]]
    fmu.setReal([vr["m1"], vr["l1"]], [0.8, 0.3])
    assert fmu.getReal([j1])[0] == dp_model.params(m1=0.8, l1=0.3)[dp.param_index["J1"]]
    fmu.setReal([j1], [0.25])  # set itself: no longer derived
    fmu.setReal([vr["m1"]], [0.9])
    assert fmu.getReal([j1]) == [0.25]
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.setReal([vr["m1"]], [1.0])  # fixed: J1 derives from it
    assert "parameter `m1` is fixed" in capsys.readouterr().out
    fmu.setReal([vr["g"]], [9.0])  # tunable between steps
    with pytest.raises(FMICallException):
        fmu.setReal([vr["g"]], [float("nan")])
    assert "must be finite" in capsys.readouterr().out
    fmu.doStep(0.0, 0.1)
    fmu.terminate()
    fmu.freeInstance()


def test_derivatives_equal_the_numba_kernel(dp, dp_model, dp_fmu, rng):
    md = read_model_description(str(dp_fmu.path))
    fmu = _instance(dp_fmu.path, FMU2Model, md)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_double)
    for _ in range(20):
        x = rng.uniform(-2, 2, dp.n_states)
        fmu.setTime(float(rng.uniform(0, 1)))
        fmu.setContinuousStates(x.ctypes.data_as(ptr), len(x))
        dx = np.zeros(len(x))
        fmu.getDerivatives(dx.ctypes.data_as(ptr), len(x))
        np.testing.assert_array_equal(dx, dp_model.rhs(0.0, x))  # the same cse'd code
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # fmpy's callback
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_singular_mass_matrix_is_an_error_naming_the_state(dp, dp_fmu, fmi_type, capsys):
    start = {"m1": 0.0, "m2": 0.0, "J1": 0.0, "J2": 0.0}  # nothing left on link 1's row
    # the importer stops: fmpy raises FMICallException (CS) or CVode's RuntimeError (ME)
    with pytest.raises((FMICallException, RuntimeError)):
        fmpy.simulate_fmu(str(dp_fmu.path), fmi_type=fmi_type, stop_time=1.0,
                          start_values=start, output=list(dp.state_names))
    out = capsys.readouterr().out
    fn = "fmi2DoStep" if fmi_type == "CoSimulation" else "fmi2GetDerivatives"
    assert f"{fn}: singular mass matrix: the pivot of the row of state `link1_omega`" in out


# ------------------------------------------------------------------ inputs


def forced_oscillator():
    """m x'' + k x = F(t) with F an input: x = F/k (1 - cos w t) for constant F, x(0) = 0."""
    g = BondGraph("forced")
    g.param("m", 2.0, unit="kg")
    g.param("k", 8.0, unit="N/m")
    g.input("F")
    g.add(Se("force", "F"), One("v"), I("mass", "m"), C("spring", stiffness="k"))
    g.bond("force", "v")
    g.bond("v", "mass")
    g.bond("v", "spring")
    return derive(g)


@pytest.fixture(scope="module")
def osc_fmu(tmp_path_factory):
    system = forced_oscillator()
    return system, export_fmu(system, tmp_path_factory.mktemp("osc"), inputs={"F": 0.0})


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_inputs_are_fmi_inputs(osc_fmu, fmi_type):
    system, r = osc_fmu
    assert validate_fmu(str(r.path)) == []
    md = read_model_description(str(r.path))
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["F"]
    sig = np.array([(0.0, 3.0), (5.0, 3.0)], dtype=[("time", float), ("F", float)])
    res = fmpy.simulate_fmu(str(r.path), fmi_type=fmi_type, stop_time=5.0, output_interval=0.05,
                            input=sig, output=list(system.state_names), relative_tolerance=1e-12,
                            start_values={"solver.atol": 1e-12} if fmi_type == "CoSimulation"
                            else {})
    t = res["time"]
    q = res["q_spring"]
    w = np.sqrt(8.0 / 2.0)
    # measured: ME 4.0e-10, CS 2.4e-12 against the closed form
    np.testing.assert_allclose(q, 3.0 / 8.0 * (1 - np.cos(w * t)), rtol=0, atol=3e-8)


def test_inputs_in_an_unsupported_form_are_refused_before_writing(tmp_path):
    system = forced_oscillator()
    out = tmp_path / "never"
    for bad, words in (({"F": (np.zeros(2), np.ones(2))}, "input `F`: a tuple is not supported"),
                       ({"F": lambda t: t}, "input `F`: a function is not supported"),
                       ({"F": "sin(t)"}, "input `F`: a str is not supported"),
                       ({"G": 1.0}, "has no input `G`"),
                       ((np.zeros(2), np.ones(2)), "`inputs` must be a dict"),
                       ({"F": float("inf")}, "must be a finite number")):
        with pytest.raises(CodegenError, match=words.replace("(", r"\(").replace(")", r"\)")):
            export_fmu(system, out, inputs=bad)
        assert not out.exists()


# ------------------------------------------------------------------ bad requests


def test_no_c_compiler_is_refused_before_writing(dp, tmp_path, monkeypatch):
    out = tmp_path / "fmu"
    with pytest.raises(CodegenError, match="no C compiler"):
        export_fmu(dp, out, cc="/nonexistent/bin/cc")
    monkeypatch.setenv("CC", "/nonexistent/bin/cc")
    with pytest.raises(CodegenError, match=r"no C compiler: `\$CC`"):
        export_fmu(dp, out)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(CodegenError, match="no C compiler found"):
        export_fmu(dp, out)
    assert not out.exists()


def test_unwritable_output_directory_is_refused_before_writing(dp, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(CodegenError, match="is a file, not a directory"):
        export_fmu(dp, afile / "sub")
    with pytest.raises(CodegenError, match="is not writable"):
        export_fmu(dp, "/sys/bondleg_fmu_test")  # sysfs refuses new files, even for root
    assert afile.read_text() == "x"


def test_cli_writes_an_fmu_and_refuses_bad_requests(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["compile", "--model", "double-pendulum", "--emit", "fmu", "--out", str(out)]) == 0
    assert "double_pendulum.fmu" in capsys.readouterr().out
    assert validate_fmu(str(out / "double_pendulum.fmu")) == []
    bad = tmp_path / "bad"
    assert main(["compile", "--model", "double-pendulum", "--emit", "fmu", "--out", str(bad),
                 "--cc", "/nonexistent/cc"]) == 2  # refused before anything is written
    assert "no C compiler" in capsys.readouterr().err
    assert main(["compile", "--model", "double-pendulum", "--emit", "fmu", "--out", str(bad),
                 "--with-integrator"]) == 2
    assert "`--with-integrator` goes with `--emit c`" in capsys.readouterr().err
    assert not bad.exists()


# ------------------------------------------------------------------ names (issue 12)

EVIL = 'evil */ #error injected\n/* "quoted" \\ ??/ end'


def test_a_hostile_system_name_cannot_break_out_of_c_or_xml(tmp_path):
    """`*/`, quotes, backslashes, trigraphs and newlines stay inside comments and literals."""
    system = dataclasses.replace(get_model("msd"), name=EVIL)
    files = codegen.export_c(system, tmp_path / "c", name="msd", with_integrator=True,
                             build=True)
    assert files["executable"].exists()  # it compiled: the `#error` stayed in a comment
    for p in files["files"]:
        text = p.read_text()
        assert EVIL not in text and "injected\n" not in text  # never verbatim
    r = export_fmu(system, tmp_path / "fmu", name="msd")  # compiles: nothing broke out
    assert validate_fmu(str(r.path)) == []
    md = read_model_description(str(r.path))
    assert md.modelName == EVIL  # XML escaped, read back intact
    with zipfile.ZipFile(r.path) as zf:
        src = zf.read("sources/msd.c").decode()
    # the C literal holds the name escaped
    assert codegen.c_export.c_string(EVIL) in src


def test_hostile_variable_names(tmp_path):
    """Variable names with `*/` and quotes become sanitised identifiers and escaped literals;
    a newline, which FMI forbids in a variable name, is refused before writing."""
    import sympy as sp

    base = get_model("msd")
    ren = {s: sp.Symbol(n, real=True) for s, n in zip(
        base.states, ['x */ #error a', 'v"q'], strict=True)}
    system = dataclasses.replace(
        base, states=tuple(ren[s] for s in base.states), M=base.M.xreplace(ren),
        F=base.F.xreplace(ren), outputs={k: v.xreplace(ren) for k, v in base.outputs.items()},
        rates=tuple(sp.Symbol(f"{ren[s].name}_dot") for s in base.states))
    r = export_fmu(system, tmp_path / "ok", name="named")
    assert validate_fmu(str(r.path)) == []
    names = [v.name for v in read_model_description(str(r.path)).modelVariables]
    assert 'x */ #error a' in names and 'der(v"q)' in names
    t, X = run_fmu(r.path, "CoSimulation", system.state_names, {'x */ #error a': 1.0}, 1e-10,
                   stop=1.0, dt=0.1)
    # m v' = F - b v - k q, q' = v with the defaults F = 1, m = 1, k = 4, b = 0.4
    ref = solve_ivp(lambda _, y: [1.0 - 0.4 * y[0] - 4.0 * y[1], y[0]], (0.0, 1.0), [1.0, 0.0],
                    t_eval=t, rtol=1e-13, atol=1e-14, method="DOP853")
    assert np.abs(X - ref.y.T).max() < 1e-8  # measured 2.9e-10
    nl = {s: sp.Symbol(n, real=True) for s, n in zip(base.states, ["x\nbad", "v"], strict=True)}
    system2 = dataclasses.replace(
        base, states=tuple(nl[s] for s in base.states), M=base.M.xreplace(nl),
        F=base.F.xreplace(nl), outputs={k: v.xreplace(nl) for k, v in base.outputs.items()},
        rates=tuple(sp.Symbol(f"{nl[s].name}_dot") for s in base.states))
    out = tmp_path / "refused"
    with pytest.raises(CodegenError, match="control character"):
        export_fmu(system2, out, name="named")
    assert not out.exists()
    # the plain C export takes it (the name lives in a literal and an escaped comment)
    files = codegen.export_c(system2, tmp_path / "c2", name="named", with_integrator=True,
                             build=True)
    assert "x\\012bad" in files["source"].read_text()
