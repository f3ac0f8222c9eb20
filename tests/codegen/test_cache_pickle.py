"""Kernel and derived-system caches, and pickling of compiled models.

All assertions are on counters and flags (no timing): a fresh process that
finds a model in the cache generates no code and calls no derivation.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import textwrap
import warnings

import numpy as np
import pytest

from codegen import CodegenCacheWarning, compile_model
from codegen import cache as kcache


def test_fresh_process_hits_the_cache(compiled, run_python, kernel_cache_dir):
    model = compiled("msd")
    ref = model.simulate([1.0, 0.0], np.linspace(0, 1, 11))
    code = textwrap.dedent("""
        import codegen.generate as gen
        def boom(*a, **k):
            raise AssertionError("code was generated again")
        gen.generate_module = boom
        from codegen import compile_model, cache
        def derive():
            raise AssertionError("derivation ran again")
        system = cache.get_or_derive("msd-test-v1", derive)
        m = compile_model(system)
        r = m.simulate([1.0, 0.0], __import__("numpy").linspace(0, 1, 11))
        print(m.cache_hit, cache.STATS["generated"], cache.STATS["derived"],
              cache.STATS["derived_hits"], repr(float(r.x[-1, 0])))
    """)
    # first store the derived system (the derivation runs here, once)
    calls = []

    def derive(S=None):
        from codegen_test_systems import msd

        calls.append(1)
        return msd()

    kcache.get_or_derive("msd-test-v1", derive)
    kcache.get_or_derive("msd-test-v1", derive)
    assert len(calls) == 1
    out = run_python(code).split()
    assert out[:4] == ["True", "0", "0", "1"], out
    assert float(out[4]) == ref.x[-1, 0]


def test_changed_model_gets_a_new_kernel(S, compiled):
    import sympy as sp

    base = S.msd()
    changed = S.make_system("msd", base.states, base.params, base.param_defaults, base.M,
                            base.F + sp.Matrix([0, -sp.Symbol("k") * base.states[0] ** 3]),
                            outputs=base.outputs)
    m1 = compiled("msd")
    m2 = compile_model(changed)
    assert m1.key != m2.key and not m2.cache_hit
    x = np.array([0.5, 0.1])
    assert not np.allclose(m1.rhs(0, x), m2.rhs(0, x))


def test_corrupt_entry_is_rebuilt_with_warning(S, tmp_path, monkeypatch):
    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(kcache, "_MODULES", {})   # this test's own in-process cache
    system = S.integrator()
    m = compile_model(system)
    path = m.path
    text = path.read_text()
    path.write_text(text.replace("N_STATES = 1", "N_STATES = 7"))   # tampered body
    kcache._MODULES.pop(m.key)
    with pytest.warns(CodegenCacheWarning, match="corrupt"):
        m2 = compile_model(system)
    assert not m2.cache_hit
    assert path.read_text() == text
    kcache._MODULES.pop(m.key)
    path.write_text("garbage")
    with pytest.warns(CodegenCacheWarning):
        compile_model(system)
    kcache._MODULES.pop(m.key)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m4 = compile_model(system)  # now clean: a silent hit
    assert m4.cache_hit


def test_corrupt_derived_system_is_rederived(S, tmp_path, monkeypatch):
    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path))
    calls = []

    def derive():
        calls.append(1)
        return S.msd()

    kcache.get_or_derive("k", derive)
    path = kcache._system_path("k")
    path.write_bytes(b"not a pickle")
    with pytest.warns(CodegenCacheWarning, match="unreadable"):
        system = kcache.get_or_derive("k", derive)
    assert len(calls) == 2 and system.content_hash() == S.msd().content_hash()
    kcache.get_or_derive("k", derive)
    assert len(calls) == 2


def _worker(args):
    model, x0, p = args
    r = model.simulate(x0, np.linspace(0, 1, 21), p=p, rtol=1e-8, atol=1e-10)
    return r.x, r.status


def test_pickle_round_trip_in_worker_processes(compiled):
    model = compiled("double_pendulum")
    blob = pickle.dumps(model)
    assert len(blob) < 200_000
    x0 = np.array([0.5, 0.2, 0.0, 0.0])
    ps = [model.params(m1=m) for m in (0.5, 1.0)]
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(_worker, [(model, x0, p) for p in ps])
    for (x, status), p in zip(results, ps, strict=True):
        local = model.simulate(x0, np.linspace(0, 1, 21), p=p, rtol=1e-8, atol=1e-10)
        assert status == 0
        np.testing.assert_array_equal(x, local.x)


def _msd_closed_form(m, c, k, t):
    a = c / (2 * m)
    wd = np.sqrt(k / m - a**2)
    return np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))


def test_changed_default_gives_a_new_key_and_the_new_result(S, compiled, run_python):
    """k = 4 -> 9 in the defaults, and a changed derived default: new keys, right results."""
    base = S.msd()
    m4 = compiled("msd")
    k9 = S.make_system("msd", base.states, base.params, {**base.param_defaults, "k": 9.0},
                       base.M, base.F, outputs=base.outputs)
    m9 = compile_model(k9)
    assert m9.key != m4.key and not m9.cache_hit
    t = np.linspace(0, 2, 41)
    for model, k in ((m4, 4.0), (m9, 9.0)):
        assert model.default_params()[model.param_index["k"]] == k
        r = model.simulate([1.0, 0.0], t, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(r.x[:, 0], _msd_closed_form(1.0, 0.4, k, t), atol=1e-8)
    # a fresh process loading by key gets each its own defaults
    code = ("import codegen\n"
            f"print(codegen.load_cached({m4.key!r}).default_params()[2], "
            f"codegen.load_cached({m9.key!r}).default_params()[2])")
    assert run_python(code).split() == ["4.0", "9.0"]
    # a derived default J1 = m1 l1^2 / 12 -> m1 l1^2 / 3
    dp = S.double_pendulum()
    m1, l1 = (next(s for s in dp.params if s.name == n) for n in ("m1", "l1"))
    changed = S.make_system(dp.name, dp.states, dp.params, dp.param_defaults, dp.M, dp.F,
                            outputs=dp.outputs,
                            default_exprs={**dp.param_default_exprs, "J1": m1 * l1**2 / 3})
    a, b = compiled("double_pendulum"), compile_model(changed)
    assert a.key != b.key
    pa, pb = a.params(m1=2.0, l1=0.6), b.params(m1=2.0, l1=0.6)
    assert pa[a.param_index["J1"]] == pytest.approx(2.0 * 0.36 / 12, rel=1e-15)
    assert pb[b.param_index["J1"]] == pytest.approx(2.0 * 0.36 / 3, rel=1e-15)


def test_changed_event_setting_gives_a_new_key_and_the_new_behaviour(S):
    """terminal True/False and direction -1/+1 of a compiled event: each its own kernel."""
    from codegen import EventSpec

    ball = S.bouncing_ball()
    variants = {(term, d): compile_model(ball, events=[EventSpec("ground", "h", term, d)])
                for term in (True, False) for d in (-1, 1)}
    assert len({m.key for m in variants.values()}) == 4
    h0 = 1.7
    t = np.linspace(0, 1.0, 101)
    g = variants[True, -1].params()[variants[True, -1].param_index["g"]]
    te = np.sqrt(2 * h0 / g)   # 0.589 s: the ball falls through h = 0 (no bounce law here)
    for (term, d), model in variants.items():
        assert model.spec["event_terminal"] == [term] and model.spec["event_direction"] == [d]
        r = model.simulate([h0, 0.0], t, rtol=1e-9, atol=1e-12)
        if d == 1:      # only rising crossings: none while falling
            assert r.status == 0 and len(r.t_events["ground"]) == 0
        elif term:
            assert r.status == 1 and r.t_reached == pytest.approx(te, abs=1e-9)
        else:
            assert r.status == 0 and r.t_reached == 1.0
            np.testing.assert_allclose(r.t_events["ground"], [te], rtol=0, atol=1e-9)
