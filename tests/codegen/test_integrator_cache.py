"""The model-independent integrators' cache: a hit, a miss, corrupt files rebuilt.

Each case runs in a fresh process (numba loads a cache once per process) on a
copy of the session's cache, and reads numba's own counters
(``dispatcher.stats.cache_hits`` / ``cache_misses``) and the one stderr line of
a first compile. The cheap entry point ``rhs_many`` stands in for the others
(same module, same cache mechanism).
"""

from __future__ import annotations

import json
import shutil
import textwrap

import numpy as np
import pytest

PROBE = textwrap.dedent("""
    import json, sys, warnings
    import numpy as np
    warnings.simplefilter("always")
    import codegen
    from codegen import integrators
    m = codegen.load_cached(KEY)
    assert m is not None, "model not in the cache"
    xd = m.rhs(0.3, [0.5, -0.2])
    d = integrators.READY["rhs_many"]
    print(json.dumps({"xd": list(map(float, xd)), "hits": sum(d.stats.cache_hits.values()),
                      "misses": sum(d.stats.cache_misses.values()),
                      "sympy": "sympy" in sys.modules}))
""")


@pytest.fixture
def cache_copy(compiled, kernel_cache_dir, tmp_path):
    """(copy of the session cache with msd and rhs_many compiled, the msd model)."""
    model = compiled("msd")
    model.rhs(0.0, [1.0, 0.0])  # rhs_many compiled and cached in the session cache
    dst = tmp_path / "cache"
    shutil.copytree(kernel_cache_dir, dst, copy_function=shutil.copy2)
    dst.chmod(0o700)
    return dst, model


def probe(run_python, root, key, **env):
    out, err = run_python(PROBE.replace("KEY", repr(key)),
                          env={"BONDLEG_CACHE_DIR": str(root), **env}, stderr=True)
    return json.loads(out.strip().splitlines()[-1]), err


def _files(root, entry):
    return sorted((root / "integrators" / "__pycache__").glob(f"bl_integrators_*.{entry}-*"))


def test_hit_loads_without_compiling_or_sympy(cache_copy, run_python):
    root, model = cache_copy
    want = model.rhs(0.3, [0.5, -0.2])
    got, err = probe(run_python, root, model.key)
    assert got["hits"] == 1 and got["misses"] == 0, got
    assert not got["sympy"], "loading a cached model imported sympy"
    assert "compiling" not in err and "Warning" not in err, err
    np.testing.assert_array_equal(got["xd"], want)


def test_miss_compiles_once_with_one_line_on_stderr(cache_copy, run_python):
    root, model = cache_copy
    for f in _files(root, "rhs_many"):
        f.unlink()
    got, err = probe(run_python, root, model.key)
    assert got["misses"] == 1 and got["hits"] == 0, got
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("bondleg: compiling the rhs evaluator once for this installation")
    assert f"{root / 'integrators'}" in lines[0] and "bondleg warmup" in lines[0]
    assert any(f.suffix == ".nbi" for f in _files(root, "rhs_many"))
    got2, err2 = probe(run_python, root, model.key)        # and now it is a hit
    assert got2["hits"] == 1 and got2["misses"] == 0 and "compiling" not in err2
    np.testing.assert_array_equal(got2["xd"], model.rhs(0.3, [0.5, -0.2]))


@pytest.mark.parametrize("which, damage", [
    ("nbi", "garbage"), ("nbi", "truncate"), ("nbc", "garbage"), ("nbc", "truncate")])
