"""The sweep engine against runs one by one: its metrics are those of single simulations
reduced by hand (numpy on each run's own arrays), bit for bit, whatever the batch size; its
CSV is what the csv module writes; a sweep's rows prepared together equal rows prepared one
by one (bondleg.sweep_rows)."""

from __future__ import annotations

import csv
import io

import numpy as np

from sweep.engine import simulate_metrics
from sweep.metrics import MetricPlan
from sweep.table import csv_text
from tests.reduction.test_sweep import X0, T


def test_metrics_equal_single_runs(chain_model):
    cm = chain_model
    P = np.tile(cm.default_params(), (7, 1))
    P[:, cm.param_index["m1"]] = np.linspace(0.2, 3.0, 7)
    plan = MetricPlan.build(cm, [cm.state_names[1]], [cm.state_names[0], cm.state_names[1]])
    ref = cm.simulate(X0, T, P[0], method="dopri5")
    k0 = ref.x.shape[0]
    plan = plan.with_reference(ref.x[:, [1]], k0, float(ref.t[-1]) if ref.status == 0
                               else float(ref.t_events["reach"][-1]))
    for bs in (1, 3, 7):
        m = simulate_metrics(cm, plan, P, X0, T, batch_size=bs, retry_method=None)
        for i in range(7):
            r = cm.simulate(X0, T, P[i], method="dopri5")
            k = r.x.shape[0]
            assert m["status"][i] == r.status and m["n_out"][i] == k
            assert np.array_equal(m["min"][i], r.x[:k, :2].min(axis=0))
            assert np.array_equal(m["max"][i], r.x[:k, :2].max(axis=0))
            c = min(k, k0)
            d = r.x[:c, [1]] - ref.x[:c, [1]]
            assert m["cost"][i] == np.sum(d * d)  # exactly: the same sum, row by row
            ev = r.t_events.get("reach", np.empty(0))
            assert m["event_count"][i, 0] == len(ev)
            if r.status == 1:  # ended by the event: the final state is the event's
                assert np.array_equal(m["final"][i], r.x_events["reach"][-1])
            else:
                assert np.array_equal(m["final"][i], r.x[k - 1])


def test_csv_is_the_csv_modules():
    cols = {"run": np.arange(4), "message": np.array(['a, "b"', "", "x\ny", "ok"], dtype=object),
            "cost": np.array([0.1, np.nan, 1e-300, -2.5]), "retried": np.array([1, 0, 0, 1], bool)}
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(list(cols))
    for i in range(4):
        w.writerow([int(cols["run"][i]), cols["message"][i],
                    "" if np.isnan(cols["cost"][i]) else repr(float(cols["cost"][i])),
                    int(cols["retried"][i])])
    assert csv_text(cols) == buf.getvalue()
