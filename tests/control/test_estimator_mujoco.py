"""Estimator against MuJoCo ground truth in the closed loop (estimator + WBC + simulator), swaying the CoM."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.rotations import log3
from tests.mj_harness import Loop


def _errors(log):
    ori = np.degrees([np.linalg.norm(log3(a.T @ b)) for a, b in zip(log["R_true"], log["R_est"])])
    dv = log["v_true"] - log["v_est"]
    return ori, float(np.sqrt(np.mean(np.sum(dv ** 2, axis=1))))


def _sway(loop, ax=0.01, ay=0.02, az=0.01):
    """CoM reference swaying in x (0.3 Hz), y (0.5 Hz) and z (0.4 Hz) around the initial hold reference."""
    def fn(t, o, ref):
        for k, (a, f) in enumerate(((ax, 0.3), (ay, 0.5), (az, 0.4))):
            w = 2 * np.pi * f
            ref.p_com[k] = loop.ref0.p_com[k] + a * np.sin(w * t)
            ref.v_com[k] = a * w * np.cos(w * t)
            ref.a_com[k] = -a * w * w * np.sin(w * t)
    return fn


@pytest.fixture(scope="module")
def sway_log(robot):
    loop = Loop(robot)
    loop.ref_fn = _sway(loop)
    return loop.run(10.0)


def test_sway_tracks_reference(sway_log):
    c = sway_log["com_true"]
    assert c[:, 1].max() - c[:, 1].min() > 0.03       # it really sways (+-2 cm commanded)
    assert not np.any(sway_log["fallback"])


def test_estimator_vs_truth_while_swaying(sway_log):
    ori, v_rms = _errors(sway_log)
    assert ori.max() <= 1.0
    assert v_rms <= 0.05
    # CoM estimate: consistent up to the constant offset of the initial position guess
    dc = sway_log["com_true"] - sway_log["com_est"]
    assert np.abs(dc - dc[0]).max() < 0.01


def test_estimator_with_imu_noise(robot):
    """Noisy IMU (0.05 m/s^2, 0.005 rad/s white noise): standing 3 s, errors stay within the bounds."""
    loop = Loop(robot, accel_noise_std=0.05, gyro_noise_std=0.005)
    log = loop.run(3.0)
    ori, v_rms = _errors(log)
    assert ori.max() <= 1.0
    assert v_rms <= 0.05
