"""Joint limits with the knee-dependent ankle range (Table 2.3) and the configured standing pose."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.model.limits import ANKLE_KNEE, LegLimits, check_leg, clamp_leg, violation
from bruce.control.dcm.params import load_gait
from bruce.model.stand import stand_com_height, stand_metrics, stand_pose


def test_ankle_table_in_dh_angles(robot):
    """Table 2.3 rows map to theta_4 = -knee, theta_5 in [-ankle_max, -ankle_min], clipped to the constant limits."""
    L = LegLimits.from_robot(robot)
    j = robot.joints
    for knee, amin, amax in zip(j.ankle_knee_deg, j.ankle_min_deg, j.ankle_max_deg):
        lo, hi = L.ankle_range(-np.deg2rad(knee))
        assert lo == pytest.approx(max(-np.deg2rad(amax), j.lower[4]))
        assert hi == pytest.approx(min(-np.deg2rad(amin), j.upper[4]))
    # interpolation between 30 and 60 deg of knee, and hold beyond the table
    lo, hi = L.ankle_range(-np.deg2rad(45.0))
    assert lo == pytest.approx(-np.deg2rad(39.0)) and hi == pytest.approx(np.deg2rad(58.0))
    assert L.ankle_range(-2.4) == L.ankle_range(-np.deg2rad(120.0))


def test_violation_codes_and_messages(robot):
    L = LegLimits.from_robot(robot)
    th = np.array(robot.joints.stand)
    assert violation(th, L.lim, 1e-9) == -1 and L.within(th) and check_leg(robot, th) == []
    bad = th.copy()
    bad[2] = robot.joints.upper[2] + 0.1
    assert violation(bad, L.lim, 1e-9) == 2 and "hip_pitch" in L.violations(bad)[0]
    bad = th.copy()
    bad[3] = -np.deg2rad(110.0)                   # deep knee: ankle must be >= 22.6 deg DH
    bad[4] = 0.0
    assert violation(bad, L.lim, 1e-9) == ANKLE_KNEE and "Table 2.3" in L.violations(bad)[0]


def test_clamp_produces_a_valid_pose(robot):
    L = LegLimits.from_robot(robot)
    rng = np.random.default_rng(0)
    for _ in range(200):
        th = rng.uniform(-4, 4, size=5)
        c = clamp_leg(robot, th)
        assert L.within(c)
        if L.within(th):
            np.testing.assert_array_equal(c, th)


def test_configured_stand_pose_balances_at_the_gait_height(robot):
    """joints.stand (computed with bruce/model/stand.py) is within limits, feet flat, CoM over the mid-feet at the
    gait's CoM height above the soles."""
    th = robot.joints.stand
    assert check_leg(robot, th) == []
    m = stand_metrics(robot, th)
    h = load_gait("bruce.walk").com_height
    assert m["com_height"] == pytest.approx(h, abs=1e-6)
    assert stand_com_height(robot) == m["com_height"]      # the fall rules' nominal height
    assert abs(m["com_offset_x"]) < 1e-6 and abs(m["com_offset_y"]) < 1e-3
    assert m["foot_tilt"] < 1e-6
    assert m["mid_r"][1] == pytest.approx(-robot.kin.hy, abs=1e-6)


def test_stand_pose_solver_reaches_its_target(robot):
    th = stand_pose(robot, 0.35)
    m = stand_metrics(robot, th)
    assert m["com_height"] == pytest.approx(0.35, abs=1e-8) and abs(m["com_offset_x"]) < 1e-8
