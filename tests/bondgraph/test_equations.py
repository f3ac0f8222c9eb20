"""Derived equations against textbook forms and other tools' published test cases.

Every comparison is exact (``sympy.simplify(a - b) == 0``) unless a tolerance is stated.
"""

import numpy as np
import pytest
import sympy as sp

from bondgraph import GY, TF, BondGraph, C, I, One, R, Se, Sf, Zero, derive
from bondgraph.errors import DerivationError
from bondgraph.examples import msd, pendulum, r_loop, rlc, two_masses

S = lambda name: sp.Symbol(name, real=True)  # noqa: E731


def same(a, b) -> bool:
    return sp.simplify(sp.sympify(a) - sp.sympify(b)) == 0


def explicit(system):
    """xdot = M^-1 F (only for tests of small models)."""
    return sp.simplify(sp.Matrix(system.M).LUsolve(sp.Matrix(system.F)))


# --------------------------------------------------------------------------- textbook cases
def test_msd_textbook():
    s = derive(msd())
    F, m, k, b, v, q = (S(n) for n in ("F", "m", "k", "b", "v_mass", "q_spring"))
    assert s.state_names == ("v_mass", "q_spring")
    assert same(s.M[0, 0], m) and s.M[0, 1] == 0 and s.M[1, 1] == 1
    assert same(s.F[0], F - k * q - b * v)
    assert same(s.F[1], v)


def test_rlc_textbook():
    s = derive(rlc())
    V, L, Cc, Rr, i, q = (S(n) for n in ("V", "L", "C", "R", "v_inductor", "q_capacitor"))
    assert same(s.M[0, 0], L)
    assert same(s.F[0], V - Rr * i - q / Cc)  # L di/dt = V - R i - q/C
    assert same(s.F[1], i)  # dq/dt = i


def _momentum_graph(name):
    g = BondGraph(name)
    g.params({"F": 1.0, "r": 1.0, "i": 1.0, "c": 1.0, "d": 2.0, "v": 0.5})
    return g


def test_bondgraph02_basic_i_element():
    # bondgraph 0.2 tests/test_core.py: Se -> 1 -> {R, I}:  dp/dt = F - r p / i
    g = _momentum_graph("i")
    g.add(Se("f", "F"), One("j"), R("r", "r"), I("i", "i", form="momentum", state="p"))
    g.bond("f", "j"); g.bond("j", "r"); g.bond("j", "i")
    s = derive(g)
    F, r, i, p = S("F"), S("r"), S("i"), S("p")
    assert s.state_names == ("p",) and s.M[0, 0] == 1
    assert same(s.F[0], F - r * p / i)


def test_bondgraph02_basic_c_element():
    # Se -> 1 -> {R, C}:  dq/dt = (F - q/c) / r
    g = _momentum_graph("c")
    g.add(Se("F", "F"), One("j"), R("r", "r"), C("c", compliance="c", state="q"))
    g.bond("F", "j"); g.bond("j", "r"); g.bond("j", "c")
    s = derive(g)
    F, r, c, q = S("F"), S("r"), S("c"), S("q")
    assert same(s.F[0] / s.M[0, 0], (F - q / c) / r)


def test_bondgraph02_more_complex():
    # Se -> 1{I} -> 0{Sf} -> 1{C, R}:  dp = F - r v - r p/i - q/c,  dq = v + p/i
    g = _momentum_graph("complex")
    g.add(Se("F", "F"), One("j1"), I("i", "i", form="momentum", state="p"), Zero("j2"), One("j3"),
          C("c", compliance="c", state="q"), R("r", "r"), Sf("v", "v"))
    g.bond("F", "j1"); g.bond("j1", "i"); g.bond("j1", "j2"); g.bond("j2", "j3")
    g.bond("v", "j2"); g.bond("j3", "c"); g.bond("j3", "r")
    s = derive(g)
    F, r, i, c, q, p, v = (S(n) for n in ("F", "r", "i", "c", "q", "p", "v"))
    xd = explicit(s)
    assert same(xd[s.state_index["p"]], F - r * v - r * p / i - q / c)
    assert same(xd[s.state_index["q"]], v + p / i)


def test_bondgraph02_transformer_1():
    # Se -> 1{I} -> TF(d) -> 1{R}:  dp = F - r d^2 p / i
    g = _momentum_graph("tf1")
    g.add(Se("F", "F"), One("j1"), I("i", "i", form="momentum", state="p"), TF("TF", "d"), One("j2"), R("r", "r"))
    g.bond("F", "j1"); g.bond("j1", "i"); g.bond("j1", "TF"); g.bond("TF", "j2"); g.bond("j2", "r")
    s = derive(g)
    F, r, i, p, d = (S(n) for n in ("F", "r", "i", "p", "d"))
    assert same(s.F[0], F - r * d**2 * p / i)


