"""bruce.model.pin_model: the pinocchio model's layout (q 17 / v 16, frames, armature, limits) and neutral_q.

(FK against the closed form: tests/model/test_kinematics.py; the arm models: tests/model/test_arms.py.)"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.enums import FOOT_POINTS, LEGS
from bruce.model.pin_model import NQ, NV, build_model, neutral_q
from bruce.model.structure import all_joints


@pytest.fixture(scope="module")
def model(robot):
    return build_model(robot)


def test_layout_joints_and_limits(model, robot):
    assert (model.nq, model.nv) == (NQ, NV) == (17, 16)
    assert model.name == robot.name
    names = [model.names[i] for i in range(1, model.njoints)]
    assert names == ["root", *[j.name for j in all_joints(robot)]]
    np.testing.assert_array_equal(model.lowerPositionLimit[7:], [j.lower for j in all_joints(robot)])
    np.testing.assert_array_equal(model.upperPositionLimit[7:], [j.upper for j in all_joints(robot)])
    np.testing.assert_array_equal(model.armature[:6], 0.0)     # no armature on the floating base
    np.testing.assert_array_equal(model.armature[6:], np.tile(robot.actuators.joint_armature, 2))


def test_frames_foot_points_and_imu(model, robot):
    for leg in LEGS:
        for p in FOOT_POINTS:
            assert model.existFrame(f"{p}_{leg}")
    d = model.createData()
    q = neutral_q(robot, base_height=0.4)
    pin.framesForwardKinematics(model, d, q)
    imu = d.oMf[model.getFrameId("imu")]
    np.testing.assert_allclose(imu.translation, np.asarray(robot.imu_position) + [0, 0, 0.4], atol=1e-15)
    # the sole points of a flat stand pose are a5 below the ankle axis and below the hips
    for leg, side in (("r", -1.0), ("l", 1.0)):
        mid = d.oMf[model.getFrameId(f"mid_{leg}")].translation
        ankle = d.oMf[model.getFrameId(f"ankle_{leg}")].translation
        assert ankle[2] - mid[2] == pytest.approx(robot.kin.a5, abs=1e-6)
        assert mid[1] == pytest.approx(side * robot.kin.hy, abs=1e-6)


def test_neutral_q_has_an_identity_base_and_both_legs_in_the_pose(robot):
    q = neutral_q(robot, 0.3)
    assert q.shape == (NQ,)
    np.testing.assert_array_equal(q[:7], [0, 0, 0.3, 0, 0, 0, 1])   # quaternion (x, y, z, w)
    np.testing.assert_array_equal(q[7:12], robot.joints.stand)
    np.testing.assert_array_equal(q[12:], robot.joints.stand)
    qs = neutral_q(robot, pose="straight")
    np.testing.assert_array_equal(qs[7:12], robot.joints.straight)
    assert qs[2] == 0.0


def test_base_velocity_is_in_the_base_frame(model, robot):
    """v[:3] is the base's linear velocity in the base frame (free-flyer LOCAL): with the base yawed by 90 deg a
    forward (base x) velocity moves the base along world y."""
    q = neutral_q(robot, 0.4)
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0, 0, np.pi / 2)).coeffs()
    v = np.zeros(NV)
    v[0] = 1.0
    q1 = pin.integrate(model, q, v * 0.01)
    np.testing.assert_allclose(q1[:3] - q[:3], [0.0, 0.01, 0.0], atol=1e-12)
