"""A sweep's runs prepared together (bondleg.sweep_rows.prepare_rows) equal the same runs
prepared one by one with Model.prepare: the same parameter vectors and initial states bit
for bit, the same invalid runs with the same messages."""

from __future__ import annotations

import numpy as np
import pytest

from bondleg import sweep as S
from bondleg.runtime import load_model
from bondleg.sweep_rows import prepare_one_by_one, prepare_rows


@pytest.mark.parametrize("model, spec", [
    ("msd", dict(axes=(S.Axis("k", (-1.0, 2.0, 5.0)), S.Axis("b", (0.1, 0.3))), t_end=1.0)),
    ("linkage-leg", dict(phase="swing", axes=(S.Axis("kp", (10.0, 50.0, 120.0)),),
                         subsets=("m1", "I3"), levels=(0, 1, 2))),
    ("double-pendulum", dict(axes=(S.Axis("x0.th1", (0.1, 0.5)), S.Axis("m1", (0.5, 1.0))),
                             t_end=0.5)),
])
def test_rows_together_equal_rows_one_by_one(model, spec):
    m = load_model(model)
    if model == "double-pendulum" and "th1" not in m.compiled().state_index:
        st = m.compiled().state_names[0]
        spec = dict(spec, axes=(S.Axis(f"x0.{st}", (0.1, 0.5)), spec["axes"][1]))
    p = S.plan(m, S.SweepSpec(model=model, **spec))
    task = p.task
    rt = S._RowTask(task.phase, S._task_pset(task, m), task.sets, task.x0, task.varied,
                    task.options, task.t_end, task.dt, task.rtol, task.atol, task.initial)
    n_sub = len(p.subsets)
    runs = np.arange(p.n_runs)
    rows, sub = p.design[runs // n_sub], runs % n_sub
    cm = m.compiled()
    out = []
    for fn in (prepare_rows, prepare_one_by_one):
        P, X0 = np.full((p.n_runs, cm.n_params), np.nan), np.zeros((p.n_runs, cm.n_states))
        inv, groups = {}, {}
        for s_i in range(n_sub):
            fn(m, rt, rows, task.zero + tuple(task.subsets[s_i]), np.nonzero(sub == s_i)[0],
               P, X0, inv, groups)
        out.append((P, X0, inv, sorted(i for g in groups.values() for i in g["rows"])))
    (P1, X1, i1, g1), (P2, X2, i2, g2) = out
    assert np.array_equal(P1, P2, equal_nan=True) and np.array_equal(X1, X2)
    assert i1 == i2 and g1 == g2
    if model == "msd":
        assert len(i1) == 2 and "`k` = -1.0" in next(iter(i1.values()))