def test_bondgraph02_transformer_2():
    # Se -> 1{C} -> TF(d) -> 1{R}:  dq = (F - q/c) / (r d^2)
    g = _momentum_graph("tf2")
    g.add(Se("F", "F"), One("j1"), C("c", compliance="c", state="q"), TF("TF", "d"), One("j2"), R("r", "r"))
    g.bond("F", "j1"); g.bond("j1", "c"); g.bond("j1", "TF"); g.bond("TF", "j2"); g.bond("j2", "r")
    s = derive(g)
    F, r, c, q, d = (S(n) for n in ("F", "r", "c", "q", "d"))
    assert same(s.F[0] / s.M[0, 0], (F - q / c) / (r * d**2))


def _parallel_rlc():
    # BondGraphTools test/test_RLC.py: R, I, C (values 1) on one 0-junction
    g = BondGraph("parallel-rlc")
    g.params({"r": 1.0, "l": 1.0, "c": 1.0})
    g.add(R("R", "r"), I("L", "l"), C("C", compliance="c"), Zero("kvl"))
    for el in ("R", "L", "C"):
        g.bond("kvl", el)
    return g


def test_bondgraphtools_rlc_build():
    s = derive(_parallel_rlc())
    assert s.n_states == 2 and s.n_inputs == 0
    # closed form of the parallel RLC: C u' = -u/R - i_L, L i_L' = u
    xd = explicit(s)
    iL, q = S("v_L"), S("q_C")
    assert same(xd[0], q / (S("c") * S("l")))  # l di/dt = u = q/c
    assert same(sp.Matrix(s.M)[0, 0], S("l"))
    assert same(xd[1], -q / (S("c") * S("r")) - iL)


def test_bondgraphtools_rlc_build_and_drive():
    g = _parallel_rlc()
    u = g.input("u")
    g.add(Se("Se", u))
    g.bond("Se", "kvl")
    fg = g.freeze()
    assert fg.n_bonds == 4 and len(fg.inputs) == 1
    # the source now imposes the capacitor's voltage: derivative causality needs du/dt
    with pytest.raises(DerivationError, match=r"C 'C': in derivative causality its input depends on u"):
        derive(g)
    # with the drive given as a function of time the derivative exists: i_C = c d/dt sin(t)
    g2 = _parallel_rlc()
    g2.add(Se("Se", "sin(t)"))
    g2.bond("Se", "kvl")
    s = derive(g2)
    assert s.state_names == ("v_L",) and s.dependent == ("C",)
    cap_bond = next(b for b in s.bonds if b["head"] == "C")
    assert same(s.outputs[f"f_{cap_bond['name']}"], S("c") * sp.cos(S("t")))


# --------------------------------------------------------------------------- derivative causality
def test_two_masses_effective_mass():
    s = derive(two_masses())
    assert s.dependent == ("mass2",)
    assert same(s.M[0, 0], S("m1") + S("m2"))
    assert same(s.F[0], S("F"))
    # with m2 = 0 the system stays regular and is the single mass
    M0 = s.M.subs(S("m2"), 0)
    assert same(M0[0, 0], S("m1"))
    assert not any(sp.sympify(e).has(sp.zoo, sp.nan) for e in M0)


def test_no_parameter_in_any_denominator_of_dependent_masses():
    s = derive(two_masses())
    for expr in list(s.M) + list(s.F):
        for pw in sp.preorder_traversal(expr):
            if isinstance(pw, sp.Pow) and pw.exp.is_negative:
                raise AssertionError(f"denominator {pw} in {expr}")


# --------------------------------------------------------------------------- algebraic loop
def test_r_loop_closed_form():
    s = derive(r_loop())
    F, r1, r2, r3, c, q = (S(n) for n in ("F", "r1", "r2", "r3", "c", "q_cap"))
    expected = (F * r2 / (r1 + r2) - q / c) / (r3 + r1 * r2 / (r1 + r2))
    assert same(s.F[0] / s.M[0, 0], expected)
    assert len(s.loops) == 1


# --------------------------------------------------------------------------- pendulum
def test_pendulum_linearised_eigenvalues():
    s = derive(pendulum())
    vals = s.param_defaults
    p = {sp.Symbol(k, real=True): v for k, v in vals.items()}
    f = sp.Matrix(s.M).LUsolve(sp.Matrix(s.F))
    x = sp.Matrix(s.states)
    A = f.jacobian(x).subs(p).subs({S("omega"): 0, S("theta"): -sp.pi / 2})
    ev = np.linalg.eigvals(np.array(A, dtype=float))
    w = np.sqrt(vals["g"] / vals["l"])
    assert np.allclose(sorted(ev.imag), [-w, w], atol=1e-10, rtol=0)
    assert np.allclose(ev.real, 0, atol=1e-10)


