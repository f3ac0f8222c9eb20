"""Named outputs of a graph (BondGraph.output): carried into the derived system's outputs."""

import pytest
import sympy as sp

from bondgraph import C, I, One, R, Se, derive
from bondgraph.errors import ModelError, ValidationError
from bondgraph.graph import BondGraph


def msd():
    g = BondGraph("msd")
    g.params({"F": 1.0, "m": 2.0, "k": 4.0, "b": 0.5})
    g.add(Se("force", "F"), One("v"), I("mass", "m"), C("spring", stiffness="k"), R("damper", "b"))
    for el in ("mass", "spring", "damper"):
        g.bond("v", el)
    g.bond("force", "v")
    return g


def test_named_outputs_come_first_with_probes_substituted():
    g = msd()
    v = g.flow_of("mass")
    g.output("kinetic", 0.5 * g.symbol("m") * v**2, doc="kinetic energy")
    g.output("twice_m", "2*m")  # text, parsed safely at freeze
    s = derive(g)
    names = list(s.outputs)
    assert names[:2] == ["kinetic", "twice_m"]
    m, vm, k, q = (sp.Symbol(n, real=True) for n in ("m", "v_mass", "k", "q_spring"))
    assert sp.simplify(s.outputs["kinetic"] - m * vm**2 / 2) == 0
    g2 = msd()
    g2.effort_of("spring")  # the probe symbol `e__spring` is then a name outputs may use
    g2.output("spring_force", "e__spring")
    assert sp.simplify(derive(g2).outputs["spring_force"] - k * q) == 0


def test_output_names_are_checked():
    g = msd()
    with pytest.raises(ModelError, match="output"):
        g.output("1bad", "m")
    g.output("e_mass", "m")  # the effort of the bond `mass`
    with pytest.raises(ModelError, match="also a bond output"):
        derive(g)
    g = msd()
    g.output("y", "mm*2")
    with pytest.raises(ValidationError, match="output 'y'"):
        g.freeze()
