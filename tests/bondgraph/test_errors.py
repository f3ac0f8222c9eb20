"""Every invalid-graph error names the element, bond or port and what to do."""

import pytest

from bondgraph import (
    TF,
    BondGraph,
    C,
    CausalityConflict,
    DerivationError,
    I,
    ModelError,
    One,
    R,
    Se,
    Sf,
    ValidationError,
    Zero,
    assign_causality,
    derive,
)
from mechanisms.rigid_body import planar_body


def small():
    g = BondGraph("g")
    g.param("m", 1.0)
    g.param("k", 1.0)
    return g


def test_duplicate_name():
    g = small()
    g.add(I("mass", "m"))
    with pytest.raises(ModelError, match=r"C 'mass': duplicate name; graph 'g' already has I 'mass'"):
        g.add(C("mass", stiffness="k"))


def test_unknown_element_in_bond_suggests_close_names():
    g = small()
    g.add(One("junction"), I("mass", "m"))
    with pytest.raises(ModelError, match=r"no element or port named 'mas'.*did you mean 'mass'"):
        g.bond("junction", "mas")


def test_one_bond_junction():
    g = small()
    g.add(One("j"), I("mass", "m"))
    g.bond("j", "mass")
    with pytest.raises(ValidationError, match=r"1-junction|1 'j': a junction needs at least two bonds, has 1 \(bond 0\)"):
        g.freeze()


def test_unknown_parameter_named_with_fix():
    g = small()
    g.add(Se("F", "Fmax"), One("j"), I("mass", "m"))
    g.bond("F", "j"); g.bond("j", "mass")
    with pytest.raises(ValidationError, match=r"Se 'F' `effort`: unknown parameter 'Fmax'.*graph.param\('Fmax', default\)"):
        g.freeze()


def test_dangling_port():
    g = BondGraph("top")
    body = planar_body({"O": (-0.5, 0), "E": (0.5, 0)}, name="link")
    g.add_submodel(body, "link1")
    g.add(Sf("pin_x", 0), Sf("pin_y", 0))
    g.bond("pin_x", "link1.O_x"); g.bond("pin_y", "link1.O_y")
    with pytest.raises(ValidationError, match=r"port 'link1.E_x': dangling \(not connected\)"):
        g.freeze()


def test_validate_reports_all_problems_at_once():
    g = small()
    g.add(Se("F", "nope"), One("j"), I("mass", "m"), Zero("lonely"), C("spring", stiffness="k"))
    g.bond("F", "j"); g.bond("j", "mass")
    with pytest.raises(ValidationError) as info:
        g.validate()
    probs = info.value.problems
    assert len(probs) == 3, probs
    assert any("unknown parameter 'nope'" in p for p in probs)
    assert any("0 'lonely': a junction needs at least two bonds, has 0" in p for p in probs)
    assert any("C 'spring': a one-port element needs exactly one bond, has 0" in p for p in probs)
    assert str(info.value).startswith("3 problems in the bond graph:")


def test_one_port_with_two_bonds():
    g = small()
    g.add(One("a"), One("b"), I("mass", "m"), Se("F", 1.0))
    g.bond("a", "mass"); g.bond("b", "mass"); g.bond("F", "a"); g.bond("F", "b")
    with pytest.raises(ValidationError, match=r"I 'mass': a one-port element needs exactly one bond, has 2"):
        g.freeze()


def test_two_port_orientation():
    g = small()
    g.add(One("a"), One("b"), TF("lever", 2.0), I("m1", "m"), I("m2", "m"))
    g.bond("a", "lever"); g.bond("b", "lever"); g.bond("a", "m1"); g.bond("b", "m2")
    with pytest.raises(ValidationError, match=r"TF 'lever': a two-port needs one bond in \(port 0\) and one bond out \(port 1\), has 2 in and 0 out"):
        g.freeze()


def test_tf_with_moving_modulus_asks_for_mtf():
    g = small()
    g.add(One("w"), I("J", "m"), TF("arm", "cos(theta)"), One("v"), I("mass", "m"))
    g.bond("w", "J"); g.bond("w", "arm"); g.bond("arm", "v"); g.bond("v", "mass")
    g.displacement("theta", of="w")
    with pytest.raises(ValidationError, match=r"TF 'arm': its modulus cos\(theta\) depends on time or states; use MTF"):
        g.freeze()


def test_causal_conflict_names_junction_and_both_bonds():
    g = small()
    g.add(Sf("v1", 1.0), Sf("v2", 2.0), One("j"), R("r", "k"))
    g.bond("v1", "j"); g.bond("v2", "j"); g.bond("j", "r")
    with pytest.raises(CausalityConflict, match=r"1 'j'.*flow is imposed by both bond 0 \(Sf 'v1' -> 1 'j'\) and bond 1 \(Sf 'v2' -> 1 'j'\)"):
        assign_causality(g.freeze())


def test_conflicting_state_preference_is_explained():
    g = small()
    g.add(Se("F", 1.0), One("v"), I("a", "m", prefer="state"), I("b", "m", prefer="state"))
    g.bond("F", "v"); g.bond("v", "a"); g.bond("v", "b")
    with pytest.raises(CausalityConflict, match=r"I 'b' cannot be a state together with the sources and states chosen before it"):
        assign_causality(g.freeze())


def test_unknown_state_preference():
    g = small()
    g.add(Se("F", 1.0), One("v"), I("a", "m"))
    g.bond("F", "v"); g.bond("v", "a")
    with pytest.raises(ModelError, match=r"no element 'bb'"):
        assign_causality(g.freeze(), states=["bb"])


def test_missing_default():
    g = BondGraph("g")
    g.param("m")
    g.add(Se("F", 1.0), One("v"), I("a", "m"))
    g.bond("F", "v"); g.bond("v", "a")
    with pytest.raises(ModelError, match=r"parameters \['m'\] have no default value"):
        derive(g)


def test_submodel_unknown_parameter_binding():
    g = BondGraph("top")
    body = planar_body({"O": (-0.5, 0)}, name="link")
    with pytest.raises(ModelError, match=r"submodel 'b1' \(link\): unknown parameter 'mass' in `params`"):
        g.add_submodel(body, "b1", params={"mass": 1.0})


def test_nonlinear_inertia_in_derivative_causality():
    g = small()
    g.add(Se("F", 1.0), One("v"), I("a", "m"), I("b", law="p**3", prefer="dependent"))
    g.bond("F", "v"); g.bond("v", "a"); g.bond("v", "b")
    with pytest.raises(DerivationError, match=r"I 'b': in derivative causality, but its law is nonlinear"):
        derive(g)


def test_bad_element_arguments():
    with pytest.raises(ModelError, match=r"I 'x': give exactly one of `inertance` or `law`"):
        I("x")
    with pytest.raises(ModelError, match=r"C 'c': give exactly one of `compliance`, `stiffness` or `law`"):
        C("c", compliance=1.0, stiffness=2.0)
    with pytest.raises(ModelError, match=r"names may use ASCII letters"):
        R("bad name", 1.0)
