"""gaits on maps whose fixed points, multipliers and bifurcations are known in closed form.

Central differences are exact for quadratic and linear maps (up to rounding), so fixed points
and multipliers are checked to ~1e-10 there; the polar map is trigonometric (Richardson-refined
central differences, measured error < 1e-10; checked to 1e-8). Bifurcations are located to the
continuation's ``refine_tol``.
"""

import csv
import math

import numpy as np
import pytest

from gaits import (
    LEFT_DOMAIN,
    NO_CONVERGENCE,
    NOT_PERIODIC,
    OK,
    SINGULAR,
    STRIDE_FAILED,
    GaitError,
    Hold,
    ReturnMap,
    continuation,
    find_fixed_point,
    find_fixed_points,
    fixed_points_1d,
    floquet,
    stability_map,
    table_columns,
    write_table,
)
from tests.gaits import maps


def fold_map(mu=0.16, x0=0.6, **kw):
    return ReturnMap(maps.fold_stride, ("s", "x", "v"), [0.0, x0, 0.0], section={"v": 0.0},
                     ignore=("s",), param_names=("mu", "T"), params=[mu, 2.0],
                     messages=maps.FOLD_MESSAGES, stride_tol=1e-14, **kw)


class Counting:
    """A stride wrapper that records how many rows each call had."""

    def __init__(self, fn):
        self.fn, self.calls = fn, []

    def __call__(self, X, P):
        self.calls.append(X.shape[0])
        return self.fn(X, P)


# ---------------------------------------------------------------------------- fixed points
def test_fold_fixed_point_multiplier_period_and_advance():
    rm = fold_map(0.16)
    assert rm.reduced_names == ("x",)
    fp = find_fixed_point(rm)
    assert fp.ok and fp.status == OK and fp.message == ""
    assert abs(fp.value("x") - 0.4) < 1e-10  # xtol: the last Newton step was below 1e-10
    assert fp.value("v") == 0.0 and fp.value("s") == 0.0
    assert abs(fp.multipliers[0] - (1 - 2 * 0.4)) < 1e-10
    assert fp.stable and abs(fp.max_multiplier - 0.2) < 1e-10
    assert abs(fp.period - 2.0 * (1 + 0.16)) < 1e-9
    assert abs(fp.advance["s"] - 1.4) < 1e-9
    assert "x=0.4" in repr(fp) and "stable" in repr(fp)


def test_one_batch_call_of_2n_plus_1_strides_per_iteration():
    counter = Counting(maps.spiral_stride)
    rm = ReturnMap(counter, ("x", "y"), [0.0, 0.0], param_names=("rho", "theta", "cx", "cy"),
                   params=[0.6, 0.7, 0.3, -0.2], stride_tol=1e-14)
    P = np.array([[0.6, 0.7, 0.3, -0.2], [0.5, 1.1, -1.0, 2.0], [0.9, 0.2, 0.0, 0.5]])
    fps = find_fixed_points(rm, None, P)
    assert all(f.ok for f in fps)
    # every round evaluates (2 n + 1) = 5 strides for every unfinished row, in one call
    assert all(c % 5 == 0 for c in counter.calls)
    assert counter.calls[0] == 15
    for f, p in zip(fps, P):
        assert np.allclose(f.state, p[2:], atol=1e-12)
        mu = f.multipliers
        assert np.allclose(sorted(mu, key=lambda m: m.imag),
                           [p[0] * np.exp(-1j * p[1]), p[0] * np.exp(1j * p[1])], atol=1e-10)
        assert f.strides == 5 * (f.iterations + 1) + 5  # + the Richardson pass


def test_logistic_continuation_period_doubling_at_r_3():
    rm = ReturnMap(maps.logistic_stride, ("x",), [0.5], param_names=("r",), params=[2.5],
                   stride_tol=1e-14)
    c = continuation(rm, "r", np.linspace(2.55, 3.45, 10))
    assert all(p.ok for p in c.points)
    for r, p in zip(c.values, c.points):
        assert abs(p.value("x") - (1 - 1 / r)) < 1e-10
        assert abs(p.multipliers[0].real - (2 - r)) < 1e-9
    (e,) = c.events
    assert e.kind == "period-doubling"
    assert abs(e.value - 3.0) <= 1e-4 * 0.1 and abs(e.multiplier + 1) < 1e-4
    (lo, hi), = c.stable_ranges()
    assert lo == 2.55 and abs(hi - 3.0) <= 1e-5


