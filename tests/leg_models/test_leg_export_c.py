"""The Linkage Leg's C export (``codegen.export_c``): it builds with ``-Wall -Wextra -Werror`` as
C99, equals the numba kernels bitwise (the same cse'd code and solve; ``-std=c99`` turns off
floating-point contraction, so no FMA changes the rounding), and agrees with the independent
reference's ``M^-1 F`` through the state map."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from codegen import export_c
from leg_models.parameters import load_case
from tests.reference import leg_mechanics as ref

from . import project as P

CC = shutil.which("gcc") or shutil.which("cc")
D = ctypes.POINTER(ctypes.c_double)
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (gcc or cc) on PATH")


def _ptr(a):
    return a.ctypes.data_as(D)


@pytest.fixture(scope="module")
def c_leg(tmp_path_factory):
    out = tmp_path_factory.mktemp("leg_c")
    files = export_c(P.leg_system(), out)
    lib = out / f"lib{files['prefix']}.so"
    proc = subprocess.run([CC, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-shared",
                           "-fPIC", "-o", str(lib), str(files["source"]), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    so = ctypes.CDLL(str(lib))
    fns = {}
    for name in ("rhs", "outputs"):
        f = getattr(so, f"{files['prefix']}_{name}")
        f.restype = ctypes.c_int
        f.argtypes = [ctypes.c_double, D, D, D, D]
        fns[name] = f
    return files, fns


def test_header_lists_the_leg(c_leg):
    files, _ = c_leg
    cm = P.compiled_leg()
    assert files["prefix"] == "linkage_leg"
    header = files["header"].read_text()
    for i, s in enumerate(cm.state_names):
        assert f"{i:3d}  {s}" in header and f"LINKAGE_LEG_X_{s} = {i}" in header
    for i, s in enumerate(cm.param_names):
        assert f"{i:3d}  {s}" in header


def test_c_equals_numba_and_the_reference(c_leg, rng):
    _, fns = c_leg
    cm = P.compiled_leg()
    Mr = {ph: ref.mass_matrix_and_forcing(ph) for ph in ("stance", "swing")}
    worst_ref = 0.0
    for k in range(200):
        phase = ("stance", "swing")[k % 2]
        zero = (("m2", "m4", "I3", "I4"), ())[k % 3 == 0]
        pr = ref.param_vector(3, phase, zero=zero)
        q = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.1), rng.uniform(-np.pi, 0.0),
                      rng.uniform(-2.8, -0.3)])
        qd = rng.normal(0.0, 3.0, 4)
        x = np.ascontiguousarray(P.to_state(q, qd, pr, cm.state_names))
        p = np.ascontiguousarray(P.graph_params(cm, pr, phase))
        u = np.array([rng.normal(0.0, 5.0) if phase == "swing" else 0.0])
        t = float(rng.uniform(0, 1))
        want = cm.rhs(t, x, p=p, u=u)
        got = np.zeros_like(want)
        assert fns["rhs"](t, _ptr(x), _ptr(u), _ptr(p), _ptr(got)) == 0
        np.testing.assert_array_equal(got, want)  # measured: bitwise, 200 of 200
        wy = cm.outputs(t, x, p=p, u=u)
        gy = np.zeros_like(wy)
        assert fns["outputs"](t, _ptr(x), _ptr(u), _ptr(p), _ptr(gy)) == 0
        np.testing.assert_array_equal(gy, wy)
        M, F = Mr[phase]
        qdd = np.linalg.solve(M(q, pr), F(q, qd, pr, u[0]))
        worst_ref = max(worst_ref, np.abs(got[:4] - P.T @ qdd).max() / np.abs(qdd).max())
    assert worst_ref < 3e-12, worst_ref  # measured 3.1e-14 (as the numba kernels)


def test_c_reports_the_singular_state(c_leg):
    _, fns = c_leg
    cm = P.compiled_leg()
    lp = load_case(3)
    p = np.ascontiguousarray(cm.params(**P.params(lp, "swing", ("m1", "m2", "m3", "m4", "mrobot"))))
    x = np.ascontiguousarray(P.initial_state(lp, "swing", cm.state_names))
    out = np.zeros(cm.n_states)
    assert fns["rhs"](0.0, _ptr(x), _ptr(np.zeros(1)), _ptr(p), _ptr(out)) == 1 + cm.state_index["robot_vx"]
