"""Repeated CompiledModel.simulate calls (codegen._call.CallPlan): same bits as the driver,
owned results, and the checks that protect users kept (shapes, non-finite parameters,
t_eval) on the fast path too."""

import copy
import pickle
import threading

import numpy as np
import pytest

from codegen import compile_model, integrators
from codegen.errors import CodegenError
from codegen.results import SimulationResult
from tests.codegen import systems as S


@pytest.fixture(scope="module")
def dp():
    return compile_model(S.double_pendulum())


@pytest.fixture(scope="module")
def ball():
    return compile_model(S.bouncing_ball())


def test_repeated_calls_equal_the_driver(dp):
    """Arrays changed in place, grids of other lengths, outputs on and off: every call
    equals a prepared run of the driver bit for bit."""
    x0 = np.array([1.2, -0.4, 0.0, 0.3])
    p = dp.default_params()
    for k, n_t in enumerate((2, 5, 2, 11, 2)):
        x0[0] = 1.2 + 0.05 * k  # the same arrays, new values
        p[0] = 1.0 + 0.1 * k
        te = np.linspace(0.0, 0.05, n_t)
        outputs = bool(k % 2)
        r = dp.simulate(x0, te, p, outputs=outputs)
        run = dp.prepare_run(te, p.copy(), outputs=outputs)
        assert run.run_into(x0, p) == 0
        np.testing.assert_array_equal(r.x, run.x)
        np.testing.assert_array_equal(r.x_final, run.x[-1])
        assert r.status == 0 and r.n_rhs == int(run.info[2])
        assert (r.y is not None) == outputs
        if outputs:
            np.testing.assert_array_equal(r.y, run.y)
        np.testing.assert_array_equal(r.t, te)
        assert r.t is not te and not np.shares_memory(r.t, te)


def test_results_own_their_arrays(dp):
    x0, te = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01])
    a = dp.simulate(x0, te)
    keep = a.x.copy(), a.x_final.copy(), a.t.copy()
    b = dp.simulate(x0 * 0.5, te)
    np.testing.assert_array_equal(a.x, keep[0])
    np.testing.assert_array_equal(a.x_final, keep[1])
    assert not np.shares_memory(a.x, b.x) and not np.shares_memory(a.x_final, b.x_final)
    te[1] = 0.02  # the caller's grid changed afterwards: the result keeps its own
    np.testing.assert_array_equal(a.t, keep[2])


def test_free_fall_closed_form_on_repeated_calls(ball):
    """The bouncing ball before its first impact: h0 - g t^2 / 2 (a closed form), through
    the same x0 array changed in place between calls."""
    te = np.linspace(0.0, 0.3, 7)
    x0 = np.array([1.0, 0.0])
    for h0 in (1.0, 2.0, 4.0):
        x0[0] = h0
        r = ball.simulate(x0, te, rtol=1e-10, atol=1e-12)
        assert r.status == 0
        np.testing.assert_allclose(r.x[:, 0], h0 - 9.81 * te**2 / 2, rtol=0, atol=1e-9)


@pytest.mark.parametrize("bad, match", [
    (np.nan, r"parameter `m1` = nan of model .* is not finite"),
    (np.inf, r"parameter `m1` = inf"),
])
def test_nonfinite_parameter_named_on_the_fast_path(dp, bad, match):
    x0, te = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01])
    p = dp.default_params()
    dp.simulate(x0, te, p)  # the plan of these options exists
    p[0] = bad
    with pytest.raises(CodegenError, match=match):
        dp.simulate(x0, te, p)
    p[dp.param_names.index("g")] = -np.inf
    with pytest.raises(CodegenError, match=r"parameters `m1` = .*, `g` = -inf .* are not finite"):
        dp.simulate(x0, te, list(p))  # the general path says the same


def test_shapes_and_grids_checked_on_the_fast_path(dp):
    x0, te, p = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01]), dp.default_params()
    dp.simulate(x0, te, p)
    with pytest.raises(CodegenError, match=r"`x0` has 3 entries; the model has 4 states"):
        dp.simulate(x0[:3], te, p)
    with pytest.raises(CodegenError, match=r"`p` has 6 entries; the model has 7 parameters"):
        dp.simulate(x0, te, p[:6])
    with pytest.raises(CodegenError, match="strictly increasing"):
        dp.simulate(x0, np.array([0.01, 0.0]), p)
    with pytest.raises(CodegenError, match="non-finite"):
        dp.simulate(x0, np.array([0.0, np.nan]), p)
    with pytest.raises(CodegenError, match="strictly increasing"):
        dp.simulate(x0, np.array([0.0, 0.0]), p)
    grid = np.linspace(0.0, 0.01, 11)  # a longer grid passed once, then spoiled in place
    dp.simulate(x0, grid, p)
    grid[5] = grid[4]
    with pytest.raises(CodegenError, match=r"t_eval\[4\] = .* >= t_eval\[5\]"):
        dp.simulate(x0, grid, p)
    grid[5] = np.inf
    with pytest.raises(CodegenError, match="non-finite"):
        dp.simulate(x0, grid, p)
    with pytest.raises(CodegenError, match="non-empty"):
        dp.simulate(x0, np.empty(0), p)


