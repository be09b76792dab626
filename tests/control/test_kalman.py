"""Kalman-filter estimator (bruce.control.kalman): synthetic data with known truth, selection, one short MuJoCo run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.control.estimator import Estimator
from bruce.control.kalman import KalmanEstimator, estimator_kind, load_kalman_params, make_estimator
from bruce.errors import ConfigError
from bruce.sim.scenario import scenario, with_overrides
from bruce.threads import estimation as est_mod
from bruce.threads.simrun import run_inline_scenario

G = 9.81


def _stand(robot):
    return np.tile(robot.joints.stand, 2)


def _spd(P):
    assert np.allclose(P, P.T, atol=0.0)
    assert np.linalg.eigvalsh(P).min() > 0.0


def test_selection_default_is_complementary(robot):
    assert estimator_kind() == "complementary"
    assert isinstance(make_estimator(robot), Estimator)
    assert estimator_kind({"kind": "kalman"}) == "kalman"
    with pytest.raises(ConfigError):
        estimator_kind({"kind": "ekf"})


def test_static_gyro_bias_converges(robot):
    """A standing robot with a constant roll/pitch gyro bias: the filter finds it (roll and pitch rates are observable
    through gravity and the feet), the tilt stays small and the covariance symmetric positive definite."""
    p, k = load_kalman_params()
    est = KalmanEstimator(robot, p, k)
    b = np.array([0.01, -0.008, 0.0])
    q, dq, con = _stand(robot), np.zeros(10), np.ones(4, bool)
    for i in range(7500):      # 15 s: the weak gravity update (gravity_std) gives a ~5 s time constant
        o = est.step(0.002 * i, np.array([0.0, 0.0, G]), b, q, dq, con)
    np.testing.assert_allclose(est.b_g[:2], b[:2], atol=1.2e-3)
    assert np.degrees(np.arccos(o.R_wb[2, 2])) < 0.3
    assert np.linalg.norm(o.v_wb) < 5e-3
    _spd(est.P)


def test_static_accel_bias_is_estimated(robot):
    """A vertical accelerometer bias on a standing robot: the leg kinematics hold the base, so the bias, not a
    velocity, explains the reading. With the datasheet's accelerometer noise (0.002 m/s^2/sqrt(Hz)): the configured,
    inflated 0.3 hides a 0.02 m/s^2 bias for minutes (sigma_b ~ q / sqrt(T); docs/dev/issue-23-estimation.md)."""
    p, k = load_kalman_params()
    est = KalmanEstimator(robot, p, dataclasses.replace(k, accel_noise=0.002, init_accel_bias_std=0.05))
    ba = 0.02
    q, dq, con = _stand(robot), np.zeros(10), np.ones(4, bool)
    for i in range(2500):
        o = est.step(0.002 * i, np.array([0.0, 0.0, G + ba]), np.zeros(3), q, dq, con)
    assert est.b_a[2] == pytest.approx(ba, abs=2e-3)
    assert abs(o.v_wb[2]) < 2e-3
    _spd(est.P)


def test_constant_velocity_flight_is_predicted(robot):
    """Contact-free prediction: after standing, the accelerometer reads free fall (zero specific force) and no foot
    is in contact. The base follows the ballistic path from the touch-off velocity (here 0: a drop), with no filter
    lag: the complementary filter's smoothed accelerometer lags the step and drifts."""
    p, k = load_kalman_params()
    kf, cf = KalmanEstimator(robot, p, k), Estimator(robot, p)
    q, dq = _stand(robot), np.zeros(10)
    n0, n1 = 500, 100
    for e in (kf, cf):
        for i in range(n0):
            e.step(0.002 * i, np.array([0.0, 0.0, G]), np.zeros(3), q, dq, np.ones(4, bool))
    z0k, z0c = kf.out.p_wb[2], cf.out.p_wb[2]
    for i in range(n0, n0 + n1):
        for e in (kf, cf):
            o = e.step(0.002 * i, np.zeros(3), np.zeros(3), q, dq, np.zeros(4, bool))
    T = 0.002 * (n1 - 1)
    z_true = -0.5 * G * T ** 2
    assert kf.out.p_wb[2] - z0k == pytest.approx(z_true, abs=2e-3)
    assert kf.out.v_wb[2] == pytest.approx(-G * T, abs=0.03)
    assert abs(kf.out.p_wb[2] - z0k - z_true) < abs(cf.out.p_wb[2] - z0c - z_true)
    assert not kf.out.stance.any()
    _spd(kf.P)


