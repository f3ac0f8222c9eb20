"""Step 2, the energy-trajectory ranking, on constructed power matrices with known answers.

Tolerances are at most ~100x the measured rounding error (in the comments).
"""

import numpy as np
import pytest

from reduction import ReductionError, activity_index, energy_trajectories, rank_by_energy, stages_of

T = np.linspace(0.0, 2.0, 201)


def random_power(rng, n=6):
    shapes = np.stack([np.sin((k + 1) * T + rng.uniform(0, 3)) * rng.uniform(0.1, 3)
                       for k in range(n)], axis=1)
    return shapes + 0.3 * rng.standard_normal((T.size, n))


def test_trapezoid_energy():
    P = np.c_[np.ones_like(T), T, -T]
    E = energy_trajectories(T, P)
    np.testing.assert_allclose(E[:, 0], T, atol=1e-14)  # measured 0; 4.4e-16 below
    np.testing.assert_allclose(E[:, 1], T ** 2 / 2, atol=1e-14)  # trapezoid exact for linear P
    np.testing.assert_allclose(E[:, 2], T ** 2 / 2, atol=1e-14)
    np.testing.assert_allclose(energy_trajectories(T, P, signed=True)[:, 2], -T ** 2 / 2, atol=1e-14)


def test_invariant_to_bond_order_and_scale(rng):
    P = random_power(rng)
    names = [f"b{j}" for j in range(P.shape[1])]
    base = rank_by_energy(T, P, names)
    perm = rng.permutation(P.shape[1])
    shuffled = rank_by_energy(T, P[:, perm], [names[j] for j in perm])
    for j, b in enumerate(shuffled.bonds):
        assert shuffled.importance[j] == pytest.approx(base.importance[names.index(b)], rel=5e-14)  # 5.6e-16
    assert shuffled.order == base.order
    assert shuffled.stage == base.stage
    scaled = rank_by_energy(T, 7.3e4 * P, names)
    np.testing.assert_allclose(scaled.importance, base.importance, rtol=1e-13)  # 1.1e-15
    assert scaled.order == base.order and scaled.stage == base.stage
    np.testing.assert_allclose(scaled.singular_values, 7.3e4 * base.singular_values, rtol=6e-13)  # 6.0e-15
    assert base.importance.max() == 1.0


def test_dominant_bond_ranks_first(rng):
    P = random_power(rng, 5)
    P[:, 3] *= 100.0
    rk = rank_by_energy(T, P, ["a", "b", "c", "d", "e"])
    assert rk.order[0] == "d"
    assert rk.importance[3] == 1.0
    assert rk.stage["d"] == 1 and rk.kept(1) == ("d",)
    assert all(rk.importance[j] < 0.2 for j in (0, 1, 2, 4))


def test_rank_one_energies_give_known_importance():
    # P_b = c_b g(t): E = G c^T is rank one, so I_b = s_1^2 |c_b| / |c|, normalised |c_b| / max|c|
    c = np.array([0.45, 1.0, 0.1, 0.9, 0.5])
    g = 1.0 + np.sin(3 * T) ** 2
    rk = rank_by_energy(T, g[:, None] * c[None, :], ["d", "a", "e", "b", "c"])
    np.testing.assert_allclose(rk.importance, c, rtol=4e-14)  # measured 4.4e-16
    assert rk.order == ("a", "b", "c", "d", "e")
    # ratios 1/0.9 = 1.11, 0.9/0.5 = 1.8, 0.5/0.45 = 1.11, 0.45/0.1 = 4.5
    assert [rk.stage[b] for b in rk.order] == [1, 1, 2, 2, 3]
    assert rk.boundaries == (0, 2, 4)
    assert rk.stages() == [("a", "b"), ("c", "d"), ("e",)]
    assert rk.kept(2) == ("a", "b", "c", "d") and rk.removed(2) == ("e",)
    np.testing.assert_allclose(rk.ratios, [1 / 0.9, 1.8, 0.5 / 0.45, 4.5], rtol=4e-14)  # 4.4e-16
    # a stricter cut-off merges stages, a looser one splits them
    assert rank_by_energy(T, g[:, None] * c[None, :], list("deabc"), r=5.0).n_stages == 1
    assert rank_by_energy(T, g[:, None] * c[None, :], list("deabc"), r=1.05).n_stages == 5


@pytest.mark.parametrize("values, r, stage, starts", [
    ([1.0, 0.9, 0.5, 0.45, 0.1, 0.0], 1.5, [1, 1, 2, 2, 3, 4], (0, 2, 4, 5)),
    ([3.0, 2.0], 1.5, [1, 1], (0,)),            # ratio exactly r: same stage
    ([3.0, 1.99], 1.5, [1, 2], (0, 1)),
    ([1.0, 0.0, 0.0], 1.5, [1, 2, 2], (0, 1)),  # 0/0 is not a new stage
    ([1.0], 1.5, [1], (0,)),
])
def test_stages_of(values, r, stage, starts):
    s, b = stages_of(values, r)
    assert list(s) == stage and b == starts


def test_stages_of_rejects_unsorted():
    with pytest.raises(ReductionError, match="decreasing"):
        stages_of([0.5, 1.0])


def test_select_bonds_and_signed(rng):
    P = random_power(rng, 4)
    names = ["w", "x", "y", "z"]
    sub = rank_by_energy(T, P, names, bonds=["z", "x"])
    direct = rank_by_energy(T, P[:, [3, 1]], ["z", "x"])
    np.testing.assert_allclose(sub.importance, direct.importance, rtol=1e-15)  # measured 0
    # a power that swings sign stores and returns energy: signed E stays small
    P2 = np.c_[np.ones_like(T), 2.0 * np.sin(2 * np.pi * T)]
    assert rank_by_energy(T, P2, ["steady", "swing"]).order[0] == "swing"
    assert rank_by_energy(T, P2, ["steady", "swing"], signed=True).order[0] == "steady"
    with pytest.raises(ReductionError, match="no bond"):
        rank_by_energy(T, P, names, bonds=["q"])


def test_activity_index():
    c = np.array([5.0, 3.0, 1.5, 0.5])
    P = np.ones((T.size, 4)) * c * np.where(np.arange(4) % 2, -1, 1)  # signs do not matter
    act = activity_index(T, P, ["a", "b", "c", "d"], threshold=0.8)
    np.testing.assert_allclose(act.activity, c * T[-1], rtol=4e-13)  # measured 4.4e-15
    np.testing.assert_allclose(act.index, c / c.sum(), rtol=4e-13)  # 2.4e-15
    assert act.order == ("a", "b", "c", "d")
    np.testing.assert_allclose(act.cumulative, np.cumsum(c) / c.sum(), rtol=4e-13)  # 2.0e-15
    assert act.kept_bonds == ("a", "b")          # 0.5 + 0.3 = 0.8 reaches 0.8
    assert act.kept(0.81) == ("a", "b", "c")
    assert act.kept(1.0) == ("a", "b", "c", "d")
    assert act.removed() == ("c", "d")