def test_other_layouts_take_the_checked_path_without_compiling_again(dp):
    """Read-only, strided, integer and list arguments give the same run, and the driver
    keeps its one compiled signature (a read-only array would type differently)."""
    x0, te, p = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01]), dp.default_params()
    want = dp.simulate(x0, te, p).x
    ro = x0.copy()
    ro.flags.writeable = False
    te_ro = te.copy()
    te_ro.flags.writeable = False
    strided = np.repeat(x0, 2)[::2]
    n_sigs = len(integrators.READY["integrate"].signatures)
    for args in ((ro, te_ro, p), (strided, te, tuple(p)), (list(x0), [0, 0.01], None)):
        np.testing.assert_array_equal(dp.simulate(*args).x, want)
    assert len(integrators.READY["integrate"].signatures) == n_sigs


def test_events_and_options_after_a_plain_plan():
    """A terminal event, events off and other tolerances each get their own plan; a run
    that ends at an event goes through the general decoding (the impact time of a ball
    dropped from 1 m, sqrt(2 h / g), is the closed form)."""
    ball = compile_model(S.bouncing_ball(), events={"ground": {"expr": "h", "terminal": True,
                                                               "direction": -1}})
    te = np.linspace(0.0, 2.0, 21)
    plain = ball.simulate([1.0, 0.0], te, events=False, rtol=1e-10, atol=1e-12)
    assert plain.status == 0 and plain.t_events == {"ground": plain.t_events["ground"]}
    assert plain.t_events["ground"].size == 0
    for _ in range(2):
        hit = ball.simulate([1.0, 0.0], te, rtol=1e-10, atol=1e-12)
        assert hit.status == 1, hit.message
        np.testing.assert_allclose(hit.t_events["ground"], [np.sqrt(2 / 9.81)], rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(hit.t_reached, np.sqrt(2 / 9.81), rtol=0, atol=1e-9)
    again = ball.simulate([1.0, 0.0], te, events=False, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(again.x, plain.x)
    capped = ball.simulate([1.0, 0.0], te, events=False, rtol=1e-10, atol=1e-12, max_steps=2)
    assert capped.status == -3 and capped.n_steps == 2, capped.message
    assert ball.simulate([1.0, 0.0], te, events=False, rtol=1e-10, atol=1e-12).status == 0


def test_threads_get_their_own_buffers(dp):
    te = np.linspace(0.0, 0.2, 5)
    starts = [np.array([0.2 * k, -0.1, 0.0, 0.3]) for k in range(8)]
    want = [dp.simulate(x, te).x for x in starts]
    got = [[None] * len(starts) for _ in range(2)]

    def work(j):
        for _ in range(50):
            for k, x in enumerate(starts):
                got[j][k] = dp.simulate(x, te).x

    threads = [threading.Thread(target=work, args=(j,)) for j in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for j in range(2):
        for k in range(len(starts)):
            np.testing.assert_array_equal(got[j][k], want[k])


def _plan(dp, te):
    """This thread's plan of the default options (made by the calls before)."""
    return next(pl for pl in dp._local.plans.values() if pl.ep is not None)


def test_plain_arguments_go_to_the_compiled_overload_others_to_the_dispatcher(dp):
    """Checked plain arrays take the driver's compiled overload directly (no type dispatch);
    an unaligned, read-only or strided one goes through numba's dispatcher, with the same
    bits as the dispatcher's own call of a prepared run."""
    x0, te, p = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.02]), dp.default_params()
    r1 = dp.simulate(x0, te, p)
    r2 = dp.simulate(x0, te, p)
    plan = _plan(dp, te)
    assert callable(plan.ep) and plan.ep is not plan.fn
    run = dp.prepare_run(te, p.copy())
    run.x0[:] = x0
    run.fn(*run.args)  # numba's dispatcher, as documented for PreparedRun.fn
    np.testing.assert_array_equal(r1.x, run.x)
    np.testing.assert_array_equal(r2.x, run.x)
    # a float64 vector at an odd byte offset: C-contiguous and writeable, but not aligned
    buf = np.zeros(4 * 8 + 1, dtype=np.uint8)
    odd = buf[1:].view(np.float64)
    odd[:] = x0
    assert not odd.flags.aligned and odd.flags.writeable and odd.flags.c_contiguous
    n_sigs = len(integrators.READY["integrate"].signatures)
    np.testing.assert_array_equal(dp.simulate(odd, te, p).x, run.x)
    assert len(integrators.READY["integrate"].signatures) == n_sigs  # copied, not retyped
    assert run.run_into(x0, p) == 0 and run.run_into(x0 * 0.5, p) == 0  # found, then direct
    np.testing.assert_array_equal(run.x, dp.simulate(x0 * 0.5, te, p).x)
    # without a compiled overload to call (entry_point found none), the dispatcher runs it
    plan.ep = False
    np.testing.assert_array_equal(dp.simulate(x0, te, p).x, r1.x)


_FIELDS = ("t", "x", "y", "status", "message", "t_events", "x_events", "n_rhs", "n_steps",
           "n_rejected", "n_jac", "t_reached", "state_names", "output_names", "status_detail",
           "mode", "mode_names", "transitions", "t_sections", "x_sections", "x_final",
           "final_mode")


def _same(a, b):
    """Field by field, bit for bit (arrays by value, shape and dtype; dicts entry by entry)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    else:
        assert type(a) is type(b) and a == b


@pytest.mark.parametrize("n_t, outputs", [(2, False), (2, True), (21, False)])
def test_fast_result_equals_the_general_decoding(dp, n_t, outputs):
    """The result of the fast path (its lazily made fields included) equals, field by field
    and bit for bit, the general decoding of the same run through numba's dispatcher
    (PreparedRun.result, which decodes every field from the driver's buffers)."""
    x0, p = np.array([1.2, -0.4, 0.0, 0.3]), dp.default_params()
    te = np.linspace(0.0, 0.05, n_t)
    for _ in range(3):  # the plan, the overload found, then the fused checks only
        r = dp.simulate(x0, te, p, outputs=outputs)
    assert type(r).__name__ == "PlainSuccess" and isinstance(r, SimulationResult)
    run = dp.prepare_run(te, p.copy(), outputs=outputs)
    run.x0[:] = x0
    run.fn(*run.args)
    ref = run.result()
    assert type(ref) is SimulationResult
    for name in _FIELDS:
        _same(getattr(r, name), getattr(ref, name))
    assert repr(r) == repr(ref)


def test_lazy_fields_are_fresh_assignable_and_survive_copies(dp):
    x0, te = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01])
    a, b = dp.simulate(x0, te), dp.simulate(x0, te)
    assert a.mode is not b.mode and a.t_events is not b.t_events
    a.mode[0] = 7  # writeable and a's own
    assert b.mode.tolist() == [0, 0] and a.mode.tolist() == [7, 0]
    a.t_events["extra"] = np.ones(1)
    assert "extra" not in b.t_events and "extra" not in dp.simulate(x0, te).t_events
    b.transitions = ("set",)
    b.mode = np.array([3, 4])
    assert b.transitions == ("set",) and b.mode.tolist() == [3, 4]
    for c in (pickle.loads(pickle.dumps(a)), copy.copy(a), copy.deepcopy(a)):
        for name in _FIELDS:
            _same(getattr(c, name), getattr(a, name))