def test_corrupt_numba_file_is_rebuilt_with_a_warning(cache_copy, run_python, which, damage):
    root, model = cache_copy
    (target,) = [f for f in _files(root, "rhs_many") if f.suffix == f".{which}"][:1]
    data = target.read_bytes()
    target.write_bytes(b"\x80\x04not a pickle at all" if damage == "garbage"
                       else data[: len(data) // 2])
    got, err = probe(run_python, root, model.key)
    assert "CodegenCacheWarning" in err and "cannot be read" in err, err
    assert "deleting it and compiling again" in err
    np.testing.assert_array_equal(got["xd"], model.rhs(0.3, [0.5, -0.2]))
    got2, err2 = probe(run_python, root, model.key)        # rebuilt: a clean hit
    assert got2["hits"] == 1 and "Warning" not in err2, err2


def test_corrupt_kernel_numba_file_is_rebuilt(compiled, kernel_cache_dir, tmp_path, run_python):
    # the numba backend's kernels (used without a C compiler, or with BONDLEG_KERNELS=numba)
    model = compiled("msd")
    model.rhs(0.0, [1.0, 0.0])
    model._cfunc("rhs_c")
    root = tmp_path / "cache"
    shutil.copytree(kernel_cache_dir, root, copy_function=shutil.copy2)
    root.chmod(0o700)
    stem = model.path.stem
    files = sorted((root / "kernels" / "__pycache__").glob(f"{stem}.rhs_c-*.nbi"))
    assert files, "the kernel's cfunc was not cached"
    files[0].write_bytes(b"garbage")
    got, err = probe(run_python, root, model.key, BONDLEG_KERNELS="numba")
    assert "CodegenCacheWarning" in err and "kernel `rhs_c`" in err, err
    np.testing.assert_array_equal(got["xd"], model.rhs(0.3, [0.5, -0.2]))


def test_altered_integrator_module_is_rewritten(cache_copy, run_python):
    root, model = cache_copy
    (path,) = (root / "integrators").glob("bl_integrators_*.py")
    text = path.read_text()
    assert "SAFETY = 0.9" in text
    path.write_text(text.replace("SAFETY = 0.9", "SAFETY = 0.8"))
    got, err = probe(run_python, root, model.key)
    assert "differs from the installed source; rewriting it" in err, err
    assert path.read_text() == text
    assert got["misses"] == 1  # its numba cache went with the altered text
    np.testing.assert_array_equal(got["xd"], model.rhs(0.3, [0.5, -0.2]))


READ_ONLY = textwrap.dedent("""
    import json
    import numpy as np
    import codegen
    from codegen import integrators
    m = codegen.load_cached(KEY)
    x0, p, te = np.array([1.0, 0.0]), m.default_params(), np.linspace(0.0, 1.0, 11)
    X0, P = np.stack([x0, x0]), np.stack([p, p])
    ro = [a.copy() for a in (x0, p, te, X0, P)]
    for a in ro:
        a.flags.writeable = False
    r1, r2 = m.simulate(x0, te, p), m.simulate(ro[0], ro[2], ro[1])
    b1, b2 = m.simulate_batch(X0, te, P), m.simulate_batch(ro[3], ro[2], ro[4])
    print(json.dumps({"sigs": {n: len(integrators.READY[n].signatures)
                               for n in ("integrate", "integrate_batch")},
                      "equal": bool(np.array_equal(r1.x, r2.x) and np.array_equal(b1.x, b2.x))}))
""")


def test_read_only_arrays_do_not_compile_the_integrators_again(compiled, run_python):
    """numba types a read-only array apart from a writeable one; a read-only x0, p or t_eval
    (a cached array, a broadcast view) once cost a second 40 s compile of the integrators
    (a new user's first study did it). The same call with read-only inputs uses the one
    compiled signature."""
    model = compiled("msd")
    # (the compiled integrators: a plain run would take the C driver of first runs)
    out = run_python(READ_ONLY.replace("KEY", repr(model.key)), env={"BONDLEG_DRIVER": "numba"})
    got = json.loads(out.strip().splitlines()[-1])
    assert got["sigs"] == {"integrate": 1, "integrate_batch": 1}, got
    assert got["equal"]


def test_ctrl_c_inside_a_compiler_callback_is_kept():
    """llvmlite calls back into Python through ctypes while numba compiles; ctypes prints and
    drops a KeyboardInterrupt raised there. The integrators' compile keeps it and raises it
    when the compiler returns (a study interrupted while compiling the batch integrator ran
    to the end with status 0, its integrator cache deleted as if unreadable)."""
    import ctypes
    import signal

    from codegen.integrators import _ctrl_c_kept

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        cb = ctypes.CFUNCTYPE(None)(lambda: signal.raise_signal(signal.SIGINT))
        cb()  # dropped by ctypes: nothing reaches the caller
        with pytest.raises(KeyboardInterrupt):
            with _ctrl_c_kept() as hit:
                cb()
                assert hit == [signal.SIGINT]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with _ctrl_c_kept() as hit:  # no interrupt: nothing raised
            pass
        assert hit == []
    finally:
        signal.signal(signal.SIGINT, old)