def test_fold_continuation_finds_the_saddle_node_and_the_period_doubling():
    rm = fold_map()
    vals = np.linspace(-0.25, 1.35, 17)
    c = continuation(rm, "mu", vals)
    tol = 1e-4 * 0.1
    assert [p.ok for p in c.points] == [v > 0 for v in vals]
    kinds = [e.kind for e in c.events]
    assert kinds == ["saddle-node", "period-doubling"], c
    sn, pd = c.events
    assert abs(sn.value) <= tol and sn.bracket[1] <= 0 <= sn.bracket[0]
    assert abs(sn.multiplier - 1) < 0.02
    assert abs(pd.value - 1.0) <= tol
    (lo, hi), = c.stable_ranges()
    assert abs(lo) <= tol and abs(hi - 1) <= tol
    # failures keep their status and reason
    assert all(p.status in (NO_CONVERGENCE, SINGULAR) and p.message
               for p in c.points if not p.ok)
    assert "saddle-node" in repr(c)


def test_neimark_sacker_of_a_spiral():
    rm = ReturnMap(maps.spiral_stride, ("x", "y"), [0.0, 0.0],
                   param_names=("rho", "theta", "cx", "cy"), params=[0.8, 0.9, 0.1, 0.2])
    c = continuation(rm, "rho", np.linspace(0.8, 1.2, 5))
    (e,) = c.events
    assert e.kind == "neimark-sacker" and abs(e.value - 1.0) <= 1e-5
    assert [p.stable for p in c.points] == [True, True, False, False, False]


# ---------------------------------------------------------------------------- holds, conserved
def polar_map(**kw):
    return ReturnMap(maps.polar_stride, ("x", "y"), [0.3, 0.4], param_names=("a0", "a1"),
                     params=[0.5, 0.2], stride_tol=1e-14, **kw)


def test_hold_eliminates_a_coordinate_at_the_reference_value():
    rm = polar_map(hold=Hold("E", maps.radius2, "y"))
    assert rm.reduced_names == ("x",)
    X, st, msg = rm.assemble(np.array([[0.0], [0.3], [-0.4]]), rm.params)
    assert np.all(st == OK)
    assert np.allclose(X[:, 1], np.sqrt(0.25 - X[:, 0] ** 2), atol=1e-13, rtol=0)
    fp = find_fixed_point(rm)
    assert abs(fp.value("x")) < 1e-10 and abs(fp.value("y") - 0.5) < 1e-12
    assert abs(fp.multipliers[0] - (1 - 0.55)) < 1e-8  # 1 - a(0.5)
    assert fp.held == {"E": pytest.approx(0.25, abs=1e-15)}
    # a value no y reaches: left the domain, with the reason
    X, st, msg = rm.assemble(np.array([[0.7]]), rm.params)
    assert st[0] == LEFT_DOMAIN and "cannot hold `E`" in msg[0] and "`y`" in msg[0]


def _circle(X, P):
    return X[:, 2] ** 2 + X[:, 3] ** 2 - X[:, 0] ** 2


def _ray(X, P):
    return X[:, 3] * np.cos(X[:, 1]) - X[:, 2] * np.sin(X[:, 1])


def _shrink(X, P):
    """A stride that halves r and theta towards (1, 0.3): fixed point r = 1, theta = 0.3."""
    Xn = X.copy()
    Xn[:, 0] = 1.0 + 0.5 * (X[:, 0] - 1.0)
    Xn[:, 1] = 0.3 + 0.25 * (X[:, 1] - 0.3)
    Xn[:, 2], Xn[:, 3] = Xn[:, 0] * np.cos(Xn[:, 1]), Xn[:, 0] * np.sin(Xn[:, 1])
    return Xn, np.ones(X.shape[0]), np.zeros(X.shape[0], dtype=np.int64)


