"""Whole-body kinematics (eqs 2.120-2.145) in closed form against pinocchio (RobotDynamics and frame queries)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.model.dynamics import RobotDynamics
from bruce.model.kinematics import FOOT_POINTS
from bruce.model.structure import CONTACT_POINTS
from bruce.model.wholebody import WholeBodyKinematics, rotation_from_quat_xyzw
from tests.model.test_kinematics import random_legs

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _states(robot, n, seed):
    rng = np.random.default_rng(seed)
    legs = random_legs(robot, 2 * n, seed=seed)
    for i in range(n):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)          # x, y, z, w
        q = np.r_[rng.normal(scale=0.5, size=3), quat, legs[2 * i], legs[2 * i + 1]]
        yield q, rng.normal(scale=2.0, size=16)


def test_wholebody_points_jacobians_and_drifts_match_pinocchio(robot):
    dyn = RobotDynamics(robot)
    m, d = dyn.model, dyn.data
    wb = WholeBodyKinematics(robot)
    for q, v in _states(robot, 40, seed=1):
        wb.update_q(q, v)
        dyn.update(q, v)
        # all eight points: position, Jacobian and J_dot v against pinocchio frames
        pin.forwardKinematics(m, d, q, v, np.zeros(16))
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        for k, leg in enumerate("rl"):
            for i, name in enumerate(FOOT_POINTS):
                fid = m.getFrameId(f"{name}_{leg}")
                np.testing.assert_allclose(wb.p[k, i], d.oMf[fid].translation, atol=1e-9)
                J = pin.getFrameJacobian(m, d, fid, LWA)
                np.testing.assert_allclose(wb.J[k, i], J[:3], atol=1e-9)
                acc = pin.getFrameClassicalAcceleration(m, d, fid, LWA)
                np.testing.assert_allclose(wb.Jdv[k, i], acc.linear, atol=1e-9)
                np.testing.assert_allclose(wb.Jw[k], J[3:], atol=1e-9)
                np.testing.assert_allclose(wb.Jdw[k], acc.angular, atol=1e-9)
            np.testing.assert_allclose(wb.R[k], d.oMf[m.getFrameId(f"mid_{leg}")].rotation, atol=1e-9)
        # and against the shared dynamics wrapper's contact points (the controller's source)
        for c, (name, leg) in enumerate(CONTACT_POINTS):
            k, i = "rl".index(leg), FOOT_POINTS.index(name)
            np.testing.assert_allclose(wb.J[k, i], dyn.J_c[c], atol=1e-9)
            np.testing.assert_allclose(wb.Jdv[k, i], dyn.Jdv_c[c], atol=1e-9)


def test_velocity_jacobian_predicts_point_motion(robot):
    """J v is the time derivative of the point positions under the free-flyer integration (independent of pinocchio's
    Jacobians)."""
    m = RobotDynamics(robot).model
    wb = WholeBodyKinematics(robot)
    for q, v in _states(robot, 10, seed=2):
        wb.update_q(q, v)
        p0, J = wb.p.copy(), wb.J.copy()
        h = 1e-6
        wb.update_q(pin.integrate(m, q, h * v), v)
        pp = wb.p.copy()
        wb.update_q(pin.integrate(m, q, -h * v), v)
        np.testing.assert_allclose((pp - wb.p) / (2 * h), J @ v, atol=1e-6)
        assert np.abs(p0).max() > 0


def test_foot_frame_angular_jacobian_and_quaternion(robot):
    wb = WholeBodyKinematics(robot)
    q, v = next(_states(robot, 1, seed=3))
    wb.update_q(q, v)
    np.testing.assert_allclose(wb.R[0] @ wb.Jw_foot(0), wb.Jw[0], atol=1e-12)
    np.testing.assert_allclose(wb.R[1] @ wb.Jdw_foot(1), wb.Jdw[1], atol=1e-12)
    R = rotation_from_quat_xyzw(*q[3:7])
    np.testing.assert_allclose(R, pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix(), atol=1e-12)


def test_wrappers_accept_pinocchio_views_without_recompiling(robot):
    """pinocchio rotations are Fortran-ordered views; the wrapper converts them so the warmed-up kernel is reused."""
    import bruce.model.warmup  # noqa: F401
    from bruce.model.wholebody import wholebody

    dyn = RobotDynamics(robot)
    q, v = next(_states(robot, 1, seed=4))
    dyn.update(q, v)
    R = dyn.data.oMi[1].rotation
    assert not R.flags.c_contiguous
    n_sig = len(wholebody.signatures)
    wb = WholeBodyKinematics(robot)
    wb.update(R, dyn.data.oMi[1].translation, v, q[7:])
    assert len(wholebody.signatures) == n_sig
    np.testing.assert_allclose(wb.J[0, 0], dyn.J_c[0], atol=1e-9)
