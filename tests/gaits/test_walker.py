"""gaits on the passive compass-gait walker, against the independent reference (own Lagrangian,
own plastic-impact law, ``solve_ivp`` with events, ``scipy.optimize.root``).

The heel-strike section is a relation, ``phi_st + phi_sw = 0``, not a fixed coordinate: it is a
hold at value 0 that eliminates ``th_sw``; the map runs on ``(th_st, dth_st, dth_sw)``.
Measured (2026-12): fixed point within 2e-13 rad, multipliers within 3e-11 of the reference's
Richardson Jacobian.
"""

import numpy as np
import pytest

from gaits import Hold, ReturnMap, find_fixed_point
from tests.reference import compass_walker as cw


def walker_map():
    return ReturnMap(cw.stride_batch, cw.STATE_NAMES, cw.GUESS,
                     hold=Hold("heel_strike", cw.section_gap_batch, "th_sw", value=0.0),
                     param_names=cw.PARAM_NAMES, params=cw.params(), messages=cw.MESSAGES,
                     stride_tol=1e-12)


def test_the_section_relation_is_held():
    rm = walker_map()
    assert rm.reduced_names == ("th_st", "dth_st", "dth_sw")
    X, st, _ = rm.assemble(np.array([[-0.2, 1.0, 0.4], [-0.3, 1.2, 0.1]]), rm.params)
    assert np.all(st == 0)
    assert np.allclose(X[:, 1], 2 * rm.params[4] - X[:, 0], atol=1e-12, rtol=0)  # Hold.tol


@pytest.mark.slow
def test_period_one_gait_against_the_reference():
    rm = walker_map()
    fp = find_fixed_point(rm)
    want = cw.fixed_point(cw.params())
    assert fp.ok and fp.stable, fp
    assert np.allclose(fp.state, want.state, atol=1e-8, rtol=0)
    assert abs(fp.period - want.period) < 1e-8
    got = sorted(fp.multipliers, key=lambda m: (round(abs(m), 9), m.imag))
    ref = sorted(want.multipliers, key=lambda m: (round(abs(m), 9), m.imag))
    assert np.allclose(got, ref, atol=1e-6, rtol=0)
    assert fp.floquet.trivial == {}
