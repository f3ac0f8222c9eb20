"""Energy outputs against closed forms and the independent Kane reference of the Linkage Leg.

Closed forms: the undamped mass-spring (q = q0 cos wt), the pendulum's and the double
pendulum's energies written from their states by hand; the Linkage Leg's kinetic, gravity and
spring energies from ``tests/reference/leg_mechanics.py`` (which imports nothing of the
project). The balance ``energy_rate = power_in - power_dissipated`` is checked along runs of
every kind of model (tolerances from the measured values in the comments).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bondgraph.expressions import check_identifier
from bondleg.energy import balance, energy_names
from bondleg.runtime import load_model
from tests.leg_models import project as P
from tests.reference import leg_mechanics as ref


def test_msd_without_damping_keeps_the_closed_form_energy():
    m, k, q0 = 1.5, 4.0, 0.1
    run = load_model("msd").simulate(overrides={"F": 0.0, "b": 0.0, "m": m, "k": k},
                                     x0={"q_spring": q0}, t_end=10.0, rtol=1e-10, atol=1e-12,
                                     outputs="energy")
    w = math.sqrt(k / m)
    q, v = q0 * np.cos(w * run.t), -q0 * w * np.sin(w * run.t)
    E0 = k * q0 ** 2 / 2
    # measured 4.0e-10 (kinetic), 4.5e-10 (elastic) and 4.6e-10 (total) of E0 at rtol 1e-10
    assert np.max(np.abs(run.column("energy_kinetic") - m * v ** 2 / 2)) < 1e-8 * E0
    assert np.max(np.abs(run.column("energy_elastic") - k * q ** 2 / 2)) < 1e-8 * E0
    assert np.max(np.abs(run.column("energy_total") - E0)) < 3e-9 * E0
    assert np.all(run.column("power_in") == 0) and np.all(run.column("power_dissipated") == 0)


def test_msd_damper_dissipates_what_the_force_puts_in():
    run = load_model("msd").simulate(t_end=10.0, rtol=1e-10, atol=1e-12, outputs="energy")
    v = run.column("v_mass")
    vals = run.values
    assert np.allclose(run.column("power_in_force"), vals["F"] * v, rtol=0, atol=1e-14)
    assert np.allclose(run.column("power_dissipated_damper"), vals["b"] * v ** 2, rtol=0,
                       atol=1e-14)
    b = balance(run)
    assert b["relative"] < 1e-12  # measured 1.3e-16
    assert b["drift"] < 1e-4 * b["energy_scale"]  # the trapezoid rule on dt = 0.01 s: 1.4e-5 J


def test_pendulum_energy_is_the_closed_form_and_constant():
    run = load_model("pendulum").simulate(t_end=5.0, rtol=1e-11, atol=1e-12, outputs="energy")
    v = run.values
    th, om = run.column("theta"), run.column("omega")
    E = 0.5 * (v["J"] + v["m"] * v["l"] ** 2) * om ** 2 + v["m"] * v["g"] * v["l"] * np.sin(th)
    # measured 1.8e-16 of m g l: the same formula
    assert np.max(np.abs(run.column("energy_total") - E)) < 1e-12 * v["m"] * v["g"] * v["l"]
    E0 = v["m"] * v["g"] * v["l"] * math.sin(-1.0)
    # measured 2.1e-11 of m g l at rtol 1e-11
    assert np.max(np.abs(run.column("energy_total") - E0)) < 2e-9 * v["m"] * v["g"] * v["l"]
    assert "power_in_gravity" not in run.output_names  # gravity is a potential, not power in


def test_double_pendulum_energy_from_its_states_and_conserved():
    run = load_model("double-pendulum").simulate(t_end=3.0, rtol=1e-11, atol=1e-13,
                                                 outputs="energy")
    v = run.values
    a1, a2 = run.column("link1_theta"), run.column("link2_theta")
    w1, w2 = np.gradient(a1, run.t, edge_order=2), np.gradient(a2, run.t, edge_order=2)
    l1, l2, m1, m2, g = v["l1"], v["l2"], v["m1"], v["m2"], v["g"]
    # by hand: centres at l1/2 u1 and l1 u1 + l2/2 u2, J about the centres
    V = m1 * g * l1 / 2 * np.sin(a1) + m2 * g * (l1 * np.sin(a1) + l2 / 2 * np.sin(a2))
    assert np.max(np.abs(run.column("energy_gravity") - V)) < 1e-12  # measured 8.9e-16 J
    vx2 = -l1 * np.sin(a1) * w1 - l2 / 2 * np.sin(a2) * w2
    vy2 = l1 * np.cos(a1) * w1 + l2 / 2 * np.cos(a2) * w2
    T = (0.5 * (m1 * (l1 / 2) ** 2 + v["J1"]) * w1 ** 2 + 0.5 * m2 * (vx2 ** 2 + vy2 ** 2)
         + 0.5 * v["J2"] * w2 ** 2)
    scale = np.max(run.column("energy_kinetic"))
    # the rates by finite differences on dt = 3 ms: measured 1.8e-4 of the peak
    assert np.max(np.abs(run.column("energy_kinetic") - T)[2:-2]) < 5e-4 * scale
    E = run.column("energy_total")
    assert np.max(np.abs(E - E[0])) < 1e-9 * scale  # measured 2.7e-11


def test_linkage_leg_energy_equals_the_kane_reference():
    run = load_model("linkage-leg").simulate("stance", params=3, outputs="energy")
    pr = ref.param_vector(3, "stance")
    E = ref.energy(*P.from_state(run.x, run.state_names), pr, "stance")
    scale = np.max(E["kinetic"])
    # measured 2.6e-16 and 1.3e-16 of the peak kinetic energy; the springs 8.1e-13 (the
    # integrated spring states against the reference's stretch from the positions, rtol 1e-10)
    assert np.max(np.abs(run.column("energy_kinetic") - E["kinetic"])) < 1e-12 * scale
    assert np.max(np.abs(run.column("energy_gravity") - E["gravity"])) < 1e-12 * scale
    springs = E["knee_spring"] + E["ground_spring"]
    assert np.max(np.abs(run.column("energy_elastic") - springs)) < 1e-10 * scale


def test_linkage_leg_step_balance_closes():
    run = load_model("linkage-leg").simulate("step", params=3, outputs="energy")
    b = balance(run)
    assert run.t_events["touchdown"].size and run.t_events["liftoff"].size
    assert b["peak"] > 100  # the ground damper at touchdown: about 1.7 kW
    assert b["relative"] < 1e-8  # measured 7.6e-16 of the peak power
    names = set(run.output_names)
    assert {"power_in_hip_motor", "power_dissipated_ground_cx",
            "power_dissipated_ground_cy"} <= names
    assert not any(n.startswith("power_in_") and "gravity" in n for n in names)


@pytest.mark.parametrize("name, kw", [
    ("fourbar", dict(t_end=2.0)),
    ("slider-crank", dict(t_end=1.0, overrides={"c_slide": 0.5})),
])
def test_mechanism_balance_closes(name, kw):
    run = load_model(name).simulate(outputs="energy", **kw)
    b = balance(run)
    assert b["peak"] > 1.0
    assert b["relative"] < 1e-8  # measured 4.9e-16 (fourbar), 4.2e-16 (slider-crank)
    # the energy's own rate agrees with the balance on the output grid (trapezoid rule)
    assert b["drift"] < 1e-3 * b["energy_scale"]  # measured 8.6e-5 J of 3.05 J, 4.8e-5 of 0.67
    if name == "slider-crank":  # the guide's friction is a point damper: dissipated, not power in
        diss = run.column("power_dissipated_friction")
        assert np.all(diss >= -1e-12) and np.max(diss) > 0
        assert "power_in_friction_ax" not in run.output_names


def test_energy_names_are_identifiers_everywhere():
    cm = load_model("slider-crank").compiled()
    names = energy_names(cm.output_names)
    assert names[:8] == ("energy_kinetic", "energy_gravity", "energy_elastic",
                         "energy_potential", "energy_total", "energy_rate", "power_in",
                         "power_dissipated")
    for n in names:
        check_identifier(n, "energy output")
