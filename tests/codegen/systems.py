"""Hand-written derived systems for the codegen tests (``M(x, p) xdot = F(x, u, p, t)``).

Each builder returns a :class:`bondgraph.system.DerivedSystem` written out by
hand with sympy, with closed forms or references noted where the tests use them.
"""

from __future__ import annotations

import sympy as sp

from bondgraph.system import DerivedSystem, StateInfo

t = sp.Symbol("t")


def make_system(name, states, params, defaults, M, F, *, inputs=(), outputs=None,
                default_exprs=None):
    """A DerivedSystem from symbol tuples and matrices; rates are named ``<state>_dot``."""
    states = tuple(states)
    rates = tuple(sp.Symbol(f"{s.name}_dot") for s in states)
    return DerivedSystem(
        name=name,
        states=states,
        state_info=tuple(StateInfo(s.name, "flow", name) for s in states),
        rates=rates,
        inputs=tuple(inputs),
        params=tuple(params),
        param_defaults=dict(defaults),
        t=t,
        M=sp.Matrix(M),
        F=sp.Matrix(F),
        outputs=dict(outputs or {}),
        param_default_exprs=dict(default_exprs or {}),
    )


def rate(system, name):
    return system.rates[system.state_names.index(name)]


def msd():
    """Mass-spring-damper: x' = v, m v' = -k x - c v.

    Closed form (underdamped, x(0) = x0, v(0) = 0): with a = c / 2m,
    wd = sqrt(k/m - a^2): x = x0 e^(-a t) (cos wd t + a/wd sin wd t).
    """
    x, v = sp.symbols("x v")
    m, c, k = sp.symbols("m c k")
    v_dot = sp.Symbol("v_dot")
    return make_system(
        "msd", (x, v), (m, c, k), {"m": 1.0, "c": 0.4, "k": 4.0},
        [[1, 0], [0, m]], [v, -k * x - c * v],
        outputs={"F_spring": -k * x, "F_inertia": m * v_dot, "P_damper": c * v**2})


def rlc():
    """Series RLC driven by a voltage input V: q' = i, L i' = V - R i - q/C.

    Closed form for V = V0 from rest (underdamped): a = R/2L, w0^2 = 1/LC,
    wd = sqrt(w0^2 - a^2): q = C V0 (1 - e^(-a t) (cos wd t + a/wd sin wd t)).
    """
    q, i = sp.symbols("q i")
    R, L, C = sp.symbols("R L C")
    V = sp.Symbol("V")
    return make_system(
        "rlc", (q, i), (R, L, C), {"R": 10.0, "L": 0.1, "C": 1e-3},
        [[1, 0], [0, L]], [i, V - R * i - q / C], inputs=(V,),
        outputs={"v_C": q / C, "v_R": R * i, "v_L": L * sp.Symbol("i_dot")})


def pendulum():
    """Pendulum in descriptor form: th' = w, m l^2 w' = -m g l sin th - b w."""
    th, w = sp.symbols("th w")
    m, l, g, b = sp.symbols("m l g b")
    return make_system(
        "pendulum", (th, w), (m, l, g, b), {"m": 1.0, "l": 0.5, "g": 9.81, "b": 0.05},
        [[1, 0], [0, m * l**2]], [w, -m * g * l * sp.sin(th) - b * w],
        outputs={"height": -l * sp.cos(th), "E": m * l**2 * w**2 / 2 - m * g * l * sp.cos(th)})


def van_der_pol():
    """Van der Pol: x' = y, y' = mu (1 - x^2) y - x (M = I, all rows kinematic)."""
    x, y = sp.symbols("x y")
    mu = sp.Symbol("mu")
    return make_system("vdp", (x, y), (mu,), {"mu": 1.0}, sp.eye(2),
                       [y, mu * (1 - x**2) * y - x])


def bouncing_ball():
    """Free fall: h' = v, m v' = -m g (the ground is an event h = 0).

    Closed form: h = h0 + v0 t - g t^2 / 2.
    """
    h, v = sp.symbols("h v")
    m, g = sp.symbols("m g")
    return make_system("ball", (h, v), (m, g), {"m": 0.2, "g": 9.81},
                       [[1, 0], [0, m]], [v, -m * g],
                       outputs={"KE": m * v**2 / 2, "a": sp.Symbol("v_dot")})


