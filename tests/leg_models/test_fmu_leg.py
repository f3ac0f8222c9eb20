"""The Linkage Leg as an FMI 2.0 FMU and as a standalone C simulator.

References: bondleg's own phases (`bondleg.leg.simulate_phase`, the numba Dormand-Prince
at rtol 1e-10, atol 1e-12) against fmpy's CVode (Model Exchange, with the FMU's event
indicators) and fmpy's co-simulation master driving the FMU's C Dormand-Prince.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")  # a dev dependency (pyproject [dev])
from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from bondleg import leg  # noqa: E402
from bondleg.cli import main  # noqa: E402
from leg_models import linkage_leg as LL  # noqa: E402
from leg_models.parameters import load_case  # noqa: E402

CASE = 3


@pytest.fixture(scope="module")
def leg_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("leg_fmu")
    assert main(["compile", "--model", "linkage-leg", "--emit", "fmu", "--out", str(out)]) == 0
    return out / "linkage_leg.fmu"


def start_values(phase, zero=()):
    lp = load_case(CASE)
    names = leg.compiled_leg().state_names
    pv, u = leg.phase_inputs(lp, phase, zero)
    assert u is None  # the full model, or a stance: no replayed input
    x0 = LL.initial_state(lp, phase, names)
    sv = {**pv, **{n: float(v) for n, v in zip(names, x0, strict=True)}}
    # the events bondleg tracks in each phase (simulate_phase): stance lift-off, swing none
    sv["event.touchdown.active"] = False
    sv["event.liftoff.active"] = phase == "stance"
    t_end = lp.swing_duration if phase == "swing" else lp.stance_t_max
    return sv, t_end


def run_fmu(path, fmi_type, phase, zero=()):
    names = leg.compiled_leg().state_names
    sv, t_end = start_values(phase, zero)
    if fmi_type == "CoSimulation":
        sv["solver.atol"] = 1e-12  # as simulate_phase; rtol from the experiment
    r = fmpy.simulate_fmu(str(path), fmi_type=fmi_type, stop_time=t_end, output_interval=1e-3,
                          start_values=sv, output=list(names),
                          relative_tolerance=1e-12 if fmi_type == "ModelExchange" else 1e-10,
                          record_events=fmi_type == "ModelExchange")
    return r["time"], np.column_stack([r[n] for n in names])


def on_grid(t, X, t_ref):
    """The rows of (t, X) at the times of t_ref (an ME run also records its event row)."""
    keep = np.isclose(t[:, None], t_ref[None, :], rtol=0, atol=1e-12).any(axis=1)
    return t[keep], X[keep]


def test_leg_fmu_validates_with_its_event_indicators(leg_fmu):
    """Lift-off and touchdown, and the closed four-bar's two singularity indicators (its flow
    and effort loops; terminal, in both directions: the FMU stops where the loop loses rank)."""
    assert validate_fmu(str(leg_fmu)) == []
    md = read_model_description(str(leg_fmu))
    assert md.numberOfEventIndicators == 4
    names = {v.name: v for v in md.modelVariables}
    assert names["event.singular_0.terminal"].start == "true"
    assert names["event.singular_1.direction"].start == "0"
    assert names["event.liftoff.direction"].start == "-1"
    assert names["event.touchdown.terminal"].start == "true"
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["u_hip"]
    assert names["k_ground"].unit == "N/m" and names["m1"].unit == "kg"
    system = leg.leg_system()
    n_power = sum(v.causality == "output" and v.name.startswith("P_") for v in md.modelVariables)
    assert n_power == len(system.bonds)


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_swing_reproduces_bondleg(leg_fmu, fmi_type):
    run = leg.simulate_phase(CASE, "swing")
    assert run.status == 0
    t, X = on_grid(*run_fmu(leg_fmu, fmi_type, "swing"), run.t)
    np.testing.assert_allclose(t, run.t, rtol=0, atol=1e-12)
    th1, th2 = LL.hip_knee(X, run.state_names)
    # the issue asks for 1e-6 rad; measured: ME 2.2e-10 rad (CVode, rtol 1e-12), CS 2.5e-11
    assert max(np.abs(th1 - run.th1).max(), np.abs(th2 - run.th2).max()) < 2e-8
    assert np.ptp(run.th1) > 0.5  # the hip swings through more than half a radian


@pytest.mark.parametrize("zero", [(), ("m4", "I3")])
@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_stance_stops_at_liftoff_as_bondleg(leg_fmu, fmi_type, zero):
    run = leg.simulate_phase(CASE, "stance", zero=zero)
    assert run.status == 1 and "liftoff" in run.t_events
    t, X = run_fmu(leg_fmu, fmi_type, "stance", zero)
    # the last row is the lift-off: the FMU's indicator stopped the run there. The issue
    # asks for 1e-6 s; measured: ME 4.5e-13 s (8.2e-13 s with m4, I3 zeroed), CS 4.8e-15 s
    assert abs(t[-1] - run.t_end) < 1e-10
    tg, Xg = on_grid(t[:-1], X[:-1], run.t)
    th1, th2 = LL.hip_knee(Xg, run.state_names)
    k = len(tg)
    assert k == len(run.t)
    # measured: ME 6.2e-12 rad, CS 2.6e-12 rad
    assert max(np.abs(th1 - run.th1[:k]).max(), np.abs(th2 - run.th2[:k]).max()) < 1e-9


def test_c_simulator_with_the_leg_events(tmp_path):
    assert main(["compile", "--model", "linkage-leg", "--emit", "c", "--with-integrator",
                 "--out", str(tmp_path)]) == 0
    lp = load_case(CASE)
    cm = leg.compiled_leg()
    pv, _ = leg.phase_inputs(lp, "stance")
    x0 = LL.initial_state(lp, "stance", cm.state_names)
    args = [tmp_path / "linkage_leg_sim", "--t-end", "1", "--dt", "0.001", "--rtol", "1e-10",
            "--atol", "1e-12", "--no-events", "--event", "liftoff=on", "--outputs",
            "--out", tmp_path / "stance.csv"]
    for k, v in pv.items():
        args += ["--set", f"{k}={float(v)!r}"]
    for k, v in zip(cm.state_names, x0, strict=True):
        args += ["--x0", f"{k}={float(v)!r}"]
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    c = np.loadtxt(tmp_path / "stance.csv", delimiter=",", skiprows=1)
    te = np.arange(1001) * 0.001
    ref = cm.simulate(x0, te, cm.params(**pv), events={"liftoff": {}}, outputs=True,
                      rtol=1e-10, atol=1e-12)
    assert ref.status == 1 and len(c) == len(ref.t)
    n = cm.n_states
    # measured: identical (0.0) states and outputs, to the last bit
    assert np.abs(c[:, 1:1 + n] - ref.x).max() <= 1e-9
    assert np.abs(c[:, 1 + n:] - ref.y).max() <= 1e-9 * max(1.0, np.abs(ref.y).max())
    t_lo = float(proc.stdout.split("event liftoff at t = ")[1].split()[0])
    assert t_lo == ref.t_events["liftoff"][0]
