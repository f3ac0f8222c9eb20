"""The reduced graph: cut bonds, dropped elements, merged junctions; it derives and simulates."""

import numpy as np
import pytest
import sympy as sp

from bondgraph import derive
from bondgraph.examples import msd, pendulum
from codegen import compile_model
from reduction import (
    ReductionError,
    activity_index,
    copy_graph,
    plan_reduction,
    power_matrix,
    rank_by_energy,
    reduce_graph,
)

from .graphs import coupled_pair, tf_chain

S = lambda name: sp.Symbol(name, real=True)  # noqa: E731
T = np.linspace(0.0, 4.0, 201)


def test_copy_derives_the_same_equations():
    for build in (tf_chain, coupled_pair, pendulum):
        a, b = derive(build()), derive(copy_graph(build()))
        assert a.state_names == b.state_names and a.param_names == b.param_names
        assert sp.simplify(a.M - b.M) == sp.zeros(*a.M.shape)
        assert sp.simplify(a.F - b.F) == sp.zeros(*a.F.shape)
        assert [x["name"] for x in a.bonds] == [x["name"] for x in b.bonds]


def test_original_unchanged_and_unknown_bond():
    g = coupled_pair()
    before = (dict(g.elements), g.bonds)
    reduce_graph(g, ["coupling"], zero="effort")
    assert (dict(g.elements), g.bonds) == before
    with pytest.raises(ReductionError, match="no bond 'coupler'.*did you mean 'coupling'"):
        reduce_graph(g, ["coupler"])
    with pytest.raises(ReductionError, match="'effort' or 'flow'"):
        reduce_graph(g, ["coupling"], zero="pressure")


def test_two_port_chain_is_cut_through():
    # removing the lever's input: the lever, the junction behind it and m3 all go
    g, plan = reduce_graph(tf_chain(), ["lever_in"], return_plan=True)
    assert set(plan.dropped) == {"lever", "v3", "mass3"}
    assert set(g.elements) == {"force", "v", "mass1", "mass2", "spring", "damper"}
    s = derive(g)
    assert sp.simplify(s.M[0, 0] - S("m1") - S("m2")) == 0
    assert "m3" in s.param_names  # parameters are kept: the vector layout does not change


def test_neutral_rule_on_zero_junction_merges_it():
    # deleting the spring's bond from c0 leaves v1 -> c0 -> v2: merged, the masses move as one
    g, plan = reduce_graph(coupled_pair(), ["coupling"], return_plan=True)
    assert plan.merged == (("c0", "link1", "link2", "link1"),)
    assert ("v1", "v2", "link1") in [(b.tail, b.head, b.name) for b in g.bonds]
    s = derive(g)
    assert s.state_names == ("v_mass1", "q_spring1", "q_spring2")
    assert sp.simplify(s.M[0, 0] - S("m1") - S("m2")) == 0


def test_displacement_junction_is_kept():
    # the pendulum's rod inertia goes; w carries the displacement theta and stays
    g, plan = reduce_graph(pendulum(), ["rod"], return_plan=True)
    assert "w" in g.elements and "rod" not in g.elements
    s = derive(g)
    assert "theta" in s.state_names


def test_negligible_coupling_dropped_and_simulates(pair_system, pair_model):
    """Weak coupling spring kc = 1e-4: its bond carries almost no power.

    Zero effort at both ends (the kc -> 0 limit) decouples the oscillators:
    m1 v1' = F - k1 q1 and m2 v2' = -k2 q2.
    """
    x0 = np.zeros(pair_model.n_states)
    full = pair_model.simulate(x0, T, outputs=True, rtol=1e-10, atol=1e-12)
    assert full.success
    t, P, names = power_matrix(full, pair_system)
    assert names == ("force", "mass1", "spring1", "link1", "coupling", "link2", "mass2", "spring2")
    e = full.y[:, list(full.output_names).index("e_coupling")]
    f = full.y[:, list(full.output_names).index("f_coupling")]
    np.testing.assert_allclose(P[:, names.index("coupling")], e * f, rtol=1e-15, atol=1e-300)  # 0
    rk = rank_by_energy(t, P, names)
    # stages (r = 1.5): {force, spring1} (I >= 0.99), {mass1} (I = 0.50), then I < 1e-4
    assert set(rk.kept(1)) == {"force", "spring1"}
    assert set(rk.kept(2)) == {"force", "spring1", "mass1"}
    assert rk.sorted_importance[3] < 1e-4 and "coupling" in rk.removed(2)
    assert set(activity_index(t, P, names, threshold=0.99).kept_bonds) == set(rk.kept(2))

    g, plan = reduce_graph(coupled_pair(), ["coupling"], zero="effort", return_plan=True)
    assert "coupling" in plan.cut and "c0" in plan.dropped
    assert "coupling" not in g.elements and "c0" not in g.elements
    assert {b.name for b in g.bonds} == {"force", "mass1", "spring1", "mass2", "spring2"}
    s = derive(g)
    assert s.state_names == ("v_mass1", "q_spring1", "v_mass2", "q_spring2")
    red = compile_model(s)
    res = red.simulate(np.zeros(4), T, rtol=1e-10, atol=1e-12)
    assert res.success and len(res.t) == T.size
    # mass 1: the undamped oscillator m1 v' = F - k1 q, q(0) = 0: q = F/k1 (1 - cos(w t))
    w = np.sqrt(4.0 / 1.0)
    np.testing.assert_allclose(res.x[:, 1], 0.25 * (1 - np.cos(w * T)), atol=4e-9)  # 4.3e-11
    # and the full model within the coupling's effect (kc/k1 ~ 2.5e-5 of the motion)
    fi = pair_model.state_index
    # (a physical size, not a numerical error: 2.1e-5 and 7.1e-6 seen)
    assert 5e-6 < np.max(np.abs(res.x[:, 1] - full.x[:, fi["q_spring1"]])) < 1e-4
    assert 1e-6 < np.max(np.abs(full.x[:, fi["q_spring2"]])) < 1e-4
    np.testing.assert_array_equal(res.x[:, 2:], 0.0)  # decoupled: mass 2 never moves


def test_removing_low_stage_bonds_leaves_the_driven_oscillator():
    # the stage-1 bonds of the weakly coupled pair are the driven oscillator's
    g, plan = reduce_graph(coupled_pair(), ["link1", "coupling", "link2", "mass2", "spring2"],
                           return_plan=True)
    assert set(g.elements) == {"force", "v1", "mass1", "spring1"}
    s = derive(g)
    assert s.state_names == ("v_mass1", "q_spring1")
    assert sp.simplify(s.F[0] - (S("F") - S("k1") * S("q_spring1"))) == 0


def test_plan_matches_reduction():
    plan = plan_reduction(msd(), "damper")
    assert plan.cut == ("damper",) and plan.dropped == ("damper",)
    assert "damper" in repr(plan)
