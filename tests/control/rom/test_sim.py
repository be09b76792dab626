"""bruce.control.rom.sim: the reduced-order push-recovery simulator's own promises (the start on the nominal gait,
one row per planner tick, exact push windows, the documented fall threshold, stopping at a fall).

(Push recovery against theory, fixed vs optimised timing: tests/control/rom/test_experiments.py; the QP in the loop
for 20 cycles: tests/control/dcm/test_footstep_qp.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.dcm.params import load_gait
from bruce.control.dcm.viability import capture_bounds
from bruce.control.rom.sim import Push, fall_threshold, simulate


@pytest.fixture(scope="module")
def gait():
    return load_gait("rom")


def test_push_acts_on_its_half_open_window_only():
    p = Push(np.array([10.0, -5.0]), 1.0, 0.2)
    assert p.accel(0.999, 5.0) is None and p.accel(1.2, 5.0) is None
    np.testing.assert_array_equal(p.accel(1.0, 5.0), [2.0, -1.0])
    np.testing.assert_array_equal(p.accel(1.1999, 5.0), [2.0, -1.0])


def test_fall_threshold_is_the_factor_times_step_limit_plus_capture_bound(gait):
    b = capture_bounds(gait.omega, gait.T_s_min, gait.L_x, gait.L_y_left, gait.L_y_right)
    want_x = max(map(abs, gait.L_x)) + max(abs(b["x_max"]), abs(b["x_min"]))
    thr1, thr2 = fall_threshold(gait, 1.0), fall_threshold(gait, 2.0)
    assert thr1[0] == pytest.approx(want_x)
    np.testing.assert_allclose(thr2, 2.0 * thr1)
    assert np.all(thr1 > 0)


def test_an_undisturbed_run_starts_in_right_stance_and_alternates(gait):
    res = simulate(gait, (0.2, 0.0), duration=1.0, dt=0.004)
    assert not res.fell and res.t_fell is None
    assert len(res.t) == 251 and res.t[0] == 0.0 and res.t[-1] == pytest.approx(1.0)
    assert res.c.shape == res.xi.shape == res.p.shape == (251, 2)
    assert res.leg[0] == 0 and not res.flight[0]
    np.testing.assert_allclose(res.p[0], [0.0, -gait.d_y / 2])             # the right foot at (0, -d_y/2)
    legs = [s["leg"] for s in res.steps]
    assert len(legs) >= 2 and all(a != b for a, b in zip(legs, legs[1:])) and legs[0] == "l"
    assert res.c[-1, 0] > res.c[0, 0]                                     # walking forward
    assert res.fail_count == 0 and res.solve_count > 0
    assert set(res.nominal) == {"L", "b", "cd"}


def test_a_huge_push_ends_the_run_at_the_fall(gait):
    res = simulate(gait, (0.0, 0.0), push=Push(np.array([0.0, 2000.0]), 0.1, 0.1), duration=3.0, dt=0.004)
    assert res.fell and 0.1 < res.t_fell < 3.0
    assert res.t[-1] == res.t_fell                                        # the series stops at the fall
    k = len(res.t) - 1
    assert np.any(np.abs(res.xi[k] - res.p[k]) > res.fall_threshold)
