"""The C kernels against the numba kernels, and the looped solve against the unrolled one.

The same planned statements are written as Python (compiled by numba) and as C
(compiled by the system C compiler, loaded with ctypes): without fast-math or FMA
contraction and with the same libm, the two compute the same doubles, so they are
compared bit for bit (rhs, outputs, whole trajectories). The looped solve of the
dynamic block (LDL^T, or LU with partial pivoting) is compared with the unrolled
one to 1e-13 relative (measured: at most 4e-16 on these systems). References for
the values themselves are in test_kernels.py (numpy.linalg.solve of lambdified M, F).
"""

from __future__ import annotations

import numpy as np
import pytest

from codegen import CodegenCacheWarning, CodegenError, compile_model
from codegen import _symbolic as sym
from codegen.model import CompiledModel

pytest.importorskip("ctypes")

SYSTEMS = ["double_pendulum", "two_mass", "nonsym", "pendulum", "msd", "ball"]


def _points(model, rng, k=20):
    for _ in range(k):
        yield (float(rng.uniform(0, 2)), rng.uniform(-1.5, 1.5, model.n_states),
               model.default_params() * rng.uniform(0.5, 1.5, model.n_params),
               rng.uniform(-1, 1, model.n_inputs))


def _twin(model, monkeypatch, backend):
    """The same generated module with the kernels of `backend`."""
    monkeypatch.setenv("BONDLEG_KERNELS", backend)
    twin = CompiledModel(model.kernels, model.key, True, model.source)
    twin.warm()
    assert twin.backend == backend
    return twin


def _c_available():
    from codegen import _ckernels

    return _ckernels.compiler_identity() is not None


needs_cc = pytest.mark.skipif(not _c_available(), reason="no C compiler on this machine")


@needs_cc
@pytest.mark.parametrize("name", SYSTEMS)
def test_c_and_numba_kernels_agree_bit_for_bit(name, S, compiled, monkeypatch, rng):
    model = compiled(name)
    c, nb = _twin(model, monkeypatch, "c"), _twin(model, monkeypatch, "numba")
    for t, x, p, u in _points(model, rng):
        np.testing.assert_array_equal(c.rhs(t, x, p=p, u=u), nb.rhs(t, x, p=p, u=u))
        if model.n_outputs:
            np.testing.assert_array_equal(c.outputs(t, x, p=p, u=u), nb.outputs(t, x, p=p, u=u))
    if name == "double_pendulum":
        te = np.linspace(0, 2, 41)
        rc = c.simulate([0.3, -0.2, 0.0, 0.1], te, rtol=1e-9, atol=1e-12)
        rn = nb.simulate([0.3, -0.2, 0.0, 0.1], te, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(rc.x, rn.x)
        assert rc.n_rhs == rn.n_rhs


@pytest.mark.parametrize("backend", ["c", "numba"])
@pytest.mark.parametrize("name", ["double_pendulum", "two_mass", "nonsym"])
def test_looped_solve_matches_the_unrolled_one(name, backend, S, compiled, monkeypatch, rng):
    if backend == "c" and not _c_available():
        pytest.skip("no C compiler on this machine")
    unrolled = compiled(name)
    assert unrolled.spec["solve"] == "unrolled"
    monkeypatch.setattr(sym, "UNROLL_MAX", 0)
    monkeypatch.setenv("BONDLEG_KERNELS", backend)
    looped = compile_model(S.ALL[name]())
    assert looped.spec["solve"] == "loops" and looped.key != unrolled.key
    assert looped.spec["factorisation"] == unrolled.spec["factorisation"]
    for t, x, p, u in _points(unrolled, rng):
        want = unrolled.rhs(t, x, p=p, u=u)
        got = looped.rhs(t, x, p=p, u=u)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * max(1.0, np.abs(want).max()))
        if unrolled.n_outputs:
            wy = unrolled.outputs(t, x, p=p, u=u)
            np.testing.assert_allclose(looped.outputs(t, x, p=p, u=u), wy, rtol=0,
                                       atol=1e-13 * max(1.0, np.abs(wy).max()))


@pytest.mark.parametrize("backend", ["c", "numba"])
def test_looped_solve_reports_the_singular_state(backend, S, monkeypatch):
    if backend == "c" and not _c_available():
        pytest.skip("no C compiler on this machine")
    monkeypatch.setattr(sym, "UNROLL_MAX", 0)
    monkeypatch.setenv("BONDLEG_KERNELS", backend)
    model = compile_model(S.ALL["two_mass"]())
    with pytest.raises(CodegenError, match=r"state `v2` \(index 3\)"):
        model.rhs(0.0, np.zeros(4), p=model.params(m2=0.0))
    with pytest.raises(CodegenError, match=r"state `v1` \(index 2\)"):
        model.rhs(0.0, np.zeros(4), p=model.params(m1=0.0))
    res = model.simulate([0.1, 0, 0, 0], np.linspace(0, 1, 11), p=model.params(m2=0.0))
    assert res.status == -1 and "`v2`" in res.message


