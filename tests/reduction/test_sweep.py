"""Step 1, the element sweep, on tf_chain(): (m1 + m2 + n^2 m3) v' = F - k q - b v, n = 0.

Tolerances are stated per assertion; "exact" means bitwise equal.
"""

import math

import numpy as np
import pytest

from reduction import ReductionError, run_sweep

T = np.linspace(0.0, 5.0, 101)
X0 = [0.0, 0.0]
ELEMENTS = {"m1": ("m1",), "m2": ("m2",), "m3": ("m3",)}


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


def test_one_subset_equals_direct_simulate(chain_model):
    res = run_sweep(chain_model, None, X0, T, {"m2": "m2"}, test_states=["v_mass1", "q_spring"],
                    levels=[1], events=False)
    direct = chain_model.simulate(X0, T, p=chain_model.params(m2=0.0), events=False)
    assert np.array_equal(res.trajectories[1], direct.x)  # exact
    ref = chain_model.simulate(X0, T, events=False)
    assert np.array_equal(res.trajectories[0], ref.x)  # exact
    assert res.costs[1] == pytest.approx(float(np.sum((direct.x - ref.x) ** 2)), rel=1e-14)


def test_degrees_scale_cost(chain_model, sweep):
    deg = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], events=False,
                    unit="deg")
    assert deg.cost_unit == "deg^2"
    ok = sweep.success
    np.testing.assert_allclose(deg.costs[ok], (180 / math.pi) ** 2 * sweep.costs[ok], rtol=1e-12)


def test_outputs_in_chunks_match_states(chain_model, sweep):
    # e_spring = k q with k = 4: J on e_spring = 16 J on q, whatever the chunking
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_outputs=["e_spring"], events=False,
                    batch_size=3)
    ok = sweep.success
    assert np.array_equal(res.status, sweep.status)
    np.testing.assert_allclose(res.costs[ok], 16.0 * sweep.costs[ok], rtol=1e-9)


def test_terminal_event_common_grid(chain_model):
    # the run stops when q reaches 0.2: lighter legs get there first
    res = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"])
    ref = chain_model.simulate(X0, T)
    assert res.status[0] == 1
    assert res.t_end[0] == pytest.approx(ref.t_events["reach"][0], abs=1e-12)
    i = res.index(("m2", "m3"))
    run = chain_model.simulate(X0, T, p=chain_model.params(m2=0.0, m3=0.0))
    assert res.dt_end[i] == pytest.approx(run.t_reached - ref.t_reached, abs=1e-12)
    assert res.dt_end[i] < -0.05
    k = min(len(ref.t), len(run.t))
    assert res.n_common[i] == k
    J = float(np.sum((run.x[:k, 1] - ref.x[:k, 1]) ** 2))
    assert res.costs[i] == pytest.approx(J, rel=1e-12)
    mean = run_sweep(chain_model, None, X0, T, ELEMENTS, test_states=["q_spring"], cost="mean")
    assert mean.costs[i] == pytest.approx(J / k, rel=1e-12)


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
    batch = chain_model.simulate_batch

    def counting(*a, **k):
        calls.append(len(a[2]))
        return batch(*a, **k)

    monkeypatch.setattr(chain_model, "simulate_batch", counting)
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
