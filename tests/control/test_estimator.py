"""Estimator unit tests without the simulator: filters, dt from time stamps, tilt correction, contacts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce import GRAVITY
from bruce.control.dcm.params import load_gait
from bruce.control.estimator import Estimator, check_estimator_table, load_estimator_params
from bruce.control.rotations import exp3, log3, quat_xyzw, tilt_correction
from bruce.enums import Phase
from bruce.errors import ConfigError

G = 9.81


def _static_inputs(robot):
    q = np.tile(robot.joints.stand, 2)
    return np.array([0.0, 0.0, G]), np.zeros(3), q, np.zeros(10), np.ones(4, dtype=bool)


def test_config_loads_and_validates():
    p = load_estimator_params()
    assert p.alpha_tilt == pytest.approx(0.001)
    with pytest.raises(ConfigError):
        dataclasses.replace(load_estimator_params(), alpha_gyro=1.5).validate()


def test_the_lip_height_and_gravity_have_one_source_each():
    """The DCM's LIP height is the running gait's com_height (gait.toml), gravity is bruce.GRAVITY: estimator.toml
    repeats neither, and a file that still carries them is refused (one line)."""
    for gait in ("walk", "hop1"):
        p = load_estimator_params(gait=gait)
        assert p.lip_height == load_gait(f"bruce.{gait}").com_height
        assert p.gravity == GRAVITY
    assert load_estimator_params(gait="hop1").lip_height != load_estimator_params().lip_height   # 0.345 vs 0.365
    with pytest.raises(ConfigError, match="dcm"):
        check_estimator_table({"dcm": {"lip_height": 0.365}})
    with pytest.raises(ConfigError, match="gravity"):
        check_estimator_table({"imu": {"gravity": 9.81}})


def test_static_robot_stays_put(robot):
    est = Estimator(robot, load_estimator_params())
    acc, gyr, q, dq, con = _static_inputs(robot)
    for k in range(500):
        o = est.step(0.002 * k, acc, gyr, q, dq, con)
    assert np.allclose(o.R_wb, np.eye(3), atol=1e-9)
    assert np.allclose(o.v_wb, 0.0, atol=1e-9)
    # feet on the ground (mid points at z = 0), base above them
    assert np.allclose(o.p_wm[:, 2], 0.0, atol=1e-9)
    assert o.p_wb[2] > 0.3
    assert o.stance.all() and o.contacts.all()
    np.testing.assert_allclose(o.q[3:7], quat_xyzw(o.R_wb))
    assert o.omega == pytest.approx(np.sqrt(G / 0.365))
    np.testing.assert_allclose(o.dcm, o.p_com + o.v_com / o.omega)


@pytest.mark.parametrize("rate_hz", [250.0, 500.0, 1000.0])
def test_yaw_integration_uses_timestamps(robot, rate_hz):
    """A constant yaw rate integrates to rate * T whatever the tick rate (dt from the stamps, not a constant)."""
    p = dataclasses.replace(load_estimator_params(), alpha_gyro=1.0, alpha_accel=1.0, alpha_joint_velocity=1.0)
    est = Estimator(robot, p)
    acc, _, q, dq, con = _static_inputs(robot)
    wz = 0.5
    n = int(rate_hz)   # 1 s
    for k in range(n + 1):
        o = est.step(k / rate_hz, acc, np.array([0.0, 0.0, wz]), q, dq, con)
    yaw = np.arctan2(o.R_wb[1, 0], o.R_wb[0, 0])
    assert yaw == pytest.approx(wz * 1.0, abs=1e-9)


def test_tilt_correction_converges(robot):
    """Start with the estimate tilted 5 deg: the accelerometer pulls it back at the rate alpha_tilt per tick."""
    p = dataclasses.replace(load_estimator_params(), alpha_tilt=0.01)
    est = Estimator(robot, p)
    acc, gyr, q, dq, con = _static_inputs(robot)
    est.step(0.0, acc, gyr, q, dq, con)
    est.out.R_wb[:] = exp3(np.array([np.radians(5.0), 0.0, 0.0]))
    errs = []
    for k in range(1, 800):
        o = est.step(0.002 * k, acc, gyr, q, dq, con)
        errs.append(np.linalg.norm(log3(o.R_wb)))
    assert errs[-1] < 0.01 * np.radians(5.0)
    assert errs[99] == pytest.approx(np.radians(5.0) * 0.99 ** 100, rel=0.05)


def test_tilt_correction_rotation():
    R = exp3(np.array([0.1, -0.2, 0.3]))
    f_b = R.T @ np.array([0.0, 0.0, G])              # consistent measurement: no correction
    np.testing.assert_allclose(tilt_correction(R, f_b, 0.5), np.eye(3), atol=1e-12)
    f_b = np.array([0.0, G, 0.0])                    # gravity read along +y: 90 deg tilt, full correction
    dR = tilt_correction(np.eye(3), f_b, 1.0)
    np.testing.assert_allclose(dR @ f_b, [0.0, 0.0, G], atol=1e-9)
    np.testing.assert_allclose(tilt_correction(np.eye(3), np.zeros(3), 1.0), np.eye(3))


def test_base_velocity_from_leg_odometry(robot):
    """Joints moving while the feet are in contact: the base must move opposite to the feet's base-frame velocity;
    a finite-difference of the estimated position agrees with the estimated velocity."""
    p = dataclasses.replace(load_estimator_params(), alpha_joint_velocity=1.0, alpha_velocity=1.0, alpha_position=1.0)
    est = Estimator(robot, p)
    acc, gyr, q0, _, con = _static_inputs(robot)
    dt = 0.002
    rate = np.zeros(10)
    rate[[2, 7]] = 0.2          # hip pitch
    rate[[3, 8]] = -0.4         # knee
    rate[[4, 9]] = 0.2          # ankle: legs shorten, base sinks
    ps, vs = [], []
    for k in range(200):
        o = est.step(k * dt, acc, gyr, q0 + rate * k * dt, rate, con)
        ps.append(o.p_wb.copy())
        vs.append(o.v_wb.copy())
    ps, vs = np.array(ps), np.array(vs)
    fd = np.gradient(ps[:, 2], dt)
    np.testing.assert_allclose(vs[10:-10, 2], fd[10:-10], atol=1e-3)
    assert vs[100, 2] < -0.01
    np.testing.assert_allclose(o.p_wm[:, 2], 0.0, atol=1e-9)     # anchored feet stay on the ground


def test_phase_hint_gates_odometry(robot):
    est = Estimator(robot, load_estimator_params())
    acc, gyr, q, dq, con = _static_inputs(robot)
    o = est.step(0.0, acc, gyr, q, dq, con, phase_hint=int(Phase.RIGHT_STANCE))
    assert list(o.stance) == [True, False]
    o = est.step(0.002, acc, gyr, q, dq, con, phase_hint=int(Phase.FLIGHT))
    assert list(o.stance) == [False, False]


def test_bad_input_holds_estimate(robot):
    est = Estimator(robot, load_estimator_params())
    acc, gyr, q, dq, con = _static_inputs(robot)
    o = est.step(0.0, acc, gyr, q, dq, con)
    p0 = o.p_wb.copy()
    o = est.step(0.002, acc * np.nan, gyr, q, dq, con)
    assert o.bad_input == 1
    np.testing.assert_allclose(o.p_wb, p0)
    assert np.all(np.isfinite(o.q))


def test_contact_debouncing(robot):
    """A switch must read its new state debounce_ticks (2) consecutive ticks to flip; a one-tick glitch does not."""
    est = Estimator(robot, load_estimator_params())
    acc, gyr, q, dq, con = _static_inputs(robot)
    o = est.step(0.0, acc, gyr, q, dq, con)
    assert o.contacts.all()
    off = np.array([True, True, False, True])
    o = est.step(0.002, acc, gyr, q, dq, off)
    assert o.contacts.all()                              # one tick: not yet
    o = est.step(0.004, acc, gyr, q, dq, con)
    o = est.step(0.006, acc, gyr, q, dq, off)
    assert o.contacts.all()                              # the glitch reset the streak
    o = est.step(0.008, acc, gyr, q, dq, off)
    assert list(o.contacts) == list(off)


def test_kernel_tilt_matches_reference():
    from bruce.control.estimator_kernels import tilt_rotation

    rng = np.random.default_rng(0)
    out = np.zeros((3, 3))
    for _ in range(20):
        R = exp3(rng.normal(size=3))
        f = rng.normal(size=3) * 5
        a = rng.uniform(0, 1)
        tilt_rotation(R, f, a, out)
        np.testing.assert_allclose(out, tilt_correction(R, f, a), atol=1e-12)


def test_actuator_space_input_equals_joint_space(robot):
    from bruce.model.actuator import actuator_from_joint_pos, actuator_from_joint_vel

    a, b = Estimator(robot, load_estimator_params()), Estimator(robot, load_estimator_params())
    acc, gyr, q, _, con = _static_inputs(robot)
    rng = np.random.default_rng(5)
    for k in range(20):
        th = q + rng.normal(0, 0.02, 10)
        thd = rng.normal(0, 0.5, 10)
        phi, phid = np.zeros(10), np.zeros(10)
        actuator_from_joint_pos(th, phi)
        actuator_from_joint_vel(thd, phid)
        oa = a.step(0.002 * k, acc, gyr, th, thd, con)
        ob = b.step_actuator(0.002 * k, acc, gyr, phi, phid, con)
        np.testing.assert_allclose(ob.q, oa.q, atol=1e-12)
        np.testing.assert_allclose(ob.v, oa.v, atol=1e-12)
