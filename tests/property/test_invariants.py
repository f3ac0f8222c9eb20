"""Property tests over randomly generated valid bond graphs (hypothesis).

For every graph: each bond gets exactly one causal stroke; the number of states
equals the integral-causality storage count plus the declared displacements;
and, at random states and parameters, power sums to zero at every junction and
passes unchanged through every TF/GY/MTF (1e-12 relative to the largest power).
"""

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bondgraph import (
    GY,
    MTF,
    TF,
    BondGraph,
    C,
    I,
    One,
    R,
    Se,
    Sf,
    Zero,
    assign_causality,
    derive_equations,
)
from bondgraph.errors import CausalityConflict, DerivationError


@st.composite
def graphs(draw):
    n = draw(st.integers(1, 6))
    kinds = [draw(st.sampled_from("01")) for _ in range(n)]
    g = BondGraph("random")
    g.param("theta0", 0.3)
    g.add(*[(Zero if k == "0" else One)(f"j{i}") for i, k in enumerate(kinds)])
    pcount = [0]

    def param(lo=0.5, hi=2.0):
        pcount[0] += 1
        return g.param(f"p{pcount[0]}", draw(st.floats(lo, hi)))

    nbonds = [0] * n
    modulated = []
    for i in range(1, n):
        parent = draw(st.integers(0, i - 1))
        how = draw(st.sampled_from(["bond", "TF", "GY", "MTF"]))
        a, b = (parent, i) if draw(st.booleans()) else (i, parent)
        if how == "bond":
            g.bond(f"j{a}", f"j{b}")
        else:
            name = f"t{i}"
            if how == "TF":
                g.add(TF(name, param()))
            elif how == "GY":
                g.add(GY(name, param()))
            else:
                g.add(MTF(name, f"2 + cos(theta)*{param()}"))
                modulated.append(name)
            g.bond(f"j{a}", name)
            g.bond(name, f"j{b}")
        nbonds[a] += 1
        nbonds[b] += 1
    storage = []
    for i in range(n):
        k = draw(st.integers(max(1, 2 - nbonds[i]), 3))
        for m in range(k):
            kind = draw(st.sampled_from("ICR"))
            name = f"{kind}{i}_{m}"
            if kind == "I":
                g.add(I(name, param(), form=draw(st.sampled_from(["flow", "momentum"]))))
                storage.append(name)
            elif kind == "C":
                g.add(C(name, compliance=param()))
                storage.append(name)
            else:
                g.add(R(name, param()))
            if draw(st.booleans()):
                g.bond(f"j{i}", name)
            else:
                g.bond(name, f"j{i}")
    ones = [i for i, k in enumerate(kinds) if k == "1"]
    zeros = [i for i, k in enumerate(kinds) if k == "0"]
    if ones and draw(st.booleans()):
        g.add(Se("se", param()))
        g.bond("se", f"j{draw(st.sampled_from(ones))}")
    if zeros and draw(st.booleans()):
        g.add(Sf("sf", param()))
        g.bond("sf", f"j{draw(st.sampled_from(zeros))}")
    # an integrated displacement (modulating the MTFs, if any)
    target = draw(st.sampled_from(storage)) if storage else None
    if modulated or (target and draw(st.booleans())):
        if target is None:
            g.add(I("Iextra", param()))
            g.bond(f"j{0}", "Iextra")
            target = "Iextra"
        g.displacement("theta", of=target)
    return g


def _power_balance(system, fg, rng):
    x = rng.uniform(-1.0, 1.0, system.n_states)
    p = np.array([system.param_defaults[nm] for nm in system.param_names])
    M = np.array(sp.lambdify([system.states, system.params], system.M, "numpy")(x, p), float)
    F = np.array(sp.lambdify([system.states, system.params], system.F, "numpy")(x, p), float).ravel()
    if system.n_states and np.linalg.cond(M) > 1e8:
        return None
    xdot = np.linalg.solve(M, F) if system.n_states else np.zeros(0)
    names = fg.bond_names
    ef = sp.lambdify(
        [system.states, system.rates, system.params],
        [[system.outputs[f"e_{nm}"], system.outputs[f"f_{nm}"]] for nm in names],
        "numpy",
    )
    vals = np.array(ef(x, xdot, p), float)
    P = vals[:, 0] * vals[:, 1]
    scale = max(1.0, np.max(np.abs(P)))
    for j, el in enumerate(fg.elements):
        inc = fg.incidence[j]
        if el.is_junction or el.is_two_port:
            net = sum(s * P[b] for b, s in inc)
            assert abs(net) <= 1e-12 * scale, f"{el.label}: net power {net} (scale {scale})"
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(graphs(), st.integers(0, 2**31 - 1))
def test_random_graph_invariants(g, seed):
    fg = g.freeze()
    try:
        c = assign_causality(fg)
        s = derive_equations(fg, c)
    except (CausalityConflict, DerivationError):
        assume(False)
        return
    # exactly one stroke per bond, at one of its two ends
    assert len(c.effort_in) == fg.n_bonds
    for b, (t, h) in enumerate(fg.bonds):
        assert c.effort_in[b] in (t, h)
    # every storage element is either integral or derivative, never both
    storage = [i for i, el in enumerate(fg.elements) if el.is_storage]
    assert sorted(c.integral + c.derivative) == storage
    # states: integral-causality storage plus displacements
    assert s.n_states == len(c.integral) + len(fg.displacements)
    _power_balance(s, fg, np.random.default_rng(seed))
