"""A hybrid phase through the runtime (Model.simulate) and `bondleg simulate --strides`."""

import numpy as np
import pytest

from bondgraph.errors import ModelError
from bondgraph.model import EventDef, ModelSpec, ParameterSet, Phase
from bondleg.cli import main
from bondleg.runtime import load_model
from codegen.status import Status
from tests.codegen import hybrid_models as H
from tests.reference import slip_reference as ref


def slip_spec():
    system, events, hybrid = H.slip()
    return ModelSpec(
        name="slip-test", description="spring-mass runner (test)", build=lambda: system,
        parameter_sets={"default": ParameterSet("default", values={"alpha": 1.19},
                                                initial_states={"default": {
                                                    "body_y": 1.0, "body_vx": 5.0}})},
        phases={"run": hybrid, "flight": Phase("flight", t_end=0.3)},
        events={k: EventDef(v["expr"], v["terminal"], v["direction"]) for k, v in events.items()},
        outputs={"E": "energy"}, tolerances=(1e-10, 1e-12))


@pytest.fixture(scope="module")
def model():
    return load_model(slip_spec())


def test_runtime_hybrid_run(model):
    run = model.simulate("run", strides=3, dt=0.01)
    assert run.status == Status.STRIDES, run.message
    assert run.segments == ("flight", "stance")
    assert set(np.unique(run.segment)) == {0, 1}
    assert len(run.t_sections) == 3 and len(run.transitions) == 6
    x, y, vx = 0.0, 1.0, 5.0
    for j in range(3):
        _, x, y, vx = ref.apex_map(x, y, vx, alpha=1.19)
        # measured 2e-12 m at the model's tolerances (1e-10, 1e-12)
        np.testing.assert_allclose(run.x_sections[j, :3], [x, y, vx], rtol=0, atol=1e-8)
    # rows are in stance exactly between a touchdown and the next lift-off
    td = [tr.t for tr in run.transitions if tr.name == "touchdown"]
    lo = [tr.t for tr in run.transitions if tr.name == "liftoff"]
    in_stance = np.zeros(len(run.t), dtype=bool)
    for a, b in zip(td, lo):
        in_stance |= (run.t > a) & (run.t <= b)
    assert np.array_equal(run.segment == 1, in_stance)
    E = run.column("E")
    assert np.abs(E - ref.energy(1.0, 5.0)).max() / ref.energy(1.0, 5.0) < 1e-8


def test_strides_refused_for_plain_phases(model):
    with pytest.raises(ModelError, match="not hybrid"):
        model.simulate("flight", strides=2)


def test_cli_strides(tmp_path, capsys, monkeypatch):
    import bondleg.runtime as rt

    monkeypatch.setattr(rt, "load_model", lambda ref_: rt.Model(slip_spec()))
    out = tmp_path / "run.csv"
    code = main(["simulate", "--model", "slip-test", "--phase", "run", "--strides", "2",
                 "--dt", "0.01", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    head = out.read_text().split("\n", 1)[0].split(",")
    assert head[:2] == ["t", "phase"] and "body_y" in head and "E" in head
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert set(np.unique(data[:, 1])) == {0.0, 1.0}
    said = capsys.readouterr().out
    assert "2nd crossing of the section 'apex'" in said and "4 transitions" in said
    code = main(["simulate", "--model", "slip-test", "--phase", "flight", "--strides", "2",
                 "--out", str(out)])
    assert code == 2
    assert "not hybrid" in capsys.readouterr().err


def test_c_simulator_and_fmu_refuse_a_hybrid_default_phase(tmp_path, capsys, monkeypatch):
    import bondleg.runtime as rt

    monkeypatch.setattr(rt, "load_model", lambda ref_: rt.Model(slip_spec()))
    for extra in (["--emit", "c", "--with-integrator"], ["--emit", "fmu"]):
        code = main(["compile", "--model", "slip-test", *extra, "--out", str(tmp_path / "c")])
        assert code == 2
        err = capsys.readouterr().err
        assert "default phase 'run' of 'slip-test' is hybrid" in err, err
