"""The C driver of a plain Dormand-Prince run (codegen._cdrive, codegen/csrc/bl_drive.c).

References: the compiled (numba) integrator, run on the same arguments in the same
process (every field of the result equal, bit for bit: the same operations in the
same order on the same kernels); closed forms for the input table (the exact integral)
and the free fall (the event time); a fresh process that must not import numba.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen import CodegenError, _cdrive, _ckernels
from codegen.status import Status

pytestmark = pytest.mark.skipif(_ckernels.compiler_identity() is None, reason="no C compiler")


def _fields(r):
    out = {k: getattr(r, k) for k in ("status", "message", "status_detail", "n_rhs", "n_steps",
                                      "n_rejected", "t_reached")}
    out["arrays"] = [r.t, r.x, r.x_final] + ([r.y] if r.y is not None else [])
    out["events"] = {k: (np.asarray(r.t_events[k]), np.asarray(r.x_events[k]))
                     for k in r.t_events}
    return out


def _forget_plans(model):
    local = model.__dict__.get("_local")
    if local is not None:
        local.__dict__.pop("plans", None)
        local.__dict__.pop("last", None)


def both(monkeypatch, model, *args, **kw):
    """(C result, numba result) of ``model.simulate(*args, **kw)``; the C one is checked to
    have come from the C driver."""
    monkeypatch.setenv("BONDLEG_DRIVER", "c")
    _forget_plans(model)
    used = []
    real = _cdrive.Runner.__call__

    def spy(self, *a):
        used.append(True)
        return real(self, *a)

    monkeypatch.setattr(_cdrive.Runner, "__call__", spy)
    rc = model.simulate(*args, **kw)
    assert used, "the run did not go through the C driver"
    monkeypatch.setenv("BONDLEG_DRIVER", "numba")
    _forget_plans(model)  # a plan keeps the driver it started with
    n_before = len(used)
    rn = model.simulate(*args, **kw)
    assert len(used) == n_before, "BONDLEG_DRIVER=numba went through the C driver"
    return rc, rn


def assert_same(rc, rn):
    fc, fn = _fields(rc), _fields(rn)
    for k in ("status", "message", "status_detail", "n_rhs", "n_steps", "n_rejected",
              "t_reached"):
        assert fc[k] == fn[k], (k, fc[k], fn[k])
    for a, b in zip(fc["arrays"], fn["arrays"], strict=True):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    assert fc["events"].keys() == fn["events"].keys()
    for k, (t, x) in fc["events"].items():
        assert np.array_equal(t, fn["events"][k][0]) and np.array_equal(x, fn["events"][k][1])


def test_double_pendulum_with_outputs_bit_for_bit(monkeypatch, compiled):
    model = compiled("double_pendulum")
    t = np.linspace(0.0, 3.0, 301)
    rc, rn = both(monkeypatch, model, [0.9, -0.4, 0.0, 1.0], t, outputs=True, rtol=1e-9,
                  atol=1e-11)
    assert rc.success and rc.y.shape == (301, model.n_outputs)
    assert_same(rc, rn)
    # and the energy is conserved (an outside check of the run itself)
    e = rc.y[:, model.output_names.index("E")]
    assert np.abs(e - e[0]).max() < 1e-7


def test_nine_states_rows_four_at_a_time_bit_for_bit_and_the_exact_solution(monkeypatch,
                                                                              compiled):
    """Output rows of 8 states or more are written four at a time (SSE2 in C, vectorised in
    the compiled integrator): the two agree bit for bit, with outputs and without, on grids
    whose rows per step are not multiples of four, and meet expm(A t) x0 (a closed form)."""
    from scipy.linalg import expm

    model = compiled("bidiagonal9")
    assert model.n_states == 9
    A = np.diag(-np.arange(1, 10) / 2.0) + np.diag(np.ones(8), 1)
    x0 = np.linspace(1.0, -1.0, 9)
    for t, outputs in ((np.linspace(0.0, 2.0, 203), True), (np.linspace(0.0, 2.0, 1001), False),
                       (np.array([0.0, 0.3, 0.3000001, 2.0]), True)):
        rc, rn = both(monkeypatch, model, x0, t, outputs=outputs, rtol=1e-8, atol=1e-10)
        assert rc.success
        assert_same(rc, rn)
        exact = np.array([expm(A * tk) @ x0 for tk in t])
        np.testing.assert_allclose(rc.x, exact, rtol=0, atol=1e-7)
        if outputs:
            np.testing.assert_allclose(rc.y[:, 0], exact.sum(axis=1), rtol=0, atol=1e-6)


def test_read_only_inputs(monkeypatch, compiled):
    model = compiled("double_pendulum")
    x0, t, p = np.array([0.9, -0.4, 0.0, 1.0]), np.linspace(0.0, 1.0, 11), model.params()
    for a in (x0, t, p):
        a.flags.writeable = False
    rc, rn = both(monkeypatch, model, x0, t, p)
    assert_same(rc, rn)
    assert_same(rc, model.simulate(x0.copy(), t.copy(), p.copy()))


def test_terminal_event_matches_the_free_fall(monkeypatch, S, compiled):
    model = compiled("ball", events={"ground": S.EventSpecs.ground})
    g = model.params()[model.param_index["g"]]
    rc, rn = both(monkeypatch, model, [1.7, 0.0], np.linspace(0, 2, 2001), rtol=1e-8,
                  atol=1e-10)
    assert rc.status == Status.EVENT
    assert abs(rc.t_events["ground"][0] - math.sqrt(2 * 1.7 / g)) < 1e-9
    assert_same(rc, rn)


def test_non_terminal_and_directional_events(monkeypatch, compiled):
    model = compiled("ball", events={"level": "h - 1.0", "slow": "KE - 0.01"})
    t = np.linspace(0, 1.2, 121)
    for ev in ({"level": {}}, {"level": {"direction": -1}},
               {"slow": {"terminal": True}, "level": {}}):
        assert_same(*both(monkeypatch, model, [0.5, 6.0], t, rtol=1e-8, atol=1e-10, events=ev,
                          max_step=0.01))
    # more events than the log keeps: counted, the first kept
    with pytest.warns(UserWarning, match="2 events occurred; only the first 1 are recorded"):
        rc, rn = both(monkeypatch, model, [0.5, 6.0], t, events={"level": {}}, max_events=1)
    assert len(rc.t_events["level"]) == 1
    assert_same(rc, rn)


def test_input_table_with_knots_and_the_exact_integral(monkeypatch, compiled):
    model = compiled("integrator")
    ut = np.array([0.0, 0.3, 0.3, 1.0, 2.0])
    uv = np.array([[1.0], [2.0], [-1.0], [0.5], [0.5]])
    t = np.linspace(0, 2.5, 26)
    rc, rn = both(monkeypatch, model, [0.0], t, u=(ut, uv), rtol=1e-10, atol=1e-12)
    assert_same(rc, rn)
    # the exact integral at t = 2.5: 0.45 (0..0.3) + (-0.175) (0.3..1) + 0.5 (1..2) + 0.25
    assert rc.x[-1, 0] == pytest.approx(0.45 - 0.175 + 0.5 + 0.25, abs=1e-7)
    # time- and input-dependent dynamics with a non-symmetric mass matrix
    model = compiled("nonsym")
    t = np.linspace(0, 4, 81)
    assert_same(*both(monkeypatch, model, [0.1, 0.0, 0.2], t, outputs=True,
                      u=(np.array([0.0, 1.0, 3.0]), np.array([[0.0], [1.0], [-2.0]]))))


@pytest.mark.parametrize("case", ["singular", "blowup", "max_steps", "inf_atol", "first_step"])
def test_failures_and_options_bit_for_bit(monkeypatch, compiled, case):
    t = np.linspace(0, 2, 41)
    if case == "singular":
        model = compiled("two_mass")
        p = model.params(m2=0.0)
        rc, rn = both(monkeypatch, model, [0.1, 0.0, 0.0, 0.0], t, p)
        assert rc.status == Status.SINGULAR_MASS_MATRIX
    elif case == "blowup":
        model = compiled("blowup")
        rc, rn = both(monkeypatch, model, [1.0], t)
        # x = 1 / (1 - t): the step size collapses at the blow-up, t = 1
        assert rc.status == Status.STEP_COLLAPSE and abs(rc.t_reached - 1.0) < 1e-5
    elif case == "max_steps":
        model = compiled("vdp")
        rc, rn = both(monkeypatch, model, [2.0, 0.0], t, max_steps=5)
        assert rc.status == Status.MAX_STEPS and rc.n_steps == 5
    elif case == "inf_atol":
        model = compiled("msd")
        atol = np.full(model.n_states, 1e-9)
        atol[0] = np.inf
        rc, rn = both(monkeypatch, model, np.ones(model.n_states), t, atol=atol)
        assert rc.success
    else:
        model = compiled("pendulum")
        rc, rn = both(monkeypatch, model, np.full(model.n_states, 0.3), t, first_step=1e-4,
                      max_step=0.05)
        assert rc.success and rc.n_steps >= 40
    assert_same(rc, rn)


def test_bad_driver_setting_is_named(monkeypatch, compiled):
    monkeypatch.setenv("BONDLEG_DRIVER", "fortran")
    with pytest.raises(CodegenError, match="BONDLEG_DRIVER is 'fortran'; use one of auto, c, numba"):
        compiled("pendulum").simulate(np.zeros(2), np.linspace(0, 1, 3), rtol=1e-5)


def test_other_methods_never_take_the_c_driver(monkeypatch, compiled):
    monkeypatch.setenv("BONDLEG_DRIVER", "c")
    monkeypatch.setattr(_cdrive.Runner, "__call__", lambda self, *a: pytest.fail("C driver"))
    r = compiled("vdp").simulate([2.0, 0.0], np.linspace(0, 1, 11), method="rosenbrock23")
    assert r.success


def test_a_first_simulate_does_not_import_numba(run_python):
    """A cached model run in a fresh process: the C kernels, the C driver, no numba."""
    env = {"BONDLEG_KERNELS": "auto", "BONDLEG_DRIVER": "auto"}  # the C kernels
    run_python("from bondleg.runtime import load_model; "
               "load_model('double-pendulum').simulate(t_end=0.1)", env=env)  # cached now
    out = run_python(
        "import sys; from bondleg.runtime import load_model\n"
        "r = load_model('double-pendulum').simulate(t_end=0.5)\n"
        "print(r.status, 'numba' in sys.modules, r.x.shape)", env=env)
    assert out.split() == ["0", "False", "(1001,", "4)"]  # the default grid: 1000 steps


def test_an_array_atol_on_the_first_call_of_a_thread(compiled):
    """A per-state atol (not a plain value: no plan is kept for it) on a thread's first call
    (it raised "unhashable type" before); it gives the run of the same scalar atol."""
    import threading

    model = compiled("msd")
    t = np.linspace(0, 1, 11)
    got = {}

    def first_call():
        got["r"] = model.simulate(np.ones(model.n_states), t,
                                  atol=np.full(model.n_states, 1e-9))

    th = threading.Thread(target=first_call)
    th.start()
    th.join()
    ref = model.simulate(np.ones(model.n_states), t, atol=1e-9)
    assert np.array_equal(got["r"].x, ref.x)


def test_a_driver_that_does_not_build_falls_back_to_the_compiled_integrators(monkeypatch,
                                                                               compiled):
    """A compiler that fails on the driver: one warning, and the compiled integrators run."""
    from codegen import CodegenCacheWarning

    def broken(cc, texts):
        def build(out):
            raise CodegenError("the C compiler `cc` failed on the C driver (exit 1)")
        return build

    monkeypatch.setattr(_cdrive, "_STATE", {})
    monkeypatch.setattr(_cdrive, "_name", lambda texts, ident: "bl_" + "0" * 32 + ".so")
    monkeypatch.setattr(_cdrive, "_build", broken)
    with pytest.warns(CodegenCacheWarning, match="C driver of first runs is not available"):
        assert _cdrive.library() is None
    assert _cdrive.library() is None  # once per process
    monkeypatch.setenv("BONDLEG_DRIVER", "c")
    _forget_plans(compiled("vdp"))
    r = compiled("vdp").simulate([2.0, 0.0], np.linspace(0, 1, 11))
    assert r.success and r.n_steps > 0


def test_a_plan_moves_to_the_compiled_integrators_once_they_load(monkeypatch, compiled):
    """auto: a plan's calls take the C driver until the compiled integrator is loaded in the
    process, then the integrator (the same bits)."""
    from codegen import integrators

    model = compiled("double_pendulum")
    x0, t = np.array([0.9, -0.4, 0.0, 1.0]), np.linspace(0.0, 1.0, 11)
    monkeypatch.delenv("BONDLEG_DRIVER", raising=False)
    loaded = integrators.READY.pop("integrate", None)
    try:
        _forget_plans(model)
        r1 = model.simulate(x0, t)
        plan = model._local.last[1]
        assert isinstance(plan.cd, _cdrive.Runner)  # not loaded: the C driver
    finally:
        if loaded is not None:
            integrators.READY["integrate"] = loaded
    integrators.entry("integrate", tuple(plan.args))  # loaded (as another run would)
    used = []
    real = _cdrive.Runner.__call__
    monkeypatch.setattr(_cdrive.Runner, "__call__",
                        lambda self, *a: (used.append(self.plan is not None), real(self, *a)))
    r2, r3 = model.simulate(x0, t), model.simulate(x0, t)
    # at most one call reached the runner, which handed it to the integrator
    assert used in ([], [True])
    assert plan.ep and not isinstance(plan.ep, _cdrive.Runner)  # the compiled overload
    assert_same(r1, r2)
    assert_same(r1, r3)