def test_coupled_holds_are_solved_together():
    """Two holds that share their coordinates (a circle of radius r and a ray at angle theta
    in (a, b)): the closed form a = r cos theta, b = r sin theta, met to 1e-12 in one assemble
    (one hold at a time would not converge: each moves the other's coordinate), and the
    multipliers of the map on (r, theta) are its own, 0.5 and 0.25."""
    free = (-math.inf, math.inf)
    holds = (Hold("circle", _circle, "a", value=0.0, bounds=free),
             Hold("ray", _ray, "b", value=0.0, bounds=free))
    rm = ReturnMap(_shrink, ("r", "theta", "a", "b"), [1.0, 0.3, 0.9, 0.2], hold=holds,
                   stride_tol=1e-14)
    Z = np.array([[1.0, 0.3], [2.0, 1.2], [0.5, -0.7]])
    X, st, msg = rm.assemble(Z, rm.params)
    assert np.all(st == OK), msg
    np.testing.assert_allclose(X[:, 2], Z[:, 0] * np.cos(Z[:, 1]), atol=1e-12, rtol=0)
    np.testing.assert_allclose(X[:, 3], Z[:, 0] * np.sin(Z[:, 1]), atol=1e-12, rtol=0)
    fp = find_fixed_point(rm, [1.4, 0.6])
    assert fp.ok and abs(fp.value("r") - 1.0) < 1e-10 and abs(fp.value("theta") - 0.3) < 1e-10
    np.testing.assert_allclose(np.sort(np.real(fp.multipliers)), [0.25, 0.5], atol=1e-8)
    # the line meets the circle at +-(cos 2.5, sin 2.5): neither with a, b > 0; both named
    rm2 = ReturnMap(_shrink, ("r", "theta", "a", "b"), [1.0, 0.3, 0.9, 0.2],
                    hold=(Hold("circle", _circle, "a", value=0.0, bounds=(0.0, math.inf)),
                          Hold("ray", _ray, "b", value=0.0, bounds=(0.0, math.inf))),
                    stride_tol=1e-14)
    X, st, msg = rm2.assemble(np.array([[1.0, 2.5]]), rm2.params)
    assert st[0] == LEFT_DOMAIN and "`circle`, `ray` together" in msg[0]


def test_analytic_jacobian_through_the_hold():
    fd = polar_map(hold=Hold("E", maps.radius2, "y"))
    an = polar_map(hold=Hold("E", maps.radius2, "y"), jacobian=maps.polar_jacobian)
    Z = np.array([[0.2], [-0.1], [0.35]])
    a = an.evaluate_with_jacobian(Z)
    f = fd.evaluate_with_jacobian(Z)
    assert np.all(a.ok) and a.strides == 3
    assert np.allclose(a.jacobian, f.jacobian, atol=1e-7)
    fp = find_fixed_point(an)
    assert abs(fp.multipliers[0] - 0.45) < 1e-12 and fp.strides == fp.iterations + 1


def test_conserved_quantity_gives_a_named_trivial_multiplier():
    def shear(**kw):
        return ReturnMap(maps.shear_stride, ("x", "y"), [0.9, 0.3], param_names=("a", "b"),
                         params=[0.6, 0.4], stride_tol=1e-14, **kw)
    fp = find_fixed_point(shear(conserved={"E": maps.second}))
    assert fp.ok, fp
    assert abs(fp.value("x") - fp.value("y")) < 1e-10  # a point of the family x = y
    triv = fp.floquet.trivial
    assert set(triv) == {"E"} and abs(triv["E"] - 1) < 1e-10
    assert np.allclose(fp.floquet.nontrivial, [0.4], atol=1e-10)
    assert fp.stable and abs(fp.max_multiplier - 0.4) < 1e-10
    assert "(trivial: E)" in repr(fp)
    # undeclared, the same map has a singular Newton matrix
    bad = find_fixed_point(shear())
    assert bad.status == SINGULAR and "conserved" in bad.message


def test_floquet_names_and_margin():
    J = np.diag([1.0, 0.3])
    f = floquet(J, conserved={"E": np.array([1.0, 0.0])})
    assert f.labels == ("E", "") and f.max_multiplier == pytest.approx(0.3) and f.stable
    g = floquet(np.diag([0.9, 1.0 - 1e-7]), margin=1e-6)
    assert not g.stable  # inside the unit circle by less than the margin
    h = floquet(np.diag([0.5, 1.3]), conserved={"E": np.array([0.0, 1.0])})
    assert h.labels == ("", "") and "not 1" in h.notes[0]