def test_pendulum_energy_conserved():
    from scipy.integrate import solve_ivp

    s = derive(pendulum())
    pv = [s.param_defaults[n] for n in s.param_names]
    fM = sp.lambdify([s.states, s.params], s.M, "numpy")
    fF = sp.lambdify([s.states, s.params], s.F, "numpy")

    def rhs(t, x):
        return np.linalg.solve(np.array(fM(x, pv), float), np.array(fF(x, pv), float).ravel())

    m, l, g, J = (s.param_defaults[k] for k in ("m", "l", "g", "J"))

    def energy(x):
        w, th = x
        return 0.5 * (J + m * l * l) * w * w + m * g * l * np.sin(th)

    x0 = [0.0, -np.pi / 2 + 1.0]
    sol = solve_ivp(rhs, (0, 10), x0, rtol=1e-10, atol=1e-12, dense_output=False, max_step=0.05)
    E = np.array([energy(x) for x in sol.y.T])
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-8


# --------------------------------------------------------------------------- gyrators, momentum/flow forms agree
def test_gyrator_dc_motor():
    # Se(V) -> 1{R, L} -> GY(k) -> 1{J, b}:  L i' = V - R i - k w,  J w' = k i - b w
    g = BondGraph("motor")
    g.params({"V": 1.0, "Ra": 1.0, "La": 0.1, "k": 0.5, "J": 0.01, "b": 0.1})
    g.add(Se("V", "V"), One("ia"), R("Ra", "Ra"), I("La", "La"), GY("gy", "k"), One("w"), I("J", "J"), R("b", "b"))
    g.bond("V", "ia"); g.bond("ia", "Ra"); g.bond("ia", "La"); g.bond("ia", "gy"); g.bond("gy", "w")
    g.bond("w", "J"); g.bond("w", "b")
    s = derive(g)
    V, Ra, La, k, J, b, i, w = (S(n) for n in ("V", "Ra", "La", "k", "J", "b", "v_La", "v_J"))
    xd = explicit(s)
    assert same(xd[0], (V - Ra * i - k * w) / La)
    assert same(xd[1], (k * i - b * w) / J)


# --------------------------------------------------------------------------- nonlinear laws
def test_nonlinear_spring_and_damper_laws():
    # Se -> 1{I, C(e = k q^3), R(e = b f |f|)}:  m v' = F - k q^3 - b v |v|,  q' = v
    g = BondGraph("duffing")
    g.params({"F": 1.0, "m": 1.0, "k": 2.0, "b": 0.3})
    g.add(Se("F", "F"), One("v"), I("mass", "m"), C("spring", law="k*q**3"), R("damper", law="b*f*Abs(f)"))
    g.bond("F", "v"); g.bond("v", "mass"); g.bond("v", "spring"); g.bond("v", "damper")
    s = derive(g)
    F, m, k, b, v, q = (S(n) for n in ("F", "m", "k", "b", "v_mass", "q_spring"))
    assert same(s.M[0, 0], m)
    assert same(s.F[0], F - k * q**3 - b * v * sp.Abs(v))
    assert same(s.F[1], v)


def test_resistor_law_inverted_when_causality_needs_it():
    # Se -> 1{R(e = r f^3), C}: the R must give its flow: f = (e/r)^(1/3), so dq/dt = ((F - q/c)/r)^(1/3)
    g = BondGraph("cubic-r")
    g.params({"F": 1.0, "r": 2.0, "c": 1.0})
    g.add(Se("F", "F"), One("j"), R("R", law="r*f**3"), C("C", compliance="c", state="q"))
    g.bond("F", "j"); g.bond("j", "R"); g.bond("j", "C")
    # a law with three complex roots has no unique real inverse: a clear error, not a guess
    with pytest.raises(DerivationError, match=r"R 'R': causality needs the inverse of its law"):
        derive(g)
    g2 = BondGraph("lin-r")
    g2.params({"F": 1.0, "r": 2.0, "c": 1.0})
    g2.add(Se("F", "F"), One("j"), R("R", conductance_law="e/r"), C("C", compliance="c", state="q"))
    g2.bond("F", "j"); g2.bond("j", "R"); g2.bond("j", "C")
    s = derive(g2)
    assert same(s.F[0], (S("F") - S("q") / S("c")) / S("r"))


def test_modulated_source_driven_by_time_and_state():
    # Se = A sin(w t) - kfb * v (state feedback through flow_of) on a mass: m v' = A sin(w t) - kfb v
    g = BondGraph("driven")
    g.params({"A": 1.0, "w": 2.0, "kfb": 0.5, "m": 1.0})
    g.add(I("mass", "m"))
    v = g.flow_of("mass")
    g.add(Se("drive", sp.Symbol("A", real=True) * sp.sin(sp.Symbol("w", real=True) * S("t"))
             - sp.Symbol("kfb", real=True) * v), One("j"))
    g.bond("drive", "j"); g.bond("j", "mass")
    s = derive(g)
    assert same(s.F[0], S("A") * sp.sin(S("w") * S("t")) - S("kfb") * S("v_mass"))
