"""One evaluation of parameter defaults: a body mass derived from a density and the body's
dimensions is the same double through the mechanism (assembly), the compiled model (the
Python API), ``bondleg simulate`` and ``bondleg sweep``.

Reference: the closed forms ``m = rho w thick L`` and ``J = m L^2 / 12`` (a slender bar), in exact
rational arithmetic of the given decimals (:mod:`fractions`), rounded once. The numbers
are chosen where the two engines of before disagreed: sympy's evaluation of the crank's mass
(then used for the assembled state) differed from the kernel's by 1 ulp (3.5e-18 kg).
"""

from __future__ import annotations

import csv
from fractions import Fraction

from bondleg.cli import main
from bondleg.runtime import load_model
from mechanisms.model_file import load_model as load_mechanism

RHO, W, T, L = "2700", "0.01", "0.004", "0.15"

MODEL = f"""
name = "fourbar-density"
description = "the four-bar with its crank's mass from a density and its dimensions"
ground = {{ A = [0, 0], D = [0.30, 0] }}
joints = [
  {{ a = "ground.A", b = "crank.A" }},
  {{ a = "crank.B", b = "coupler.B" }},
  {{ a = "coupler.C", b = "rocker.C" }},
  {{ a = "rocker.D", b = "ground.D" }},
]
torques = [{{ name = "motor", joint = "A", torque = "2.0 - 0.5*crank_omega" }}]
outputs = {{ crank_mass = "crank_m", crank_inertia = "crank_J" }}

[parameters]
rho = {RHO}
w = {W}
thick = {T}
L = {L}

[bodies]
crank   = {{ mass = "rho * w * thick * L", inertia = "slender", points = {{ A = [0, 0], B = ["L", 0] }} }}
coupler = {{ mass = 1.0, inertia = "slender", points = {{ B = [0, 0], C = [0.35, 0] }} }}
rocker  = {{ mass = 0.8, inertia = "slender", points = {{ D = [0, 0], C = [0.25, 0] }} }}

[initial.default]
crank_theta = 0.0
crank_omega = 0.0
assembly = {{ C = "elbow-up" }}
"""


def _closed_form(rho=RHO):
    m = Fraction(rho) * Fraction(W) * Fraction(T) * Fraction(L)
    return float(m), float(m * Fraction(L) ** 2 / 12)


def test_a_derived_mass_is_one_double_everywhere(tmp_path):
    path = tmp_path / "fourbar_density.toml"
    path.write_text(MODEL)
    m_ref, J_ref = _closed_form()
    # the mechanism (its assembly and checks use these values)
    pv = load_mechanism(path).param_values()
    m, J = pv["crank_m"], pv["crank_J"]
    assert abs(m - m_ref) <= 2e-16 * m_ref and abs(J - J_ref) <= 4e-16 * J_ref
    # the Python API: the compiled model's parameter vector and a prepared run
    model = load_model(str(path))
    cm = model.compiled()
    jm, jJ = cm.param_index["crank_m"], cm.param_index["crank_J"]
    assert cm.params()[jm] == m and cm.params()[jJ] == J
    p = model.prepare(t_end=0.01)["p"]
    assert p[jm] == m and p[jJ] == J
    # bondleg simulate: the kernel's own output of the parameter, every row
    out = tmp_path / "run.csv"
    assert main(["simulate", "--model", str(path), "--t-end", "0.01", "--out", str(out)]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {float(r["crank_mass"]) for r in rows} == {m}
    assert {float(r["crank_inertia"]) for r in rows} == {J}
    # bondleg sweep over the density: the derived mass of every row, recomputed per run
    out = tmp_path / "sweep.csv"
    assert main(["sweep", "--model", str(path), "--vary", "rho=2600,2700,7850", "--t-end", "0.01",
                 "--out", str(out), "--no-parquet", "--quiet"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["0"] * 3
    mech = load_mechanism(path)
    for r in rows:
        rho = r["rho"]
        mine = mech.param_values({"rho": float(rho)})
        assert float(r["p.crank_m"]) == mine["crank_m"] == cm.params(rho=float(rho))[jm]
        assert float(r["p.crank_J"]) == mine["crank_J"] == cm.params(rho=float(rho))[jJ]
        m_ref, J_ref = _closed_form(rho)
        assert abs(mine["crank_m"] - m_ref) <= 2e-16 * m_ref
    assert float(rows[1]["p.crank_m"]) == m