# ---------------------------------------------------------------------------- failures
def test_failures_are_statuses_with_reasons():
    rm = fold_map()
    fp = find_fixed_point(rm, guess=[20.0])
    assert fp.status == STRIDE_FAILED
    assert "initial guess" in fp.message and "x ran away" in fp.message and "status 7" in fp.message
    assert np.all(np.isnan(fp.state)) and "stride failed" in repr(fp)
    # the Newton step would leave the bounds
    out = find_fixed_point(fold_map(bounds={"x": (0.5, 2.0)}), guess=[0.9])
    assert out.status == LEFT_DOMAIN and "bounds of `x`" in out.message
    # beyond the fold: no fixed point
    none = find_fixed_point(fold_map(-0.1))
    assert none.status in (NO_CONVERGENCE, SINGULAR) and none.message


def test_non_finite_stride_with_status_zero_is_a_failure():
    def nan_stride(X, P):
        return X * np.nan, np.ones(X.shape[0]), np.zeros(X.shape[0], int)
    fp = find_fixed_point(ReturnMap(nan_stride, ("x",), [1.0]))
    assert fp.status == STRIDE_FAILED and "non-finite" in fp.message


@pytest.mark.parametrize("kw, match", [
    (dict(section={"w": 0.0}), "`section` names `w`"),
    (dict(ignore=("x",), section={"x": 0.0}), "both `section` and `ignore`"),
    (dict(hold=Hold("E", maps.radius2, "v"), section={"v": 0.0}), "both `section` and `hold`"),
    (dict(state_names=("a", "a", "b")), "repeats"),
    (dict(x_ref=[0.0, 1.0]), "2 values for 3 states"),
    (dict(bounds={"s": (0, 1)}, ignore=("s",)), "not a reduced coordinate"),
    (dict(section={"s": 0.0, "x": 0.0, "v": 0.0}), "no coordinates are left"),
    (dict(fd_step=0.7), "`fd_step`"),
])
def test_bad_map_definitions_name_the_problem(kw, match):
    args = dict(stride=maps.fold_stride, state_names=("s", "x", "v"), x_ref=[0.0, 0.5, 0.0])
    args.update(kw)
    with pytest.raises(GaitError, match=match):
        ReturnMap(**args)


def test_bad_calls_name_the_problem():
    rm = fold_map()
    with pytest.raises(GaitError, match="shape"):
        find_fixed_point(rm, guess=[0.1, 0.2])
    with pytest.raises(GaitError, match="parameter rows"):
        find_fixed_points(rm, None, np.zeros((2, 3)))
    with pytest.raises(GaitError, match="not a parameter"):
        continuation(rm, "nu", [0.1, 0.2])
    with pytest.raises(GaitError, match="strictly"):
        continuation(rm, "mu", [0.1, 0.3, 0.2])

    def wrong(X, P):
        return X[:, :2], np.ones(X.shape[0]), np.zeros(X.shape[0])
    with pytest.raises(GaitError, match="expected"):
        find_fixed_point(ReturnMap(wrong, ("s", "x", "v"), [0, 0.5, 0], section={"v": 0.0}))


# ---------------------------------------------------------------------------- 1-D scan
def test_all_fixed_points_of_a_1d_map_and_which_newton_found():
    rm = fold_map(0.16)
    fs = fixed_points_1d(rm, -1.0, 1.0, n=33)
    assert [round(p.value("x"), 12) for p in fs.points] == [-0.4, 0.4]
    assert [p.stable for p in fs.points] == [False, True]
    assert abs(fs.points[0].multipliers[0] - 1.8) < 1e-10
    assert fs.newton_index == 1 and "<- Newton" in repr(fs)
    # a pair closer than the scan spacing: reported, not hidden
    tight = fixed_points_1d(fold_map(0.0002, x0=0.3), -1.0, 1.0, n=64)
    assert tight.points == () and any("may lie between" in n for n in tight.notes)
    assert tight.newton.ok and tight.newton_index is None


# ---------------------------------------------------------------------------- tables
def test_csv_columns_and_round_trip(tmp_path):
    rm = fold_map()
    c = continuation(rm, "mu", [-0.1, 0.16, 0.49], refine=False)
    cols = table_columns(c)
    assert cols == ["mu", "status", "message", "fp.s", "fp.x", "fp.v", "period",
                    "max_multiplier", "stable", "advance.s", "multipliers", "iterations"]
    path = write_table(tmp_path / "fold.csv", c)
    rows = list(csv.DictReader(path.open()))
    assert [r["status"] for r in rows][1:] == ["0", "0"] and rows[0]["status"] != "0"
    assert rows[0]["fp.x"] == "" and rows[0]["message"] and rows[0]["stable"] == "0"
    assert float(rows[1]["fp.x"]) == c.points[1].value("x")  # 17 digits read back exactly
    assert float(rows[2]["mu"]) == 0.49 and rows[2]["stable"] == "1"
    assert float(rows[2]["max_multiplier"]) == c.points[2].max_multiplier
    assert float(rows[1]["advance.s"]) == pytest.approx(1.4, abs=1e-9)
    assert (path.stat().st_mode & 0o777) != 0o600