def test_horizontal_constant_velocity_flight(robot):
    """A flight at constant horizontal velocity (what the filter knows at takeoff) keeps that velocity: prediction
    from the unbiased IMU, the covariance growing but symmetric positive definite."""
    p, k = load_kalman_params()
    est = KalmanEstimator(robot, p, k)
    q, dq = _stand(robot), np.zeros(10)
    for i in range(200):
        est.step(0.002 * i, np.array([0.0, 0.0, G]), np.zeros(3), q, dq, np.ones(4, bool))
    est.out.v_wb[:] = [0.3, -0.1, 0.0]          # the state at takeoff
    for i in range(200, 205):                    # the switches' debounce: then no foot is in contact
        o = est.step(0.002 * i, np.zeros(3), np.zeros(3), q, dq, np.zeros(4, bool))
    assert not o.stance.any()
    v0, x0 = o.v_wb[:2].copy(), o.p_wb.copy()
    assert np.linalg.norm(v0 - [0.3, -0.1]) < 0.02
    P0 = np.trace(est.P[3:6, 3:6])
    for i in range(205, 305):
        o = est.step(0.002 * i, np.zeros(3), np.zeros(3), q, dq, np.zeros(4, bool))
    np.testing.assert_allclose(o.v_wb[:2], v0, atol=1e-5)     # only the estimated bias and tilt act
    np.testing.assert_allclose(o.p_wb[:2] - x0[:2], v0 * 0.002 * 100, atol=1e-5)
    assert np.trace(est.P[3:6, 3:6]) > P0
    _spd(est.P)


def test_output_record_matches_complementary_layout(robot):
    """Same output fields, same shapes, consistent: q packs p and the quaternion, dcm = c + cdot / omega."""
    p, k = load_kalman_params()
    kf, cf = KalmanEstimator(robot, p, k), Estimator(robot, p)
    q, dq, con = _stand(robot), np.zeros(10), np.ones(4, bool)
    for i in range(50):
        a = kf.step(0.002 * i, np.array([0.0, 0.0, G]), np.zeros(3), q, dq, con)
        b = cf.step(0.002 * i, np.array([0.0, 0.0, G]), np.zeros(3), q, dq, con)
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        assert np.shape(va) == np.shape(vb), f.name
    np.testing.assert_allclose(a.q[:3], a.p_wb)
    np.testing.assert_allclose(a.dcm, a.p_com + a.v_com / a.omega)
    np.testing.assert_allclose(a.p_wb, b.p_wb, atol=1e-6)    # standing still: both at the same pose
    np.testing.assert_allclose(a.p_wm[:, 2], 0.0, atol=1e-6)


def test_bad_input_is_held(robot):
    est = KalmanEstimator(robot, *load_kalman_params())
    q = _stand(robot)
    est.step(0.0, np.array([0.0, 0.0, G]), np.zeros(3), q, np.zeros(10), np.ones(4, bool))
    p = est.out.p_wb.copy()
    est.step(0.002, np.array([np.nan, 0.0, G]), np.zeros(3), q, np.zeros(10), np.ones(4, bool))
    assert est.out.bad_input == 1
    np.testing.assert_array_equal(est.out.p_wb, p)


def test_kalman_keeps_bruce_walking_in_mujoco(robot, monkeypatch):
    """A short closed-loop inline MuJoCo walk (3 s at 0.3 m/s) with the Kalman filter in the loop (selected as
    ``kind = "kalman"`` would): BRUCE stays up."""
    monkeypatch.setattr(est_mod, "make_estimator", lambda r, gait: KalmanEstimator(r, *load_kalman_params(gait=gait)))
    _, summary = run_inline_scenario(robot, with_overrides(scenario("walk"), duration=3.0))
    assert not summary["fell"]
