"""Generated kernels against a lambdified numpy reference of the same equations.

Reference: ``xdot = numpy.linalg.solve(M(x, p), F(x, u, p, t))`` with M and F
lambdified (numpy), outputs lambdified with the rates substituted. Tolerance:
1e-12 relative to the magnitude of the reference vector, at 25 seeded random
points per system.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from codegen import CodegenError

NAMES = ["msd", "rlc", "pendulum", "vdp", "ball", "double_pendulum", "two_mass", "nonsym",
         "integrator"]


def reference(system):
    args = (system.t, *system.states, *system.inputs, *system.params)
    fM = sp.lambdify(args, system.M, "numpy")
    fF = sp.lambdify(args, system.F, "numpy")
    fy = sp.lambdify((*args, *system.rates), list(system.outputs.values()), "numpy")

    def rhs(t, x, u, p):
        a = (t, *x, *u, *p)
        return np.linalg.solve(np.array(fM(*a), dtype=float), np.array(fF(*a), dtype=float)[:, 0])

    def outputs(t, x, u, p):
        xd = rhs(t, x, u, p)
        return np.array(fy(t, *x, *u, *p, *xd), dtype=float)

    return rhs, outputs


def random_point(model, rng):
    x = rng.uniform(-1.5, 1.5, model.n_states)
    p = model.default_params() * rng.uniform(0.5, 1.5, model.n_params)
    u = rng.uniform(-1, 1, model.n_inputs)
    t = float(rng.uniform(0, 2))
    return t, x, u, p


@pytest.mark.parametrize("name", NAMES)
def test_rhs_and_outputs_match_lambdify(name, S, compiled, rng):
    system = S.ALL[name]()
    model = compiled(name)
    ref_rhs, ref_out = reference(system)
    for i in range(25):
        t, x, u, p = random_point(model, rng)
        want = ref_rhs(t, x, u, p)
        got = model.rhs(t, x, p=p, u=u)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()),
                                   err_msg=f"{name} point {i}")
        if model.n_outputs:
            want_y = ref_out(t, x, u, p)
            got_y = model.outputs(t, x, p=p, u=u)
            np.testing.assert_allclose(
                got_y, want_y, rtol=0, atol=1e-12 * max(1.0, np.abs(want_y).max()),
                err_msg=f"{name} outputs point {i}")


def test_factorisation_choice(compiled):
    assert compiled("double_pendulum").spec["factorisation"] == "LDLT"
    assert compiled("nonsym").spec["factorisation"] == "LU"
    assert compiled("vdp").spec["factorisation"] == "none"
    assert compiled("double_pendulum").spec["kinematic_rows"] == [0, 1]


def test_numerically_symmetric_block_uses_ldlt(S):
    from codegen._symbolic import is_symmetric

    a, b = sp.symbols("a b")
    # the same entry written two ways: structurally different, numerically equal
    A = sp.Matrix([[a, sp.sin(a) * sp.cos(b)], [(sp.sin(a + b) + sp.sin(a - b)) / 2, b]])
    assert is_symmetric(A)
    assert not is_symmetric(sp.Matrix([[a, b], [a, b]]))


def test_kernel_docstring_lists_order(compiled):
    doc = compiled("double_pendulum").kernels.rhs.__doc__
    assert "0: th1, 1: th2, 2: w1, 3: w2" in doc
    assert "0: m1, 1: m2, 2: l1, 3: l2, 4: g, 5: J1, 6: J2" in doc


def test_parameters_are_runtime_arguments(compiled):
    model = compiled("two_mass")
    x = np.array([0.1, -0.2, 0.3, 0.0])
    for m2 in (0.5, 2.0, 1e-3):
        model.rhs(0.0, x, p=model.params(m2=m2))
    from codegen import integrators

    assert len(integrators.module().rhs_many.signatures) == 1  # one compilation for every p


def test_singular_mass_matrix_names_state(compiled):
    model = compiled("two_mass")
    with pytest.raises(CodegenError, match=r"state `v2` \(index 3\)"):
        model.rhs(0.0, np.zeros(4), p=model.params(m2=0.0))
    res = model.simulate([0.1, 0, 0, 0], np.linspace(0, 1, 11), p=model.params(m2=0.0))
    assert res.status == -1 and not res.success
    assert "`v2`" in res.message
    assert res.x.shape == (1, 4) and np.all(np.isfinite(res.x))


def test_params_overrides_and_derived_defaults(compiled):
    model = compiled("double_pendulum")
    idx = model.param_index
    p = model.params(m1=3.0, l1=2.0)
    assert p[idx["J1"]] == pytest.approx(3.0 * 2.0**2 / 12, rel=1e-15)
    assert p[idx["J2"]] == pytest.approx(0.8 * 0.4**2 / 12, rel=1e-15)
    p = model.params(m1=3.0, J1=0.7)
    assert p[idx["J1"]] == 0.7
    np.testing.assert_array_equal(model.default_params(), model.params())


def test_unknown_parameter_is_named(compiled):
    model = compiled("double_pendulum")
    with pytest.raises(CodegenError, match=r"`mass1`.*valid parameters: m1, m2, l1"):
        model.params(mass1=1.0)
    with pytest.raises(CodegenError, match=r"parameter `m1` must be finite"):
        model.params(m1=float("nan"))


@pytest.mark.parametrize("bad, match", [
    ([0.0, 0.0, 0.0], r"`x0` has 3 entries; the model has 4 states \(th1, th2, w1, w2\)"),
    (np.zeros((2, 2)), r"`x0` has shape \(2, 2\)"),
])
def test_bad_x0_message(bad, match, compiled):
    with pytest.raises(CodegenError, match=match):
        compiled("double_pendulum").simulate(bad, [0.0, 1.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(t_eval=[0.0, 1.0, 0.5]), "strictly increasing"),
    (dict(t_eval=[0.0, 1.0], method="bdf"), "unknown `method` 'bdf'"),
    (dict(t_eval=[0.0, 1.0], rtol=-1.0), "`rtol` must be positive"),
    (dict(t_eval=[0.0, 1.0], events={"nope": {}}), "unknown event `nope`"),
    (dict(t_eval=[0.0, 1.0], p=np.ones(3)), r"`p` has 3 entries; the model has 7 parameters"),
])
def test_bad_arguments(kwargs, match, compiled):
    with pytest.raises(CodegenError, match=match):
        compiled("double_pendulum").simulate([0.1, 0, 0, 0], **kwargs)


def test_unknown_symbol_is_named(S):
    from codegen import compile_model

    system = S.msd()
    g = sp.Symbol("g")
    bad = S.make_system("bad", system.states, system.params, system.param_defaults,
                        system.M, system.F + sp.Matrix([0, g]))
    with pytest.raises(CodegenError, match=r"F\[1\] contains `g`"):
        compile_model(bad)


def test_codegen_imports_without_numba(run_python):
    code = ("import sys, codegen, codegen.generate, codegen.cache, codegen.model, "
            "codegen.c_export, codegen.errors\n"
            "assert 'numba' not in sys.modules, 'numba imported'\n")
    run_python(code)


def test_import_and_cached_load_without_sympy_or_matplotlib(compiled, run_python):
    """`import codegen` imports neither; loading a cached model and simulating adds neither
    (nor numba: the C kernels and the C driver of a first run, codegen._cdrive; numba only
    without a C compiler)."""
    from codegen import _ckernels

    model = compiled("msd")
    model.simulate([1.0, 0.0], [0.0, 0.5])
    code = ("import sys\n"
            "import codegen\n"
            "heavy = ('sympy', 'matplotlib', 'numba', 'scipy')\n"
            "assert not [m for m in heavy if m in sys.modules], sys.modules.keys()\n"
            f"m = codegen.load_cached({model.key!r})\n"
            "r = m.simulate([1.0, 0.0], [0.0, 0.5])\n"
            "print(r.status, 'sympy' in sys.modules, 'matplotlib' in sys.modules, "
            "'numba' in sys.modules, m.cache_hit)\n")
    numba = "True" if _ckernels.compiler_identity() is None else "False"
    assert run_python(code).split() == ["0", "False", "False", numba, "True"]


def test_a_changed_generator_never_loads_the_former_modules(monkeypatch, S):
    """The module key covers codegen's own source (an upgrade that changed the generator but
    not GENERATOR_VERSION); the integrators' key does not (their own source is in it)."""
    import hashlib
    from pathlib import Path

    from codegen import _versions, integrators
    from codegen.generate import model_key, normalize_events

    h = hashlib.sha256()
    for path in sorted((Path(_versions.__file__).parent).glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    assert _versions.versions()["codegen"] == h.hexdigest()[:20]  # computed independently
    system = S.msd()
    evs = normalize_events(system, None)
    before, integ = model_key(system, evs), integrators._digest()
    monkeypatch.setattr(_versions, "codegen_digest", lambda: "0" * 20)
    assert model_key(system, evs) != before
    assert integrators._digest() == integ


@pytest.mark.parametrize("doc", ['"""plain"""', '"""a \'\'\' in it"""'])
def test_the_numba_half_compiles_with_the_files_line_numbers(tmp_path, doc):
    """codegen._lazyjit: the kept text runs when asked for; a function's first line is its
    line in the file (text a raw string cannot hold goes on one escaped line instead)."""
    import importlib.util

    from codegen import _lazyjit

    text = f"def f():\n    {doc}\n    return 42\n"
    path = tmp_path / "m.py"
    path.write_text("X = 1\n" + _lazyjit.numba_section(text))
    spec = importlib.util.spec_from_file_location("lazy_m", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert "f" not in mod.__dict__  # not compiled at import
    assert _lazyjit.materialize(mod).f() == 42
    lines = path.read_text().splitlines()
    if "'''" not in doc:
        assert lines[mod.f.__code__.co_firstlineno - 1] == "def f():"
