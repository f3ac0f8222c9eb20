"""Small bond graphs for the reduction tests."""

from bondgraph import TF, BondGraph, C, I, One, R, Se, Zero


def tf_chain() -> BondGraph:
    """Three masses on one velocity, m3 behind a TF of modulus n (default 0)::

        (m1 + m2 + n^2 m3) v' = F - k q - b v,   q' = v

    With n = 0, m3 provably does not matter; zeroing m1 and m2 together makes M singular.
    """
    g = BondGraph("tf-chain", doc="(m1 + m2 + n^2 m3) v' = F - k q - b v, q' = v")
    g.params({"F": 1.0, "m1": 1.0, "m2": 0.3, "m3": 0.7, "n": 0.0, "k": 4.0, "b": 0.4})
    g.add(Se("force", "F"), One("v"), I("mass1", "m1", prefer="state"), I("mass2", "m2"),
          TF("lever", "n"), One("v3"), I("mass3", "m3"), C("spring", stiffness="k"),
          R("damper", "b"))
    g.bond("force", "v")
    g.bond("v", "mass1")
    g.bond("v", "mass2")
    g.bond("v", "lever", name="lever_in")
    g.bond("lever", "v3", name="lever_out")
    g.bond("v3", "mass3")
    g.bond("v", "spring")
    g.bond("v", "damper")
    return g


def coupled_pair() -> BondGraph:
    """Two oscillators coupled by a weak spring kc on a 0-junction::

        m1 v1' = F - k1 q1 - kc qc,   m2 v2' = -k2 q2 + kc qc,   qc' = v1 - v2
    """
    g = BondGraph("coupled-pair", doc="two oscillators coupled by a weak spring")
    g.params({"F": 1.0, "m1": 1.0, "m2": 0.5, "k1": 4.0, "k2": 9.0, "kc": 1e-4})
    g.add(Se("force", "F"), One("v1"), I("mass1", "m1"), C("spring1", stiffness="k1"),
          Zero("c0"), C("coupling", stiffness="kc"),
          One("v2"), I("mass2", "m2"), C("spring2", stiffness="k2"))
    g.bond("force", "v1")
    g.bond("v1", "mass1")
    g.bond("v1", "spring1")
    g.bond("v1", "c0", name="link1")
    g.bond("c0", "coupling")
    g.bond("c0", "v2", name="link2")
    g.bond("v2", "mass2")
    g.bond("v2", "spring2")
    return g