def test_looped_lu_pivots(S, monkeypatch):
    """A block whose first pivot is zero: LU without pivoting would fail, partial
    pivoting solves it (checked against numpy.linalg.solve)."""
    import sympy as sp

    monkeypatch.setattr(sym, "UNROLL_MAX", 0)
    v1, v2 = sp.symbols("v1 v2")
    a, b = sp.symbols("a b")
    system = S.make_system("pivot", (v1, v2), (a, b), {"a": 0.0, "b": 2.0},
                           [[a, b], [3 * b, 1]], [1 + v2, 2 - v1])
    model = compile_model(system)
    assert model.spec["factorisation"] == "LU" and model.spec["solve"] == "loops"
    for x in ([0.3, -0.4], [1.0, 2.0]):
        A = np.array([[0.0, 2.0], [6.0, 1.0]])
        want = np.linalg.solve(A, [1 + x[1], 2 - x[0]])
        np.testing.assert_allclose(model.rhs(0.0, x), want, rtol=1e-15)


@needs_cc
def test_corrupt_c_library_is_rebuilt_with_a_warning(S, tmp_path, monkeypatch):
    from codegen import _ckernels
    from codegen import cache as kcache

    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("BONDLEG_KERNELS", "c")
    system = S.ALL["msd"]()
    model = compile_model(system)
    want = model.rhs(0.1, [0.2, -0.3])
    libs = sorted((tmp_path / "cache" / "kernels").glob("bl_*.so"))
    assert len(libs) == 1 and (libs[0].parent / (libs[0].name + ".sha256")).is_file()
    assert libs[0].stat().st_mode & 0o022 == 0
    libs[0].unlink()  # a new file: this process has the old one mapped
    libs[0].write_bytes(b"\x7fELF garbage")
    src = model.kernels.C_SOURCES["rhs"]
    with pytest.warns(CodegenCacheWarning, match="corrupt"):
        _lib, addrs = _ckernels.load_kernels(src, "msd")
    assert all(addrs)
    built = kcache.STATS["built"]
    twin = CompiledModel(model.kernels, model.key, True, model.source)
    np.testing.assert_array_equal(twin.rhs(0.1, [0.2, -0.3]), want)
    assert kcache.STATS["built"] == built  # the rebuilt library is a hit now


def test_unknown_backend_is_refused(S, compiled, monkeypatch):
    model = compiled("msd")
    monkeypatch.setenv("BONDLEG_KERNELS", "fortran")
    twin = CompiledModel(model.kernels, model.key, True, model.source)
    with pytest.raises(CodegenError, match="BONDLEG_KERNELS is 'fortran'; use one of auto, c, numba"):
        twin.rhs(0.0, [0.0, 0.0])


@needs_cc
def test_kernel_levels_agree_bit_for_bit(S, compiled, monkeypatch, rng, tmp_path):
    """-O0 (what a large kernel is built with) and -O1: the same doubles, two libraries."""
    from codegen import _ckernels

    model = compiled("double_pendulum")
    assert _ckernels.kernel_flags("x" * 10)[0] == "-O1"
    assert _ckernels.kernel_flags("x" * (_ckernels.LARGE_C_CHARS + 1))[0] == "-O0"
    mid = "x" * (_ckernels.LARGE_OUTPUTS_C_CHARS + 1)
    assert _ckernels.kernel_flags(mid)[0] == "-O1"
    assert _ckernels.kernel_flags(mid, hot=False)[0] == "-O0"
    monkeypatch.setenv("BONDLEG_CACHE_DIR", str(tmp_path / "cache"))
    twins = {}
    for level in ("O0", "O1"):
        monkeypatch.setenv("BONDLEG_KERNEL_OPT", level)
        twins[level] = _twin(model, monkeypatch, "c")
    # rhs (with events) and outputs at each level
    assert len(list((tmp_path / "cache" / "kernels").glob("bl_*.so"))) == 4
    for t, x, p, u in _points(model, rng):
        np.testing.assert_array_equal(twins["O0"].rhs(t, x, p=p, u=u),
                                      twins["O1"].rhs(t, x, p=p, u=u))
        np.testing.assert_array_equal(twins["O0"].outputs(t, x, p=p, u=u),
                                      twins["O1"].outputs(t, x, p=p, u=u))


def test_unknown_kernel_level_is_refused(monkeypatch):
    from codegen import _ckernels

    monkeypatch.setenv("BONDLEG_KERNEL_OPT", "O9")
    with pytest.raises(CodegenError, match="BONDLEG_KERNEL_OPT is 'O9'; use one of auto, O0, O1, O2"):
        _ckernels.kernel_flags("int x;")
