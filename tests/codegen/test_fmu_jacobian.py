"""`fmi2GetDirectionalDerivative` of bondleg's FMUs, called through fmpy's ctypes binding.

References: central differences of the FMU's own `fmi2GetDerivatives` (and of its outputs
through `fmi2GetReal`), the closed-form Jacobian of a forced oscillator, and bondleg's
compiled Python Jacobian; the declared ModelStructure dependencies against the sparsity of
the differences.
"""

from __future__ import annotations

import ctypes
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")  # a dev dependency (pyproject [dev])
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import codegen  # noqa: E402
from bondleg.runtime import get_model  # noqa: E402
from codegen import export_fmu  # noqa: E402
from codegen.derivatives import compile_derivatives  # noqa: E402
from tests.codegen.test_fmu import forced_oscillator  # noqa: E402

PTR = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def dp():
    return get_model("double-pendulum")


@pytest.fixture(scope="module")
def dp_fmu(dp, tmp_path_factory):
    return export_fmu(dp, tmp_path_factory.mktemp("dp_jac"))


def _me(path):
    md = read_model_description(str(path))
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="j")
    fmu.instantiate(loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    return fmu, md


def _set_x(fmu, x):
    x = np.ascontiguousarray(x, dtype=float)
    fmu.setContinuousStates(x.ctypes.data_as(PTR), len(x))


def _xdot(fmu, x):
    _set_x(fmu, x)
    dx = np.zeros(len(x))
    fmu.getDerivatives(dx.ctypes.data_as(PTR), len(x))
    return dx


def _central(fmu, x, j, h):
    e = np.zeros(len(x))
    e[j] = h
    return (_xdot(fmu, x + e) - _xdot(fmu, x - e)) / (2 * h)


def _fmu_jacobian(fmu, n, knowns):
    """[d der(x) / d known] column by column, each from one directional derivative."""
    ders = list(range(n, 2 * n))
    return np.column_stack([fmu.getDirectionalDerivative(ders, [k], [1.0]) for k in knowns])


def test_declared_and_validated(dp, dp_fmu):
    assert validate_fmu(str(dp_fmu.path)) == []
    with zipfile.ZipFile(dp_fmu.path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for tag in ("ModelExchange", "CoSimulation"):
        assert root.find(tag).get("providesDirectionalDerivative") == "true"
    deps = [u.get("dependencies") for u in root.find("ModelStructure/Derivatives")]
    # states link1_omega, link2_omega, link1_theta, link2_theta (indices 1..4): the rates of
    # the speeds depend on everything, each angle's rate on its own speed alone
    assert deps == ["1 2 3 4", "1 2 3 4", "1", "2"]


def test_state_jacobian_against_differences_and_python(dp, dp_fmu, rng):
    fmu, _md = _me(dp_fmu.path)
    cm = codegen.compile_model(dp)
    d = compile_derivatives(dp, cm, ("jac",))
    n = dp.n_states
    worst_fd = worst_py = 0.0
    for _ in range(10):
        x = rng.uniform(-2, 2, n)
        fmu.setTime(0.0)
        _set_x(fmu, x)
        J = _fmu_jacobian(fmu, n, range(n))
        # a direction mixing every state: the same as J @ v
        v = rng.standard_normal(n)
        _set_x(fmu, x)
        Jv = fmu.getDirectionalDerivative(list(range(n, 2 * n)), list(range(n)), list(v))
        np.testing.assert_allclose(Jv, J @ v, rtol=1e-13, atol=1e-13 * np.abs(J).max())
        # central differences of fmi2GetDerivatives, Richardson-extrapolated
        ref = np.zeros((n, n))
        for j in range(n):
            ref[:, j] = (4 * _central(fmu, x, j, 5e-4) - _central(fmu, x, j, 1e-3)) / 3
        scale = np.abs(ref).max()
        worst_fd = max(worst_fd, np.abs(J - ref).max() / scale)
        worst_py = max(worst_py, np.abs(J - d.jacobian(0.0, x)).max() / scale)
    # measured: 9.9e-13 of the largest entry against the differences (their truncation and
    # rounding), 0 against the Python kernel (the same expressions and factorisation)
    assert worst_fd < 1e-10
    assert worst_py < 1e-14
    fmu.terminate()
    fmu.freeInstance()


def test_input_column_and_outputs_on_a_forced_oscillator(tmp_path, rng):
    """m x'' + k x = F, states (v_mass, q_spring): xdot = [(F - k q) / m, v], so
    [A | B] = [[0, -k/m, 1/m], [1, 0, 0]]; outputs e_spring = k q, f_mass = v."""
    system = forced_oscillator()
    r = export_fmu(system, tmp_path, inputs={"F": 0.0})
    fmu, md = _me(r.path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n = system.n_states
    names = list(system.state_names)
    m, k = 2.0, 8.0
    x = rng.uniform(-1, 1, n)
    _set_x(fmu, x)
    J = _fmu_jacobian(fmu, n, [*range(n), vr["F"]])
    exact = {"v_mass": [0.0, -k / m, 1.0 / m], "q_spring": [1.0, 0.0, 0.0]}
    cols = names + ["F"]
    ref = np.array([[exact[s][["v_mass", "q_spring", "F"].index(c)] for c in cols]
                    for s in names])
    np.testing.assert_allclose(J, ref, rtol=1e-15, atol=1e-15)
    # an output's directional derivative (a central difference inside the FMU) against the
    # closed form: the spring force k q and the mass's velocity v
    outs = [vr["e_spring"], vr["f_mass"]]
    v = rng.standard_normal(n + 1)
    _set_x(fmu, x)
    got = fmu.getDirectionalDerivative(outs, [*range(n), vr["F"]], list(v))
    iq, iv = names.index("q_spring"), names.index("v_mass")
    # measured: 4.9e-12 relative (the difference's rounding)
    np.testing.assert_allclose(got, [k * v[iq], v[iv]], rtol=1e-9)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # fmpy's callback
def test_bad_references_are_errors(dp, dp_fmu, capsys):
    fmu, _md = _me(dp_fmu.path)
    n = dp.n_states
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([n], [2 * n], [1.0])  # a parameter as a known
    assert "known 8 is not a state or an input" in capsys.readouterr().out
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([0], [0], [1.0])  # a state as an unknown
    assert "unknown 0 is not a state derivative or an output" in capsys.readouterr().out
    fmu.terminate()
    fmu.freeInstance()