def test_fused_checks_fall_back_to_the_detailed_ones(dp):
    """What the one-sum test cannot decide goes to the detailed checks: finite parameters
    whose sum overflows run (the run itself fails, with a status, not an error), a
    non-finite one is named even when the grid is longer (the repeated-grid path)."""
    x0, te, p = np.array([1.2, -0.4, 0.0, 0.3]), np.array([0.0, 0.01]), dp.default_params()
    dp.simulate(x0, te, p)
    dp.simulate(x0, te, p)
    big = p.copy()
    big[:2] = 1e308  # finite, their sum is not
    r = dp.simulate(x0, te, big)
    assert isinstance(r.status, int)
    grid = np.linspace(0.0, 0.01, 11)
    dp.simulate(x0, grid, p)
    dp.simulate(x0, grid, p)
    q = p.copy()
    q[dp.param_names.index("g")] = np.nan
    with pytest.raises(CodegenError, match=r"parameter `g` = nan of model"):
        dp.simulate(x0, grid, q)
    # the last p found finite is remembered by its bytes: the same array spoiled in place
    # is looked at again
    r2 = p.copy()
    dp.simulate(x0, grid, r2)
    dp.simulate(x0, grid, r2)
    r2[dp.param_names.index("m1")] = np.inf
    with pytest.raises(CodegenError, match=r"parameter `m1` = inf of model"):
        dp.simulate(x0, grid, r2)
    big = p.copy()
    big[:2] = 1e308
    for _ in range(2):  # finite, with an overflowing sum, on the repeated grid: it runs
        assert isinstance(dp.simulate(x0, grid, big).status, int)
    for bad in ([0.0, -np.inf], [-np.inf, 0.0], [0.0, np.inf]):
        with pytest.raises(CodegenError, match="`t_eval` contains non-finite values"):
            dp.simulate(x0, np.array(bad), p)
    with pytest.raises(CodegenError, match=r"`x0` has 3 entries"):
        dp.simulate(x0[:3], te)  # p None: the defaults, the same checks
