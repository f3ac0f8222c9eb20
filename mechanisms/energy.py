"""The energy roles of a mechanism's sources: weights and point springs are potentials.

A mechanism's bond graph (:meth:`mechanisms.mechanism.Mechanism.build_graph`)
puts every body's weight ``-m g`` as an effort source on its vertical velocity,
and a spring or damper between two points as effort sources at the points. For
the energy outputs (:mod:`bondgraph.energy`) the weights' work is the gravity
potential ``m g y`` of each centre of mass, a point spring's work its elastic
energy ``int f dq`` over its stretch ``q = L - rest``, and a point damper's
power is dissipated. Joint springs and contacts are C elements, joint dampers
and contact dampers R elements: the graph gives their energy by itself.

:func:`energy_roles` writes these roles in the derived system's names (the
text :func:`bondgraph.expressions.parse_expression` reads back).
"""

from __future__ import annotations

import sympy as sp

from bondgraph.expressions import contract_str
from bondgraph.graph import LAW_SYMBOLS

from .contacts import energy_roles as part_roles

__all__ = ["energy_roles"]


def _mass_param(mech, body) -> str:
    """The parameter that is a body's mass in its graph (as ``Mechanism.build_graph`` binds it)."""
    m = body.mass
    return m if isinstance(m, str) and m in mech.parameters else f"{body.name}_m"


def _sides(pair):
    return [(side, ref) for side, ref in (("a", pair[0]), ("b", pair[1]))
            if ref.split(".")[0] != "ground"]


def energy_roles(mech) -> dict:
    """``{"potentials": {label: (kind, text, elements)}, "dissipative": {label: elements}}``.

    Parameters
    ----------
    mech : mechanisms.mechanism.Mechanism

    Returns
    -------
    dict
        The form :attr:`bondgraph.model.ModelSpec.energy` takes.
    """
    kin = mech.kinematics
    g = sp.Symbol("g", real=True)
    pots, diss = {}, {}
    for b in mech.bodies:
        m = sp.Symbol(_mass_param(mech, b), real=True)
        y = kin.com(b.name)[1]
        pots[f"{b.name}.gravity"] = ("gravity", contract_str(m * g * y), (f"{b.name}.gravity",))
    ns = mech._quantities(rates=True)
    pn = mech._param_names()
    for s, nm in zip(mech.springs, mech._names_of["springs"]):
        if s.between is None:
            continue
        q = mech._length(s.between, ns) - mech._parse(s.rest, pn, f"{s.path}.rest")
        if s.law is not None:
            z = sp.Dummy("z", real=True)
            law = mech._law(s.law, "q", s.path).xreplace({LAW_SYMBOLS["q"]: z})
            V = sp.integrate(law, (z, 0, q))
            if V.has(sp.Integral):
                continue  # no closed form: its sources stay power in
        else:
            V = mech._parse(s.stiffness, pn, f"{s.path}.stiffness") * q ** 2 / 2
        els = tuple(f"{nm}_{side}{ax}" for side, _ in _sides(s.between) for ax in "xy")
        pots[nm] = ("elastic", contract_str(V), els)
    for d, nm in zip(mech.dampers, mech._names_of["dampers"]):
        if d.between is not None:
            diss[nm] = tuple(f"{nm}_{side}{ax}" for side, _ in _sides(d.between) for ax in "xy")
    more_pots, more_diss = part_roles(mech, ns)
    pots.update(more_pots)
    diss.update(more_diss)
    return {"potentials": pots, "dissipative": diss}