def double_pendulum():
    """Planar double pendulum (point masses plus rod inertias J1, J2 about the joints'
    mass points), states (th1, th2, w1, w2); M's dynamic block is full and symmetric::

        [(m1+m2) l1^2 + J1,   m2 l1 l2 cos(th1-th2)] [w1']   [-m2 l1 l2 w2^2 s12 - (m1+m2) g l1 sin th1]
        [m2 l1 l2 cos(th1-th2),   m2 l2^2 + J2     ] [w2'] = [ m2 l1 l2 w1^2 s12 - m2 g l2 sin th2       ]

    J1 = m1 l1^2 / 12 and J2 = m2 l2^2 / 12 are derived defaults.
    """
    th1, th2, w1, w2 = sp.symbols("th1 th2 w1 w2")
    m1, m2, l1, l2, g, J1, J2 = sp.symbols("m1 m2 l1 l2 g J1 J2")
    c12 = sp.cos(th1 - th2)
    s12 = sp.sin(th1 - th2)
    M = sp.Matrix([
        [1, 0, 0, 0],
        [0, 1, 0, 0],
        [0, 0, (m1 + m2) * l1**2 + J1, m2 * l1 * l2 * c12],
        [0, 0, m2 * l1 * l2 * c12, m2 * l2**2 + J2],
    ])
    F = sp.Matrix([
        w1, w2,
        -m2 * l1 * l2 * w2**2 * s12 - (m1 + m2) * g * l1 * sp.sin(th1),
        m2 * l1 * l2 * w1**2 * s12 - m2 * g * l2 * sp.sin(th2),
    ])
    w1d, w2d = sp.symbols("w1_dot w2_dot")
    E = (((m1 + m2) * l1**2 + J1) * w1**2 / 2 + (m2 * l2**2 + J2) * w2**2 / 2
         + m2 * l1 * l2 * c12 * w1 * w2 - (m1 + m2) * g * l1 * sp.cos(th1)
         - m2 * g * l2 * sp.cos(th2))
    return make_system(
        "double_pendulum", (th1, th2, w1, w2), (m1, m2, l1, l2, g, J1, J2),
        {"m1": 1.0, "m2": 0.8, "l1": 0.5, "l2": 0.4, "g": 9.81,
         "J1": 1.0 * 0.5**2 / 12, "J2": 0.8 * 0.4**2 / 12},
        M, F,
        outputs={"E": E, "tip_y": -l1 * sp.cos(th1) - l2 * sp.cos(th2),
                 "acc_sum": w1d + w2d},
        default_exprs={"J1": m1 * l1**2 / 12, "J2": m2 * l2**2 / 12})


def two_mass():
    """Two masses on springs, states (x1, x2, v1, v2), M = diag(1, 1, m1, m2).

    M is singular when m2 = 0 (the row of v2).
    """
    x1, x2, v1, v2 = sp.symbols("x1 x2 v1 v2")
    m1, m2, k1, k2, c = sp.symbols("m1 m2 k1 k2 c")
    return make_system(
        "two_mass", (x1, x2, v1, v2), (m1, m2, k1, k2, c),
        {"m1": 1.0, "m2": 0.5, "k1": 100.0, "k2": 50.0, "c": 0.3},
        sp.diag(1, 1, m1, m2),
        [v1, v2, -k1 * x1 + k2 * (x2 - x1) - c * v1, -k2 * (x2 - x1) - c * v2])


def nonsymmetric():
    """A dynamic block that is not symmetric, coupled to a kinematic rate::

        q' = v1
        a cos(q) q' + m1 v1' + c1 v2' = -k q - b v1 + u
        c2 v1' + m2 v2' = -k v2 + sin(t)
    """
    q, v1, v2 = sp.symbols("q v1 v2")
    a, m1, m2, c1, c2, k, b = sp.symbols("a m1 m2 c1 c2 k b")
    uu = sp.Symbol("u")
    return make_system(
        "nonsym", (q, v1, v2), (a, m1, m2, c1, c2, k, b),
        {"a": 0.3, "m1": 2.0, "m2": 1.5, "c1": 0.4, "c2": -0.7, "k": 3.0, "b": 0.2},
        [[1, 0, 0], [a * sp.cos(q), m1, c1], [0, c2, m2]],
        [v1, -k * q - b * v1 + uu, -k * v2 + sp.sin(t)], inputs=(uu,),
        outputs={"y": q * sp.Symbol("v2_dot") + uu})


def integrator():
    """x' = u: x(t) is the integral of the piecewise-linear input table."""
    x = sp.Symbol("x")
    uu = sp.Symbol("u")
    return make_system("integrator", (x,), (), {}, [[1]], [uu], inputs=(uu,))


def blowup():
    """x' = x^2, x(0) = 1: x = 1 / (1 - t) blows up at t = 1."""
    x = sp.Symbol("x")
    return make_system("blowup", (x,), (), {}, [[1]], [x**2])


def robertson():
    """Robertson's chemical kinetics (stiff; Hairer & Wanner II, IV.1), M = I.

    a' = -k1 a + k3 b c,  b' = k1 a - k3 b c - k2 b^2,  c' = k2 b^2,
    k1 = 0.04, k2 = 3e7, k3 = 1e4; a + b + c is conserved.
    """
    a, b, c = sp.symbols("a b c")
    k1, k2, k3 = sp.symbols("k1 k2 k3")
    return make_system("robertson", (a, b, c), (k1, k2, k3), {"k1": 0.04, "k2": 3e7, "k3": 1e4},
                       sp.eye(3), [-k1 * a + k3 * b * c, k1 * a - k3 * b * c - k2 * b**2,
                                   k2 * b**2])


def bidiagonal9():
    """Nine states, x_i' = -a_i x_i + x_(i+1), x_9' = -a_9 x_9, a_i = i / 2 (M = I): the
    exact solution is expm(A t) x0; 9 states take the integrators' vectorised output rows
    (8 states or more), with an odd remainder. Output: s = the sum of the states."""
    xs = sp.symbols("x1:10")
    a = [sp.Rational(i, 2) for i in range(1, 10)]
    F = [-a[i] * xs[i] + (xs[i + 1] if i < 8 else 0) for i in range(9)]
    return make_system("bidiagonal9", xs, (), {}, sp.eye(9), F, outputs={"s": sum(xs)})


ALL = {
    "msd": msd, "rlc": rlc, "pendulum": pendulum, "vdp": van_der_pol, "ball": bouncing_ball,
    "double_pendulum": double_pendulum, "two_mass": two_mass, "nonsym": nonsymmetric,
    "integrator": integrator, "blowup": blowup, "robertson": robertson,
    "bidiagonal9": bidiagonal9,
}


class EventSpecs:
    """Compile-time events used by the tests."""

    from codegen.generate import EventSpec as _E

    ground = _E("ground", "h", terminal=True, direction=-1)
