"""Planar N-link chains (mechanisms.chain model files) against an independent Lagrangian.

Reference: tests/reference/chain_lagrangian.py (hand-derived closed form, itself checked
here against sympy.physics.mechanics.LagrangesMethod for three links). For eight links
(16 states; the 8 x 8 dynamic block solved both unrolled and by loops in the kernel): the
mass matrix and forces of the derived system at random states, the compiled right-hand
side, and a 0.5 s trajectory against scipy's DOP853 on the reference at rtol 1e-13.
Measured: M 4.3e-16, F 2.4e-16 (relative to their largest entry), xdot 5.7e-15,
trajectory 2.4e-13 rad; tolerances 1e-10.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from tests.reference import chain_lagrangian as ref

N = 8


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    from codegen import compile_model
    from mechanisms.chain import write_chain
    from mechanisms.model_file import load_model

    path = write_chain(tmp_path_factory.mktemp("chain") / "chain8.toml", N)
    mech = load_model(path)
    system = mech.derive()
    return mech, system, compile_model(system)


@pytest.fixture(scope="module")
def looped(chain):
    """The same chain with its 8 x 8 block solved by loops (UNROLL_MAX = 0)."""
    from codegen import _symbolic as sym
    from codegen import compile_model

    old = sym.UNROLL_MAX
    sym.UNROLL_MAX = 0
    try:
        return compile_model(chain[1])
    finally:
        sym.UNROLL_MAX = old


def _split(model_or_system, x):
    names = list(model_or_system.state_names)
    q = np.array([x[names.index(f"link{k}_theta")] for k in range(1, N + 1)])
    w = np.array([x[names.index(f"link{k}_omega")] for k in range(1, N + 1)])
    return q, w


def _params(cm, p):
    idx = cm.param_index
    m = [p[idx[f"link{k}_m"]] for k in range(1, N + 1)]
    J = [p[idx[f"link{k}_J"]] for k in range(1, N + 1)]
    return m, J, p[idx["g"]]


def test_reference_closed_form_matches_lagranges_method():
    from sympy.physics.mechanics import (
        LagrangesMethod,
        Point,
        ReferenceFrame,
        RigidBody,
        dynamicsymbols,
        inertia,
    )

    n, ls, ms, Js, g = 3, [0.5, 0.7, 0.4], [1.0, 0.6, 1.4], [0.03, 0.05, 0.02], 9.81
    q = dynamicsymbols(f"q0:{n}")
    qd = [qi.diff() for qi in q]
    N_ = ReferenceFrame("N")
    O = Point("O")
    O.set_vel(N_, 0)
    bodies, loads, joint = [], [], O
    for k in range(n):
        F_ = N_.orientnew(f"F{k}", "Axis", [q[k], N_.z])
        F_.set_ang_vel(N_, qd[k] * N_.z)
        c = joint.locatenew(f"C{k}", ls[k] / 2 * F_.x)
        c.v2pt_theory(joint, N_, F_)
        bodies.append(RigidBody(f"B{k}", c, F_, ms[k], (inertia(F_, 0, 0, Js[k]), c)))
        loads.append((c, -ms[k] * g * N_.y))
        end = joint.locatenew(f"P{k}", ls[k] * F_.x)
        end.v2pt_theory(joint, N_, F_)
        joint = end
    L = sum(b.kinetic_energy(N_) for b in bodies)
    lm = LagrangesMethod(L, q, forcelist=loads, frame=N_)
    lm.form_lagranges_equations()
    rng = np.random.default_rng(3)
    for _ in range(5):
        qv, wv = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
        subs = {**dict(zip(q, qv)), **dict(zip(qd, wv))}
        Ms = np.array(lm.mass_matrix.subs(subs), dtype=float)
        Fs = np.array(lm.forcing.subs(subs), dtype=float)[:, 0]
        np.testing.assert_allclose(ref.mass_matrix(qv, ls, ms, Js), Ms, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(ref.forces(qv, wv, ls, ms, g), Fs, rtol=1e-12, atol=1e-13)


def test_chain_mass_matrix_and_forces_match_the_lagrangian(chain, looped, rng):
    _, system, cm = chain
    args = (system.t, *system.states, *system.inputs, *system.params)
    fM = sp.lambdify(args, system.M, "numpy", cse=True)
    fF = sp.lambdify(args, system.F, "numpy", cse=True)
    names = list(system.state_names)
    dyn = [names.index(f"link{k}_omega") for k in range(1, N + 1)]
    worst = [0.0, 0.0, 0.0]
    for _ in range(10):
        x = rng.uniform(-2.0, 2.0, system.n_states)
        p = cm.params(**{f"link{k}_m": float(rng.uniform(0.5, 1.5)) for k in range(1, N + 1)})
        m, J, g = _params(cm, p)
        q, w = _split(system, x)
        Mg = np.array(fM(0.0, *x, *p), dtype=float)
        Fg = np.array(fF(0.0, *x, *p), dtype=float)[:, 0]
        Mr = ref.mass_matrix(q, [0.5] * N, m, J)
        Fr = ref.forces(q, w, [0.5] * N, m, g)
        worst[0] = max(worst[0], np.abs(Mg[np.ix_(dyn, dyn)] - Mr).max() / np.abs(Mr).max())
        worst[1] = max(worst[1], np.abs(Fg[dyn] - Fr).max() / np.abs(Fr).max())
        acc = ref.accelerations(q, w, [0.5] * N, m, J, g)
        for model in (cm, looped):
            xd = model.rhs(0.0, x, p=p)
            worst[2] = max(worst[2], np.abs(xd[dyn] - acc).max() / max(1.0, np.abs(acc).max()))
            np.testing.assert_array_equal(
                xd[[names.index(f"link{k}_theta") for k in range(1, N + 1)]], w)
    assert cm.spec["solve"] == "unrolled" and looped.spec["solve"] == "loops"
    assert cm.spec["factorisation"] == looped.spec["factorisation"] == "LDLT"
    assert max(worst) < 1e-10, worst


def test_chain_trajectory_matches_the_lagrangian(chain):
    mech, _, cm = chain
    x0 = mech.state_vector(mech.initial_state(), cm.state_names)
    x0[[cm.state_index[f"link{k}_omega"] for k in range(1, N + 1)]] = np.linspace(-1, 1, N)
    p = cm.default_params()
    m, J, g = _params(cm, p)
    te = np.linspace(0.0, 0.5, 11)
    got = cm.simulate(x0, te, p=p, rtol=1e-12, atol=1e-13)
    assert got.status == 0, got.message
    q0, w0 = _split(cm, x0)

    def f(t, y):
        return np.concatenate([y[N:], ref.accelerations(y[:N], y[N:], [0.5] * N, m, J, g)])

    want = solve_ivp(f, (0, 0.5), np.concatenate([q0, w0]), method="DOP853", t_eval=te,
                     rtol=1e-13, atol=1e-14)
    q_got = np.stack([_split(cm, row)[0] for row in got.x])
    err = np.abs(q_got - want.y[:N].T).max()
    assert err < 1e-10, err
