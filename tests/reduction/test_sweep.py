"""Step 1, the element sweep, on tf_chain(): (m1 + m2 + n^2 m3) v' = F - k q - b v, n = 0.

The reference is the closed form of the damped oscillator from rest (m = m1 + m2 of the kept
masses; m3 sits behind a TF of modulus 0)::

    q(t) = F/k (1 - e^(-a t) (cos(wd t) + a/wd sin(wd t))),   a = b / 2m,  wd = sqrt(k/m - a^2)

Tolerances are stated per assertion (at most ~100x the measured error); "exact" means bitwise
equal.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from reduction import ReductionError, run_sweep

T = np.linspace(0.0, 5.0, 101)
X0 = [0.0, 0.0]
ELEMENTS = {"m1": ("m1",), "m2": ("m2",), "m3": ("m3",)}


def q_closed_form(t, removed, F=1.0, k=4.0, b=0.4):
    """Spring deflection of tf_chain() (defaults m1 = 1, m2 = 0.3) with `removed` zeroed."""
    m = (0.0 if "m1" in removed else 1.0) + (0.0 if "m2" in removed else 0.3)
    a = b / (2 * m)
    wd = math.sqrt(k / m - a * a)
    return F / k * (1 - np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t)))


def first_reach(removed, level=0.2):
    """First time the closed-form q reaches `level` (grid, then Brent)."""
    tg = np.linspace(0.0, 5.0, 50001)
    j = int(np.argmax(q_closed_form(tg, removed) > level))
    return brentq(lambda t: float(q_closed_form(t, removed)) - level, tg[j - 1], tg[j], xtol=1e-15)


@pytest.fixture(scope="module")
def sweep(chain_model):
    return run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False)


def test_all_subsets_at_every_level(sweep):
    assert len(sweep.subsets) == 8
    assert sweep.subsets[0] == ()
    assert [len(c) for c in sweep.subsets] == [0, 1, 1, 1, 2, 2, 2, 3]
    assert sweep.levels == (0, 1, 2, 3)
    # levels searched independently: every successful level-2 subset is ranked
    assert set(sweep.ranking[2]) == {sweep.index(("m1", "m3")), sweep.index(("m2", "m3"))}
    assert "uniform step 0.05 s" in sweep.grid and "101 points" in sweep.grid


def test_irrelevant_mass_removed_first(sweep):
    # m3 sits behind a TF of modulus 0: M does not depend on it, so J = 0 exactly
    assert sweep.best_subset(1) == ("m3",)
    assert sweep.costs[sweep.index(("m3",))] == 0.0
    assert sweep.costs[0] == 0.0
    # removing m1 (1.0 kg) costs more than removing m2 (0.3 kg)
    assert sweep.costs[sweep.index(("m1",))] > sweep.costs[sweep.index(("m2",))] > 0.1
    assert sweep.best_subset(2) == ("m2", "m3")
    assert sweep.costs[sweep.index(("m2", "m3"))] == sweep.costs[sweep.index(("m2",))]


def test_singular_subset_reported_and_sweep_goes_on(sweep):
    i = sweep.index(("m2", "m1"))
    assert sweep.status[i] == -1
    assert "Singular mass matrix" in sweep.messages[i]
    assert sweep.retried[i] and sweep.methods[i] == "rosenbrock23"
    assert math.isinf(sweep.costs[i]) and not np.any(np.isnan(sweep.costs))
    assert i in [j for j, _ in sweep.excluded]
    assert i not in sweep.ranking[2]
    # all of level 3 is singular: no best, but a row that says so
    assert sweep.best[3] is None
    row3 = [r for r in sweep.to_rows() if r["level"] == 3][0]
    assert row3["removed"] is None and row3["cost"] is None
    # the rest succeeded with the first method
    ok = [j for j in range(8) if j not in (i, sweep.index(("m1", "m2", "m3")))]
    assert all(sweep.status[j] == 0 and sweep.methods[j] == "dopri5" for j in ok)


def test_rows_and_repr(sweep):
    rows = sweep.to_rows()
    assert [r["level"] for r in rows] == [0, 1, 2, 3]
    assert rows[1]["removed"] == ("m3",) and rows[1]["kept"] == ("m1", "m2")
    assert rows[1]["cost_unit"] == "1^2"
    assert len(sweep.to_rows(all_subsets=True)) == 8
    text = repr(sweep)
    assert "m2, m3" in text and "(all failed)" in text and "level" in text


def test_costs_trajectories_and_events_equal_closed_form(chain_model):
    """Every non-singular subset at rtol 1e-10: its trajectory, its cost and (events on) its
    reach time against the closed form."""
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False,
                    rtol=1e-10, atol=1e-12)
    q0 = q_closed_form(T, ())
    ok = [i for i in range(res.n_subsets) if res.status[i] >= 0]
    assert [res.subsets[i] for i in ok] == [(), ("m1",), ("m2",), ("m3",), ("m1", "m3"), ("m2", "m3")]
    for i in ok:
        z = res.subsets[i]
        q = q_closed_form(T, z)
        # measured 2.5e-11 (the deflection is up to 0.43)
        np.testing.assert_allclose(res.trajectories[i, :, 0], q, rtol=0, atol=2.5e-9, err_msg=z)
        J = float(np.sum((q - q0) ** 2))
        if J == 0.0:  # m3 alone: exactly the reference run
            assert res.costs[i] == 0.0 and np.array_equal(res.trajectories[i], res.trajectories[0])
        else:
            assert res.costs[i] == pytest.approx(J, rel=3e-8), z  # measured 2.8e-10
    ev = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], rtol=1e-10,
                   atol=1e-12)
    for i in ok:
        z = ev.subsets[i]
        assert ev.status[i] == 1
        assert ev.t_end[i] == pytest.approx(first_reach(z), abs=8e-10), z  # measured 7.7e-12 s
        assert ev.n_common[i] == min(np.searchsorted(T, first_reach(z), "right"),
                                     np.searchsorted(T, first_reach(()), "right"))


def test_one_subset_equals_direct_simulate(chain_model):
    res = run_sweep(chain_model, None, X0, T, {"m2": "m2"}, test_states=["v_mass1", "q_spring"],
                    levels=[1], events=False)
    direct = chain_model.simulate(X0, T, p=chain_model.params(m2=0.0), events=False)
    assert np.array_equal(res.trajectories[1], direct.x)  # exact
    ref = chain_model.simulate(X0, T, events=False)
    assert np.array_equal(res.trajectories[0], ref.x)  # exact
    assert res.costs[1] == pytest.approx(float(np.sum((direct.x - ref.x) ** 2)), rel=1e-15)  # 0


def test_degrees_scale_cost(chain_model, sweep):
    deg = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False,
                    unit="deg")
    assert deg.cost_unit == "deg^2"
    ok = sweep.success
    np.testing.assert_allclose(deg.costs[ok], (180 / math.pi) ** 2 * sweep.costs[ok], rtol=3e-14)  # 3.2e-16


def test_outputs_in_chunks_match_states(chain_model, sweep):
    # e_spring = k q with k = 4: J on e_spring = 16 J on q, whatever the chunking
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_outputs=["e_spring"], events=False,
                    batch_size=3)
    ok = sweep.success
    assert np.array_equal(res.status, sweep.status)
    np.testing.assert_allclose(res.costs[ok], 16.0 * sweep.costs[ok], rtol=1e-15)  # measured 0


def test_terminal_event_common_grid(chain_model):
    # the run stops when q reaches 0.2: lighter legs get there first
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"])
    ref = chain_model.simulate(X0, T)
    assert res.status[0] == 1
    assert res.t_end[0] == ref.t_events["reach"][0]  # exact: the same integrator
    i = res.index(("m2", "m3"))
    run = chain_model.simulate(X0, T, p=chain_model.params(m2=0.0, m3=0.0))
    assert res.dt_end[i] == run.t_reached - ref.t_reached  # exact
    assert res.dt_end[i] < -0.05
    k = min(len(ref.t), len(run.t))
    assert res.n_common[i] == k
    J = float(np.sum((run.x[:k, 1] - ref.x[:k, 1]) ** 2))
    assert res.costs[i] == pytest.approx(J, rel=1e-15)  # measured 0
    mean = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], cost="mean")
    assert mean.costs[i] == pytest.approx(J / k, rel=1e-15)


def test_sweep_never_compiles(chain_model, monkeypatch):
    import bondgraph
    import codegen
    import codegen.model

    def forbidden(*a, **k):
        raise AssertionError("run_sweep must not derive or compile")

    monkeypatch.setattr(codegen, "compile_model", forbidden)
    monkeypatch.setattr(codegen.model, "compile_model", forbidden)
    monkeypatch.setattr(bondgraph, "derive", forbidden)
    calls = []
    prepare = chain_model.prepare_batch

    def counting(*a, **k):
        b = prepare(*a, **k)
        run = b.run

        def counted(X0, P):
            calls.append(len(P))
            return run(X0, P)

        b.run = counted
        return b

    monkeypatch.setattr(chain_model, "prepare_batch", counting)
    seen = []
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False,
                    progress=lambda done, total: seen.append((done, total)))
    # one batch of all 8 subsets, one retry batch of the 2 singular ones
    assert calls == [8, 2]
    assert res.n_simulations == 10
    assert seen[-1] == (10, 10)


def test_argument_errors(chain_model):
    with pytest.raises(ReductionError, match="unknown parameter 'm4'.*its parameters are F, m1"):
        run_sweep(chain_model, None, X0, T, {"m4": "m4"}, test_states=["q_spring"])
    with pytest.raises(ReductionError, match="test_states"):
        run_sweep(chain_model, None, X0, T, ELEMENTS)
    with pytest.raises(ReductionError, match="levels"):
        run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], levels=[4])
    with pytest.raises(ReductionError, match="reference run"):
        run_sweep(chain_model, {"m1": 0.0, "m2": 0.0}, X0, T, {"m3": "m3"},
                  test_states=["q_spring"])
