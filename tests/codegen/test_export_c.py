"""Exported C99 (compiled with ``cc -O2 -shared -fPIC``) and the numba C callback
against the numba kernels, through ctypes: 1e-12 relative to the vector's size."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from codegen import export_c

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

D = ctypes.POINTER(ctypes.c_double)


def build(system, outdir):
    files = export_c(system, outdir)
    lib = outdir / f"lib{files['prefix']}.so"
    subprocess.run([CC, "-O2", "-std=c99", "-Wall", "-Werror", "-shared", "-fPIC", "-o",
                    str(lib), str(files["source"]), "-lm"], check=True)
    return ctypes.CDLL(str(lib)), files


def ptr(a):
    return a.ctypes.data_as(D)


@pytest.mark.parametrize("name", ["double_pendulum", "nonsym", "rlc", "two_mass"])
def test_exported_c_matches_numba(name, S, compiled, tmp_path, rng):
    system = S.ALL[name]()
    model = compiled(name)
    lib, files = build(system, tmp_path)
    pre = files["prefix"]
    c_rhs = getattr(lib, f"{pre}_rhs")
    c_rhs.restype = ctypes.c_int
    c_rhs.argtypes = [ctypes.c_double, D, D, D, D]
    c_out = getattr(lib, f"{pre}_outputs")
    c_out.restype = ctypes.c_int
    c_out.argtypes = [ctypes.c_double, D, D, D, D]
    header = files["header"].read_text()
    for i, s in enumerate(system.state_names):
        assert f"{i:3d}  {s}" in header
        assert f"{pre.upper()}_X_{s} = {i}" in header
    for _ in range(20):
        x = rng.uniform(-1.5, 1.5, model.n_states)
        p = model.default_params() * rng.uniform(0.5, 1.5, model.n_params)
        u = rng.uniform(-1, 1, max(model.n_inputs, 1))
        t = float(rng.uniform(0, 2))
        want = model.rhs(t, x, p=p, u=u[:model.n_inputs])
        got = np.zeros(model.n_states)
        assert c_rhs(t, ptr(x), ptr(u), ptr(p), ptr(got)) == 0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1, abs(want).max()))
        if model.n_outputs:
            want_y = model.outputs(t, x, p=p, u=u[:model.n_inputs])
            got_y = np.zeros(model.n_outputs)
            assert c_out(t, ptr(x), ptr(u), ptr(p), ptr(got_y)) == 0
            np.testing.assert_allclose(got_y, want_y, rtol=0,
                                       atol=1e-12 * max(1, abs(want_y).max()))


@pytest.mark.parametrize("name", ["double_pendulum", "rlc", "nonsym"])
def test_exported_jacobian(name, S, compiled, tmp_path, rng):
    """`<prefix>_jacobian` ([dxdot/dx | dxdot/du]) against the Python derivative kernels and
    central differences of the exported `<prefix>_rhs`."""
    from codegen.derivatives import compile_derivatives

    system = S.ALL[name]()
    model = compiled(name)
    lib, files = build(system, tmp_path)
    pre = files["prefix"]
    assert f"int {pre}_jacobian(" in files["header"].read_text()
    jac, rhs = getattr(lib, f"{pre}_jacobian"), getattr(lib, f"{pre}_rhs")
    for f in (jac, rhs):
        f.restype = ctypes.c_int
        f.argtypes = [ctypes.c_double, D, D, D, D]
    n, nu = model.n_states, model.n_inputs
    d = compile_derivatives(system, model, ("jac_all",))
    worst = 0.0
    for _ in range(10):
        x = rng.uniform(-1.5, 1.5, n)
        p = model.default_params() * rng.uniform(0.5, 1.5, model.n_params)
        u = rng.uniform(-1, 1, max(nu, 1))
        t = float(rng.uniform(0, 2))
        J = np.zeros(n * (n + nu))
        assert jac(t, ptr(x), ptr(u), ptr(p), ptr(J)) == 0
        J = J.reshape(n, n + nu)
        A, B, _P = d.rates(t, x, p, u[:nu])
        np.testing.assert_allclose(J, np.hstack([A, B]), rtol=0,
                                   atol=1e-13 * max(1, np.abs(J).max()))
        z = np.concatenate([x, u[:nu]])
        ref = np.zeros_like(J)
        for j in range(n + nu):
            cols = []
            for s in (1, -1):
                zz = z.copy()
                zz[j] += s * 1e-6
                xx, uu = zz[:n].copy(), np.concatenate([zz[n:], [0.0]])[:max(nu, 1)].copy()
                out = np.zeros(n)
                assert rhs(t, ptr(xx), ptr(uu), ptr(p), ptr(out)) == 0
                cols.append(out)
            ref[:, j] = (cols[0] - cols[1]) / 2e-6
        worst = max(worst, np.abs(J - ref).max() / max(1, np.abs(J).max()))
    # measured: 1.2e-10 to 1.8e-10 of the largest entry (the differences' error)
    assert worst < 3e-9


def test_exported_c_reports_singular_state(S, compiled, tmp_path):
    model = compiled("two_mass")
    lib, files = build(S.two_mass(), tmp_path)
    f = lib.two_mass_rhs
    f.restype = ctypes.c_int
    f.argtypes = [ctypes.c_double, D, D, D, D]
    p = model.params(m2=0.0)
    x = np.zeros(4)
    out = np.zeros(4)
    u = np.zeros(1)
    assert f(0.0, ptr(x), ptr(u), ptr(p), ptr(out)) == 1 + model.state_index["v2"]


def test_numba_c_callback(compiled, rng):
    model = compiled("double_pendulum")
    cb = model.c_rhs
    assert isinstance(cb.address, int) and cb.address != 0
    proto = ctypes.CFUNCTYPE(None, ctypes.c_double, D, D, D)
    f = proto(cb.address)
    x = rng.uniform(-1, 1, 4)
    p = model.default_params()
    out = np.zeros(4)
    f(0.3, ptr(x), ptr(p), ptr(out))
    np.testing.assert_array_equal(out, model.rhs(0.3, x, p=p))
