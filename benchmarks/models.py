"""Benchmark models as derived systems.

``double_pendulum()`` is written out by hand (point masses plus rod inertias,
mass-matrix form with a full symmetric 2x2 dynamic block)::

    th1' = w1, th2' = w2
    [(m1+m2) l1^2 + J1, m2 l1 l2 c12] [w1']   [-m2 l1 l2 w2^2 s12 - (m1+m2) g l1 sin th1]
    [m2 l1 l2 c12,      m2 l2^2 + J2] [w2'] = [ m2 l1 l2 w1^2 s12 - m2 g l2 sin th2       ]

``get(name)`` returns it for ``"double_pendulum"`` and otherwise asks the
model registry (``bondleg.runtime.get_model``), so the bond-graph models can be
benchmarked by name.
"""

from __future__ import annotations

import sympy as sp

from bondgraph.system import DerivedSystem, StateInfo


def double_pendulum() -> DerivedSystem:
    th1, th2, w1, w2 = sp.symbols("th1 th2 w1 w2")
    m1, m2, l1, l2, g, J1, J2 = sp.symbols("m1 m2 l1 l2 g J1 J2")
    c12, s12 = sp.cos(th1 - th2), sp.sin(th1 - th2)
    M = sp.Matrix([[1, 0, 0, 0], [0, 1, 0, 0],
                   [0, 0, (m1 + m2) * l1**2 + J1, m2 * l1 * l2 * c12],
                   [0, 0, m2 * l1 * l2 * c12, m2 * l2**2 + J2]])
    F = sp.Matrix([w1, w2,
                   -m2 * l1 * l2 * w2**2 * s12 - (m1 + m2) * g * l1 * sp.sin(th1),
                   m2 * l1 * l2 * w1**2 * s12 - m2 * g * l2 * sp.sin(th2)])
    states = (th1, th2, w1, w2)
    return DerivedSystem(
        name="double_pendulum", states=states,
        state_info=tuple(StateInfo(s.name, "flow", "bench") for s in states),
        rates=tuple(sp.Symbol(f"{s.name}_dot") for s in states), inputs=(),
        params=(m1, m2, l1, l2, g, J1, J2),
        param_defaults={"m1": 1.0, "m2": 0.8, "l1": 0.5, "l2": 0.4, "g": 9.81,
                        "J1": 1.0 * 0.5**2 / 12, "J2": 0.8 * 0.4**2 / 12},
        t=sp.Symbol("t"), M=M, F=F,
        outputs={"tip_y": -l1 * sp.cos(th1) - l2 * sp.cos(th2)},
        param_default_exprs={"J1": m1 * l1**2 / 12, "J2": m2 * l2**2 / 12})


def get(name: str) -> DerivedSystem:
    if name == "double_pendulum":
        return double_pendulum()
    from bondleg.runtime import get_model

    return get_model(name)
