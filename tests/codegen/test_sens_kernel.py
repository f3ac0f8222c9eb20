"""The sensitivity kernel at points, ``[xdot, J_x S~ + J_p s]``, against outside references:
the double pendulum's ``M^-1 F`` differentiated by sympy (unrolled and looped solves), and
Richardson-extrapolated central differences of the compiled rhs along each column's direction
on the Linkage Leg (its unrolled solve, the product taken before it); and the library each
derivative kernel is built in."""

import numpy as np
import pytest
import sympy as sp

from codegen import compile_model
from codegen.derivatives import HOT, compile_derivatives
from tests.codegen import systems as S
from tests.codegen.test_backends import needs_cc


def _split(out, n, k):
    return out[:n], out[n:].reshape(n, k)


@pytest.mark.parametrize("unroll", [None, 0])
def test_double_pendulum_sens_against_sympy(unroll, monkeypatch):
    import codegen._symbolic as sym

    if unroll is not None:
        monkeypatch.setattr(sym, "UNROLL_MAX", unroll)
    system = S.double_pendulum()
    cm = compile_model(system)
    assert cm.spec["solve"] == ("loops" if unroll == 0 else "unrolled")
    wrt = tuple(system.param_names[:3])
    d = compile_derivatives(system, cm, ("sens",), sens_params=wrt)
    xdot = sp.Matrix(system.M).LUsolve(sp.Matrix(system.F))
    f = sp.lambdify([system.states, system.params],
                    [xdot, xdot.jacobian(sp.Matrix(system.states)),
                     xdot.jacobian(sp.Matrix(system.params))])
    rng = np.random.default_rng(5)
    p = cm.default_params()
    idx = [cm.param_index[w] for w in wrt]
    s = np.where(p[idx] != 0, np.abs(p[idx]), 1.0)
    np.testing.assert_array_equal(d.scales(p), s)
    n, k = cm.n_states, len(wrt)
    for _ in range(4):
        x = rng.uniform(-1.5, 1.5, n)
        St = rng.normal(size=(n, k))
        xd, J, P = (np.array(a, dtype=float) for a in f(x, p))
        got_xd, got = _split(d.evaluate("sens", 0.0, np.concatenate([x, St.ravel()]), p), n, k)
        np.testing.assert_allclose(got_xd, xd.ravel(), rtol=1e-13, atol=1e-13)
        # measured: 5e-16 of the largest entry, both solves
        ref = J @ St + P[:, idx] * s
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14 * np.abs(ref).max())


def test_linkage_leg_sens_against_differences():
    """Each column ``j`` is the derivative of the rhs along ``(S~[:, j], s_j e_j)``: one
    Richardson-extrapolated central difference per column, at states along the swing."""
    from bondleg.runtime import load_model

    leg = load_model("linkage-leg")
    cm = leg.compiled()
    wrt = ("m1", "I4", "k_knee", "J_hip")
    d = leg.derivatives(("sens",), sens_params=wrt)
    run = leg.prepare("swing", 3)
    p, u = run["p"], run["u"]
    idx = [cm.param_index[w] for w in wrt]
    s = d.scales(p)
    n, k = cm.n_states, len(wrt)
    r = cm.simulate(run["x0"], run["t_eval"][::150], p, u=u)
    rng = np.random.default_rng(11)
    for t, x in zip(r.t, r.x, strict=True):
        St = rng.normal(size=(n, k)) * np.maximum(np.abs(x), 1e-2)[:, None]
        xd, got = _split(d.evaluate("sens", t, np.concatenate([x, St.ravel()]), p, u), n, k)
        np.testing.assert_array_equal(xd, cm.rhs(t, x, p, u))
        for j in range(k):
            def f(e, j=j, t=t, x=x, St=St):
                q = p.copy()
                q[idx[j]] += e * s[j]
                return cm.rhs(t, x + e * St[:, j], q, u)

            h = 1e-4
            d1, d2 = ((f(hh) - f(-hh)) / (2 * hh) for hh in (h, h / 2))
            ref = (4 * d2 - d1) / 3
            # measured: 3e-11 of the largest entry (the differences' own error)
            np.testing.assert_allclose(got[:, j], ref, rtol=1e-6,
                                       atol=1e-9 * np.abs(ref).max())


@needs_cc
def test_each_kernel_in_its_own_library(monkeypatch, tmp_path):
    """jac and sens (called per step or stage) at the hot kernels' size limit, jac_all as an
    outputs library; one library per kernel, built when that kernel is first asked for."""
    from codegen import _ckernels

    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("BONDLEG_KERNELS", "c")
    mid = "x" * (_ckernels.LARGE_OUTPUTS_C_CHARS + 1)
    assert _ckernels.kernel_flags(mid, hot=False)[0] == "-O0"
    assert _ckernels.kernel_flags(mid, hot=False, large=_ckernels.LARGE_DERIV_C_CHARS)[0] == "-O1"
    assert _ckernels.kernel_flags("x" * (_ckernels.LARGE_DERIV_C_CHARS + 1), large=(
        _ckernels.LARGE_DERIV_C_CHARS))[0] == "-O0"
    seen = []
    real = _ckernels.load_kernels

    def spy(source, what, functions=("rhs", "events"), large=None):
        if functions[0] not in ("rhs", "outputs"):  # the derivatives' libraries
            seen.append((tuple(functions), large))
        return real(source, what, functions, large=large)

    monkeypatch.setattr(_ckernels, "load_kernels", spy)
    system = S.double_pendulum()
    cm = compile_model(system)
    d = compile_derivatives(system, cm, ("jac", "jac_all", "sens"),
                            sens_params=system.param_names[:1])
    x = np.array([0.3, -0.2, 0.1, 0.5])
    J = d.jacobian(0.0, x)
    assert seen == [(("jac",), _ckernels.LARGE_DERIV_C_CHARS)]
    np.testing.assert_allclose(d.rates(0.0, x)[0], J, rtol=1e-14, atol=1e-14)
    d.evaluate("sens", 0.0, np.concatenate([x, np.zeros(4)]))
    assert seen[1:] == [(("jac_all",), _ckernels.LARGE_OUTPUTS_C_CHARS),
                        (("sens",), _ckernels.LARGE_DERIV_C_CHARS)]
    assert set(HOT) == {"jac", "sens", "var"}
    # the model's rhs library and the three kernels'
    assert len(list((tmp_path / "cache" / "kernels").glob("bl_*.so"))) == 4
