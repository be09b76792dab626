"""DH joint <-> actuator maps (eqs 2.114-2.119) and their agreement with the vendor maps (bruce-robot-data.md s.3)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.model import actuator as act


def _rng():
    return np.random.default_rng(7)


def test_maps_invert_exactly():
    rng = _rng()
    y, z = np.empty(10), np.empty(10)
    for _ in range(200):
        x = rng.uniform(-4, 4, size=10)
        for fwd, inv in ((act.actuator_from_joint_pos, act.joint_from_actuator_pos),
                         (act.joint_from_actuator_pos, act.actuator_from_joint_pos),
                         (act.actuator_from_joint_vel, act.joint_from_actuator_vel),
                         (act.joint_from_actuator_vel, act.actuator_from_joint_vel),
                         (act.actuator_from_joint_torque, act.joint_from_actuator_torque),
                         (act.joint_from_actuator_torque, act.actuator_from_joint_torque)):
            fwd(x, y)
            inv(y, z)
            np.testing.assert_allclose(z, x, rtol=0, atol=4e-15)


@pytest.mark.parametrize("leg, o", [("r", 0), ("l", 5)])
def test_kernels_equal_the_matrix_forms(leg, o):
    V, T, c = act.velocity_map(leg), act.torque_map(leg), act.position_offset()
    np.testing.assert_array_equal(T, V.T)
    rng = _rng()
    y = np.empty(10)
    for _ in range(20):
        x = rng.normal(size=10)
        act.joint_from_actuator_pos(x, y)
        np.testing.assert_allclose(y[o:o + 5], V @ x[o:o + 5] + c, atol=1e-15)
        act.joint_from_actuator_vel(x, y)
        np.testing.assert_allclose(y[o:o + 5], V @ x[o:o + 5], atol=1e-15)
        act.actuator_from_joint_torque(x, y)
        np.testing.assert_allclose(y[o:o + 5], V.T @ x[o:o + 5], atol=1e-15)
    assert abs(np.linalg.det(V)) > 0.1


def test_torque_map_is_power_consistent():
    """tau . thetadot == kappa . phidot for any torques and rates (eq. 2.118/2.119 are the transpose of 2.116/2.117)."""
    rng = _rng()
    thd, kap = np.empty(10), np.empty(10)
    for _ in range(50):
        phid, tau = rng.normal(size=10), rng.normal(size=10)
        act.joint_from_actuator_vel(phid, thd)
        act.actuator_from_joint_torque(tau, kap)
        assert tau @ thd == pytest.approx(kap @ phid, abs=1e-12)


def test_agrees_with_vendor_motor_joint_maps():
    """bruce-robot-data.md section 3: q1 = -p1, q2 = -(p2+p3)/2 + pi/2, q3 = (p2-p3)/2; right q4 = -p4, q5 = p4 + p5;
    left q4 = +p4, q5 = -p4 - p5; currents i = kappa/Kt with right i4 = (t5 - t4)/Kt, i5 = t5/Kt, left
    i4 = (t4 - t5)/Kt, i5 = -t5/Kt, i2 = -(t2 - t3)/(2 Kt), i3 = -(t2 + t3)/(2 Kt), i1 = -t1/Kt."""
    rng = _rng()
    p = rng.normal(size=10)
    q = np.empty(10)
    act.joint_from_actuator_pos(p, q)
    for o in (0, 5):
        assert q[o] == pytest.approx(-p[o])
        assert q[o + 1] == pytest.approx(-(p[o + 1] + p[o + 2]) / 2 + np.pi / 2)
        assert q[o + 2] == pytest.approx((p[o + 1] - p[o + 2]) / 2)
    assert q[3] == pytest.approx(-p[3]) and q[4] == pytest.approx(p[3] + p[4])
    assert q[8] == pytest.approx(p[8]) and q[9] == pytest.approx(-p[8] - p[9])
    tau = rng.normal(size=10)
    kap = np.empty(10)
    act.actuator_from_joint_torque(tau, kap)
    Kt = 0.35
    i = kap / Kt
    for o in (0, 5):
        assert i[o] == pytest.approx(-tau[o] / Kt)
        assert i[o + 1] == pytest.approx(-(tau[o + 1] - tau[o + 2]) / (2 * Kt))
        assert i[o + 2] == pytest.approx(-(tau[o + 1] + tau[o + 2]) / (2 * Kt))
    assert i[3] == pytest.approx((tau[4] - tau[3]) / Kt) and i[4] == pytest.approx(tau[4] / Kt)
    assert i[8] == pytest.approx((tau[8] - tau[9]) / Kt) and i[9] == pytest.approx(-tau[9] / Kt)


def test_motor_limits_agree_with_joint_limits_at_hip_yaw(robot):
    """HIP1 motor range [0, pi] <-> DH hip yaw [-pi, 0] (phi1 = -theta1)."""
    a, j = robot.actuators, robot.joints
    assert a.motor_lower[0] == pytest.approx(-j.upper[0]) and a.motor_upper[0] == pytest.approx(-j.lower[0])


def test_one_leg_helpers_and_current(robot):
    th = np.array(robot.joints.stand)
    for leg in "rl":
        phi = act.actuator_from_joint(leg, th)
        np.testing.assert_allclose(act.joint_from_actuator(leg, phi), th, atol=1e-15)
    np.testing.assert_allclose(act.current_from_actuator_torque([0.35, -0.7], robot), [1.0, -2.0])


def test_reflected_rotor_inertia_structure():
    for leg in "rl":
        M = act.joint_space_rotor_inertia(leg, 1.0)
        np.testing.assert_allclose(np.diag(M), [1, 2, 2, 2, 1], atol=1e-12)
        assert M[3, 4] == pytest.approx(1.0) and M[1, 2] == pytest.approx(0.0)
