"""bruce.hw.physics: the firmware's torque law (MotorDrive), the rigid-rotor backend and the static IMU source."""

from __future__ import annotations

import numpy as np
import pytest

from bruce import G0
from bruce.hw.physics import MotorDrive, RigidRotors, static_imu

MS = 1_000_000


def test_torque_law_is_pd_plus_feedforward_clipped_per_motor():
    d = MotorDrive(tau_ff=np.array([0.1, 0.0, 0.0]), p_ref=np.array([1.0, 0.0, 0.0]), v_ref=np.zeros(3),
                   kp=np.array([2.0, 0.0, 100.0]), kd=np.array([0.5, 1.0, 0.0]), tau_max=np.array([10.0, 10.0, 3.0]))
    tau = d.torque(np.array([0.5, 0.0, -1.0]), np.array([0.2, -2.0, 0.0]))
    np.testing.assert_allclose(tau, [0.1 + 2.0 * 0.5 - 0.5 * 0.2, 2.0, 3.0])   # the third clipped at +3
    np.testing.assert_array_equal(MotorDrive.off(4).torque(np.ones(4), np.ones(4)), np.zeros(4))


def test_first_exchange_latches_the_drive_without_moving():
    r = RigidRotors(2, p0=[0.3, -0.3])
    s = r.exchange(0, MotorDrive(np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.full(2, 5.0)))
    np.testing.assert_array_equal(s.p, [0.3, -0.3])
    np.testing.assert_array_equal(s.v, 0.0)


def test_a_constant_torque_accelerates_the_rotor_by_tau_over_J():
    r = RigidRotors(1, inertia=0.01, friction=0.0, dt=2.5e-4)
    push = MotorDrive(np.array([0.02]), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.array([1.0]))
    r.exchange(0, push)
    s = r.exchange(10 * MS, push)                      # 10 ms at a = 2 rad/s^2
    assert s.v[0] == pytest.approx(0.02, rel=1e-9)
    assert s.p[0] == pytest.approx(0.5 * 2.0 * 0.01**2, rel=0.03)   # semi-implicit Euler
    assert s.tau[0] == pytest.approx(0.02)
    s.p[0] = 99.0                                      # a copy: the rotor is not changed through it
    assert r.p[0] != 99.0


def test_the_drive_of_a_call_applies_after_it_and_a_long_gap_is_capped():
    r = RigidRotors(1, inertia=0.01, friction=0.0, max_gap_s=0.05)
    off = MotorDrive.off(1)
    push = MotorDrive(np.array([0.01]), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.array([1.0]))
    r.exchange(0, off)
    s = r.exchange(10 * MS, push)                      # the off drive was in force until now
    assert s.v[0] == 0.0
    s = r.exchange(10 * MS + 10**9, push)              # a 1 s stall integrates only max_gap_s
    assert s.v[0] == pytest.approx(0.01 / 0.01 * 0.05, rel=1e-9)


def test_viscous_friction_slows_a_spinning_rotor_and_pd_holds_a_target():
    r = RigidRotors(1, inertia=0.01, friction=0.05)
    r.v[:] = 1.0
    r.exchange(0, MotorDrive.off(1))
    assert 0.0 < r.exchange(40 * MS, MotorDrive.off(1)).v[0] < 1.0
    hold = MotorDrive(np.zeros(1), np.array([0.5]), np.zeros(1), np.array([5.0]), np.array([0.3]), np.array([5.0]))
    t = 40 * MS
    for _ in range(30):                                # 0.6 s of 20 ms exchanges (settles in ~0.3 s)
        t += 20 * MS
        s = r.exchange(t, hold)
    assert s.p[0] == pytest.approx(0.5, abs=1e-3)


def test_frozen_rotors_never_move_but_report_the_torque():
    r = RigidRotors(1, p0=[0.2])
    r.frozen = True
    d = MotorDrive(np.zeros(1), np.array([1.2]), np.zeros(1), np.array([2.0]), np.zeros(1), np.array([9.0]))
    r.exchange(0, d)
    s = r.exchange(10**9, d)
    assert s.p[0] == 0.2 and s.v[0] == 0.0 and s.tau[0] == pytest.approx(2.0)


def test_static_imu_reads_plus_g_up_at_rest():
    acc, gyro, c = static_imu()(123)
    np.testing.assert_array_equal(acc, [0.0, 0.0, G0])
    np.testing.assert_array_equal(gyro, 0.0)
    assert c.dtype == bool and c.all()
    _, _, c2 = static_imu(9.81, contacts=(True, False, False, True))(0)
    np.testing.assert_array_equal(c2, [True, False, False, True])
