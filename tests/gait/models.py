"""Hybrid models for the tests of ``bondleg gait``, built in Python (not shipped).

- :func:`slip_runner`: the spring-mass runner of Seyfarth et al. (2002) as a ModelSpec with
  a hybrid phase ``run`` (flight, stance), the section ``apex``, states ``body_x, body_y,
  body_vx, body_vy``, the output ``energy``, parameters ``m, l0, k, g, alpha`` (and the mode
  flags ``foot_x``, ``stance``). Its equations are those of tests/codegen/hybrid_models.py.
- :func:`compass_walker`: the passive compass-gait walker on a 3 degree slope (Goswami,
  Thuilot & Espiau 1998) as a ModelSpec with a hybrid phase ``walk``: the pinned walker's
  Lagrange equations for point masses, the swing foot passing the stance foot (``cross``), then
  heel strike (``heel-strike``): a plastic impact solved as one linear system from the
  floating-base mass matrix and the landing foot's Jacobian, and the swap of the legs.

``bondleg gait`` reads gait metadata from a ``gait`` attribute of the spec (or of the hybrid
phase) when a model declares it: :class:`GaitSpec` adds that field, as a model file's spec
may. Each builder takes ``declare`` to build the spec with or without it.

When the shipped model files ``slip-runner`` and ``compass-walker`` exist, :func:`shipped`
gives their names, and the tests run against them instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import sympy as sp

from bondgraph.model import EventDef, Guard, Hybrid, LinearReset, Mode, ModelSpec, ParameterSet

HERE = Path(__file__).resolve()


@dataclass(frozen=True)
class GaitSpec(ModelSpec):
    """A ModelSpec with the gait metadata ``bondleg gait`` reads when a model declares it."""

    gait: Mapping = field(default_factory=dict)


def builder_ref(name: str) -> str:
    """``--model`` text of one of these builders (a Python builder path)."""
    return f"{HERE}:{name}"


def shipped(name: str):
    """The shipped model `name` (``slip-runner``, ``compass-walker``) if it exists, else None."""
    from bondgraph.errors import ModelError
    from bondleg.models import resolve_spec

    try:
        resolve_spec(name)
    except ModelError:
        return None
    return name


def _spec(cls, **kw):
    return cls(**kw)


def slip_runner(declare: bool = True) -> ModelSpec:
    """The spring-mass runner (k = 20 kN/m, alpha = 1.2 rad; apex y = 1 m, vx = 5 m/s)."""
    from tests.codegen.hybrid_models import slip

    system, events, hybrid = slip()
    run = Hybrid("run", modes=hybrid.modes, transitions=hybrid.transitions,
                 section="apex", t_max=20.0)
    kw = dict(
        name="slip-runner", description="spring-mass runner (built in Python for the tests)",
        build=lambda: system,
        parameter_sets={"default": ParameterSet(
            "default", initial_states={"default": {"body_y": 1.0, "body_vx": 5.0}})},
        phases={"run": run},
        events={k: EventDef(v["expr"], v["terminal"], v["direction"]) for k, v in
                events.items()})
    if declare:
        return GaitSpec(**kw, gait={"ignore": ("body_x",), "hold": {"energy": "body_vx"}})
    return ModelSpec(**kw)


def slip_runner_plain() -> ModelSpec:
    """The runner without gait metadata (``--ignore`` and ``--hold`` as flags)."""
    return slip_runner(declare=False)


def _walker_system():
    from tests.codegen.systems import make_system

    q1, q2, w1, w2 = sp.symbols("th_st th_sw dth_st dth_sw")
    m, m_h, a, b, gamma, g = sp.symbols("m m_h a b gamma g")
    l = a + b
    s1, c1, s2, c2 = sp.sin(q1), sp.cos(q1), sp.sin(q2), sp.cos(q2)
    # points (foot of the stance leg at the origin), angles from the vertical, foot -> hip
    JH = sp.Matrix([[l * c1, 0], [-l * s1, 0]])
    Jst = sp.Matrix([[a * c1, 0], [-a * s1, 0]])
    Jsw = sp.Matrix([[l * c1, -b * c2], [-l * s1, b * s2]])
    M2 = m_h * JH.T * JH + m * Jst.T * Jst + m * Jsw.T * Jsw
    aH = sp.Matrix([-l * s1 * w1**2, -l * c1 * w1**2])
    ast = sp.Matrix([-a * s1 * w1**2, -a * c1 * w1**2])
    asw = aH + sp.Matrix([b * s2 * w2**2, b * c2 * w2**2])
    dV = sp.Matrix([-g * s1 * (m_h * l + m * a + m * l), g * m * b * s2])
    F2 = -(m_h * JH.T * aH + m * Jst.T * ast + m * Jsw.T * asw) - dV
    M = sp.zeros(4, 4)
    M[0, 0] = M[1, 1] = 1
    M[2:, 2:] = M2
    qd = sp.Matrix([w1, w2])
    V = g * (m_h * l * c1 + m * a * c1 + m * (l * c1 - b * c2))
    energy = (qd.T * M2 * qd)[0] / 2 + V
    return make_system(
        "compass_walker_test", (q1, q2, w1, w2), (m, m_h, a, b, gamma, g),
        {"m": 5.0, "m_h": 10.0, "a": 0.5, "b": 0.5, "gamma": 0.05235987755982989, "g": 9.81},
        M, [w1, w2, F2[0], F2[1]], outputs={"energy": energy})


def _impact() -> LinearReset:
    """``Mf (qfd+ - qfd-) = J^T Lambda, J qfd+ = 0`` in ``qf = (x_hip, y_hip, th_st, th_sw)``.

    The unknowns after the swap of the legs: the old swing leg's rate is the new ``dth_st``,
    the old stance leg's the new ``dth_sw``; ``vxh, vyh`` the hip velocity and ``Lx, Ly`` the
    impulse on the landing foot are auxiliary.
    """
    l = "(a + b)"
    mt = "(m_h + 2*m)"
    Mf = [[mt, "0", "-m*b*cos(th_st)", "-m*b*cos(th_sw)"],
          ["0", mt, "m*b*sin(th_st)", "m*b*sin(th_sw)"],
          ["-m*b*cos(th_st)", "m*b*sin(th_st)", "m*b**2", "0"],
          ["-m*b*cos(th_sw)", "m*b*sin(th_sw)", "0", "m*b**2"]]
    J = [["1", "0", "0", f"-{l}*cos(th_sw)"], ["0", "1", "0", f"{l}*sin(th_sw)"]]
    A = [row + [f"-({J[0][i]})", f"-({J[1][i]})"] for i, row in enumerate(Mf)]
    A += [J[0] + ["0", "0"], J[1] + ["0", "0"]]
    qd = [f"{l}*cos(th_st)*dth_st", f"-{l}*sin(th_st)*dth_st", "dth_st", "dth_sw"]
    b = [" + ".join(f"({Mf[i][j]})*({qd[j]})" for j in range(4)) for i in range(4)] + ["0", "0"]
    return LinearReset(unknowns=("vxh", "vyh", "dth_sw", "dth_st", "Lx", "Ly"),
                       A=tuple(tuple(r) for r in A), b=tuple(b))


def compass_walker(declare: bool = False) -> ModelSpec:
    """The compass-gait walker; its default state is near the period-one gait."""
    system = _walker_system()
    walk = Hybrid("walk", modes=(
        Mode("early", events={"fell": {}}), Mode("late", events={"fell": {}})),
        transitions=(Guard("early", "cross", "late", name="cross"),
                     Guard("late", "heel_strike", "early",
                           reset={"th_st": "th_sw", "th_sw": "th_st"}, solve=_impact(),
                           name="heel-strike")),
        section="heel_strike", t_max=10.0)
    events = {
        "cross": EventDef("sin(th_st - gamma) - sin(th_sw - gamma)", False, 1),
        "heel_strike": EventDef("th_st + th_sw - 2*gamma", False, 1),
        "fell": EventDef("cos(th_st) - 0.05", True, -1)}
    kw = dict(
        name="compass-walker", description="compass-gait walker (built in Python for the tests)",
        build=lambda: system,
        parameter_sets={"default": ParameterSet("default", initial_states={"default": {
            "th_st": -0.22, "th_sw": 2 * 0.05235987755982989 + 0.22, "dth_st": 1.1,
            "dth_sw": 0.38}})},
        phases={"walk": walk}, events=events)
    if declare:
        return GaitSpec(**kw, gait={"section": "heel_strike"})
    return ModelSpec(**kw)