# ---------------------------------------------------------------------------- stability maps
def test_stability_map_cells_and_neighbour_passes():
    rm = fold_map()
    mus = np.array([-0.2, 0.1, 0.3, 0.6, 0.9, 1.2])
    Ts = np.array([1.0, 3.0])
    # every cell guessed on the unstable lower branch except one: the neighbour passes spread
    # the stable upper fixed point to every cell where it exists
    guess = np.full((12, 1), -0.6)
    guess[4] = 0.6
    sm = stability_map(rm, ("mu", mus), ("T", Ts), guess=guess)
    assert sm.shape == (6, 2) and sm.passes > 1
    assert np.array_equal(sm.stable, np.repeat(((mus > 0) & (mus < 1))[:, None], 2, axis=1))
    x = sm.state("x")
    good = (mus > 0) & (mus < 1)
    assert np.allclose(x[good], np.sqrt(mus[good])[:, None], atol=1e-12)
    assert np.allclose(sm.max_multiplier[good], np.abs(1 - 2 * np.sqrt(mus[good]))[:, None])
    assert np.allclose(sm.period[good], Ts[None, :] * (1 + mus[good][:, None]))
    assert np.all(sm.status[0] != 0)
    assert "2 passes" in repr(sm) or "passes" in repr(sm)


def test_stability_map_on_the_sweep_executors_is_identical():
    from reduction.executors import InProcessExecutor, ProcessExecutor

    rm = fold_map()
    args = (rm, ("mu", np.linspace(-0.1, 1.3, 8)), ("T", [1.0, 2.0]))
    serial = stability_map(*args)
    with InProcessExecutor() as ex:
        a = stability_map(*args, map=ex.map, chunk_size=3)
    with ProcessExecutor(2) as ex:
        b = stability_map(*args, map=ex.map, chunk_size=5)
    for other in (a, b):
        for p, q in zip(serial.points, other.points):
            assert p.status == q.status and p.message == q.message
            assert np.array_equal(p.state, q.state, equal_nan=True)
            assert np.array_equal(p.multipliers, q.multipliers, equal_nan=True)


def test_figure_outline_and_file(tmp_path):
    from gaits.plot import _outline, plot_stability_map

    mask = np.array([[1, 1, 0], [0, 1, 0]], dtype=bool)
    segs = _outline(mask, np.arange(4.0), np.arange(3.0))
    assert len(segs) == 8  # the perimeter of three cells in an L, in unit edges
    rm = fold_map()
    sm = stability_map(rm, ("mu", np.linspace(-0.1, 1.3, 8)), ("T", [1.0, 2.0, 3.0]))
    fig = plot_stability_map(sm, tmp_path / "map.png", x="mu", x_label="mu (-)",
                             y_label="T (s)")
    assert (tmp_path / "map.png").stat().st_size > 10_000
    ax = fig.axes[0]
    assert ax.get_xlabel() == "mu (-)" and ax.get_ylabel() == "T (s)"
    assert math.isclose(ax.get_xlim()[0], -0.2)


def test_a_fixed_point_of_the_map_that_is_no_orbit_is_reported():
    # a held coordinate that comes back on the other root: (x, y) -> (x / 2, -y); the held map
    # x -> x / 2 has the fixed point x = 0 (y = 0.5 from x^2 + y^2 = 0.25), the orbit flips y
    def flip(X, P):
        return X * np.array([0.5, -1.0]), np.ones(X.shape[0]), np.zeros(X.shape[0], int)

    rm = ReturnMap(flip, ("x", "y"), [0.3, 0.4], hold=Hold("E", maps.radius2, "y"),
                   stride_tol=1e-14)
    fp = find_fixed_point(rm)
    assert fp.status == NOT_PERIODIC and "`y` comes back as -0.5" in fp.message, fp
