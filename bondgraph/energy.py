"""Energy of a bond graph: stored energy, the power that enters and the power dissipated.

:func:`energy_outputs` gives, as expressions of a derived system's names (the
outputs compiled beside ``e_``/``f_``/``P_`` of every bond)::

    energy_kinetic        sum over I elements of  int f dp  (linear: I f^2 / 2)
    energy_gravity        sum of the declared potentials of kind "gravity"
    energy_elastic        sum over C elements of  int e dq  (linear: k q^2 / 2), and the
                          declared potentials of kind "elastic" (springs written as sources)
    energy_potential      energy_gravity + energy_elastic
    energy_total          energy_kinetic + energy_potential
    energy_rate           the stored energy's rate: the power into every I and C element,
                          and minus the power out of the sources that a potential stands for
    power_in              sum of power_in_<source>
    power_in_<source>     the power out of each other source (Se, Sf) into the graph
    power_dissipated      sum of power_dissipated_<element>
    power_dissipated_<R>  the power into each resistor, and into each group of sources declared
                          dissipative (a damper between two points, by its label)

Names use ``_`` (not ``.``): an output name is an identifier everywhere it goes (the
safe parser, the CSV header read back by others, the generated C and the FMU's
variables), and element names are sanitised the same way as bond names
(``thigh.gravity`` -> ``thigh_gravity``).

The balance ``energy_rate = power_in - power_dissipated`` holds at every instant
when the derivation is right (the junctions, transformers and gyrators conserve
power, and the algebraic loops are solved consistently); how well it closes along
a run is a check of the equations, and ``energy_total``'s own derivative is a
check of the energy expressions.

A source whose work is stored as potential energy (gravity ``-m g`` on a body's
vertical velocity, a spring between two points written as forces) is declared in
`roles`: ``{"potentials": {label: (kind, expression, elements)}, "dissipative":
{label: elements}}``, each expression in the system's names.
"""

from __future__ import annotations

import sympy as sp

from .errors import ModelError
from .expressions import parse_expression
from .graph import LAW_SYMBOLS, sanitize

__all__ = ["energy_outputs", "ENERGY_NAMES", "EnergyUnavailable", "parse_roles"]

#: the totals, always present when a model has energy outputs
ENERGY_NAMES = ("energy_kinetic", "energy_gravity", "energy_elastic", "energy_potential",
                "energy_total", "energy_rate", "power_in", "power_dissipated")


class EnergyUnavailable(ModelError):
    """The energy of a graph cannot be written (an element's law has no closed integral, ...)."""


def _bond_of(system, name: str):
    """``(bond record, sign)`` of a one-port element: sign +1 when the bond points into it."""
    found = [(b, +1 if b["head"] == name else -1) for b in system.bonds
             if b["head"] == name or b["tail"] == name]
    if len(found) != 1:
        raise EnergyUnavailable(f"element {name!r} has {len(found)} bonds; a one-port has one")
    return found[0]


def _flow(system, b):
    return system.outputs[f"f_{sanitize(b['name'])}"]


def _power(system, b):
    return system.outputs[f"P_{sanitize(b['name'])}"]


def _integral(law, var, upper, what):
    s = sp.Dummy("s", real=True)
    try:
        v = sp.integrate(law.xreplace({var: s}), (s, 0, upper))
    except Exception as err:  # noqa: BLE001 - sympy raises many kinds for laws it cannot integrate
        raise EnergyUnavailable(f"{what}: its law {law} has no integral sympy can write "
                                f"({type(err).__name__})") from None
    if v.has(sp.Integral):
        raise EnergyUnavailable(f"{what}: its law {law} has no closed-form integral")
    return v


def _stored(el, system, state_of):
    """The energy stored in an I or C element, as an expression of the system's names."""
    what = f"{el.kind} {el.name!r}"
    if el.kind == "I":
        if el.inertance is not None:
            b, _ = _bond_of(system, el.name)
            return el.inertance * _flow(system, b) ** 2 / 2
        if el.name not in state_of:
            raise EnergyUnavailable(f"{what}: a nonlinear inertia in derivative causality has no "
                                    "momentum state to write its energy in")
        return _integral(el.law, LAW_SYMBOLS["p"], state_of[el.name], what)
    if el.name not in state_of:
        if el.stiffness is not None or el.compliance is not None:
            b, _ = _bond_of(system, el.name)
            e = system.outputs[f"e_{sanitize(b['name'])}"]
            return e ** 2 / (2 * el.stiffness) if el.stiffness is not None else el.compliance * e ** 2 / 2
        raise EnergyUnavailable(f"{what}: a nonlinear capacitor in derivative causality has no "
                                "displacement state to write its energy in")
    q = state_of[el.name]
    if el.stiffness is not None:
        return el.stiffness * q ** 2 / 2
    if el.compliance is not None:
        return q ** 2 / (2 * el.compliance)
    return _integral(el.law, LAW_SYMBOLS["q"], q, what)


