"""bruce.model.stand: stand_metrics of a leg pose and the standing-pose solver's edges.

(The configured stand pose at the gait's CoM height and the solver reaching 0.35 m are asserted by
tests/model/test_limits.py::test_configured_stand_pose_balances_at_the_gait_height and
::test_stand_pose_solver_reaches_its_target.)"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bruce.model.ik import IKError
from bruce.model.stand import stand_metrics, stand_pose


def test_metrics_are_json_ready_and_the_left_leg_defaults_to_the_right(robot):
    th = robot.joints.stand
    m = stand_metrics(robot, th)
    assert m == stand_metrics(robot, th, th)
    json.dumps(m)   # plain floats and lists
    assert m["feet_width"] == pytest.approx(2 * robot.kin.hy, abs=1e-6)
    assert m["mid_r"][1] == pytest.approx(-m["mid_l"][1], abs=1e-12)   # mirrored DH angles, mirrored feet
    assert m["com_height"] == pytest.approx(m["com"][2] - m["mid_r"][2], abs=1e-12)


def test_foot_tilt_is_the_larger_sole_angle(robot):
    th = np.array(robot.joints.stand, float)
    tilted = th.copy()
    tilted[4] += 0.1   # ankle pitch of the left leg only
    m = stand_metrics(robot, th, tilted)
    assert m["foot_tilt"] == pytest.approx(0.1, abs=1e-9)
    assert stand_metrics(robot, tilted, th)["foot_tilt"] == pytest.approx(0.1, abs=1e-9)


def test_an_unreachable_height_is_an_ik_error(robot):
    with pytest.raises(IKError):
        stand_pose(robot, 1.0)   # the legs are ~0.4 m long
