"""bruce.control.wbc.swing_ik: the swing-leg IK's edges (roll is free, joint limits, unreachable targets give False
and finite best-effort angles, the world-reference kernel leaves its outputs untouched on failure).

(The closed-form and pinocchio implementations reproducing known poses and agreeing on velocities are asserted by
tests/control/wbc/test_controller.py::test_swing_ik_implementations_agree.)"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.control.rotations import rot_x
from bruce.control.wbc.swing_ik import ClosedFormSwingIK, PinocchioSwingIK
from bruce.model.pin_model import build_model, neutral_q


@pytest.fixture(scope="module")
def pose(robot):
    """The right ankle's pose (base frame) at the standing angles."""
    m = build_model(robot)
    d = m.createData()
    pin.framesForwardKinematics(m, d, neutral_q(robot))
    f = d.oMf[m.getFrameId("ankle_r")]
    return f.translation.copy(), f.rotation.copy()


@pytest.fixture(scope="module", params=["closed_form", "pinocchio"])
def ik(request, robot):
    return ClosedFormSwingIK(robot) if request.param == "closed_form" else PinocchioSwingIK(robot, iterations=20)


def test_foot_roll_is_not_a_target(ik, robot, pose):
    """5-DoF legs: the foot's roll about its own x axis is free, the target's roll is ignored."""
    p, R = pose
    stand = np.asarray(robot.joints.stand, float)
    a, b = np.zeros(5), np.zeros(5)
    assert ik.solve(0, p, R, stand, a)
    assert ik.solve(0, p, R @ rot_x(0.3), stand, b)
    np.testing.assert_allclose(a, b, atol=1e-6)
    np.testing.assert_allclose(a, stand, atol=1e-4)


def test_an_unreachable_target_is_false_with_finite_angles_within_the_limits(ik, robot, pose):
    p, R = pose
    out = np.full(5, np.nan)
    theta0 = np.asarray(robot.joints.stand, float) + 10.0            # outside the limits too
    assert not ik.solve(0, p + np.array([0.0, 0.0, -1.0]), R, theta0, out)   # 1 m below the reachable ankle
    lo, hi = np.asarray(robot.joints.lower), np.asarray(robot.joints.upper)
    assert np.all(np.isfinite(out)) and np.all(out >= lo - 1e-12) and np.all(out <= hi + 1e-12)


def test_zero_velocity_targets_give_zero_joint_rates(ik, robot):
    out = np.full(5, np.nan)
    assert ik.velocity(1, np.asarray(robot.joints.stand, float), np.zeros(3), np.zeros(3), out)
    np.testing.assert_array_equal(out, 0.0)


def test_the_world_reference_kernel_leaves_its_outputs_untouched_when_unreachable(robot, pose):
    cf = ClosedFormSwingIK(robot)
    p, _ = pose
    th, dth = np.full(5, 7.0), np.full(5, 7.0)
    z3 = np.zeros(3)
    ok = cf.references(0, np.eye(3), z3, z3, z3, p + np.array([0.0, 0.0, -1.0]), z3, 0.0, 0.0, 0.0, th, dth)
    assert not ok
    np.testing.assert_array_equal(th, 7.0)
    np.testing.assert_array_equal(dth, 7.0)
    assert cf.references(0, np.eye(3), z3, z3, z3, p, z3, 0.0, 0.0, 0.0, th, dth)
    np.testing.assert_allclose(th, robot.joints.stand, atol=1e-6)
    np.testing.assert_allclose(dth, 0.0, atol=1e-12)