def parse_roles(roles, system, model_name: str = "") -> dict:
    """Parse the potential expressions of `roles` (text) in the system's names."""
    roles = dict(roles or {})
    names = {s.name: s for s in (*system.states, *system.inputs, *system.params, *system.rates)}
    names[system.t.name] = system.t
    pots = {}
    for label, (kind, text, elements) in dict(roles.get("potentials", {})).items():
        if kind not in ("gravity", "elastic"):
            raise ModelError(f"model {model_name!r}: potential {label!r} has kind {kind!r}; "
                             "use 'gravity' or 'elastic'")
        expr = text if isinstance(text, sp.Basic) else parse_expression(
            text, names, what=f"model {model_name!r} potential {label!r}", max_length=10**7)
        pots[label] = (kind, expr, tuple(elements))
    return {"potentials": pots, "dissipative": {k: tuple(v) for k, v in
                                                dict(roles.get("dissipative", {})).items()}}


def energy_outputs(fg, system, roles=None) -> dict:
    """The energy and power outputs of a derived system (see the module docstring).

    Parameters
    ----------
    fg : FrozenGraph
        The graph the system was derived from (the element laws).
    system : DerivedSystem
    roles : dict, optional
        Parsed roles (:func:`parse_roles`): potentials and dissipative sources.

    Returns
    -------
    dict of str -> sympy.Expr
        In the order of :data:`ENERGY_NAMES`, then ``power_in_<source>`` and
        ``power_dissipated_<element>``.

    Raises
    ------
    EnergyUnavailable
        When an element's energy cannot be written (the reason names it).
    """
    roles = roles or {"potentials": {}, "dissipative": {}}
    by_name = {e.name: e for e in fg.elements}
    state_of = {}  # storage element -> its state (integral causality)
    for si, s in zip(system.state_info, system.states):
        el = by_name.get(si.element)
        if el is not None and el.kind in ("I", "C"):
            state_of[si.element] = s
    claimed: dict = {}
    for label, (_kind, _expr, elements) in roles["potentials"].items():
        for e in elements:
            claimed[e] = ("potential", label)
    for label, elements in roles["dissipative"].items():
        for e in elements:
            claimed[e] = ("dissipative", label)
    for e in claimed:
        if e not in by_name:
            raise ModelError(f"energy roles name element {e!r}, which the graph does not have")
    kinetic, elastic, gravity, rate = sp.S(0), sp.S(0), sp.S(0), sp.S(0)
    p_in, p_diss = {}, {}
    for el in fg.elements:
        if el.kind in ("I", "C"):
            E = _stored(el, system, state_of)
            b, sign = _bond_of(system, el.name)
            if el.kind == "I":
                kinetic += E
            else:
                elastic += E
            rate += sign * _power(system, b)
        elif el.kind in ("Se", "Sf", "R"):
            b, sign = _bond_of(system, el.name)
            P = _power(system, b)
            if P == 0:
                continue
            role = claimed.get(el.name)
            if el.kind == "R":
                p_diss[el.name] = sign * P
            elif role is None:
                p_in[el.name] = -sign * P
            elif role[0] == "potential":
                rate += sign * P  # the potential rises by the power the source takes back
            else:  # a dissipative group (a damper between points): one output per group
                p_diss[role[1]] = p_diss.get(role[1], sp.S(0)) + sign * P
    for _label, (kind, expr, _elements) in roles["potentials"].items():
        if kind == "gravity":
            gravity += expr
        else:
            elastic += expr
    out = {
        "energy_kinetic": kinetic, "energy_gravity": gravity, "energy_elastic": elastic,
        "energy_potential": gravity + elastic, "energy_total": kinetic + gravity + elastic,
        "energy_rate": rate, "power_in": sp.Add(*p_in.values()),
        "power_dissipated": sp.Add(*p_diss.values()),
    }
    for n, v in p_in.items():
        out[f"power_in_{sanitize(n)}"] = v
    for n, v in p_diss.items():
        out[f"power_dissipated_{sanitize(n)}"] = v
    return out
