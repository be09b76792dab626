"""bruce.control.seesaw: the kinematic seesaw balancer (eqs 2.146-2.151) as a pure component: a level board holds
the standing pose, a pitched torso moves the board estimate against the error, bounded; the config is checked.

(The balancer on a simulated seesaw: tests/scenarios/test_gaits_demos.py.)"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.control.rotations import exp3, log3, rot_y, rot_z
from bruce.control.seesaw import SeesawBalancer, load_seesaw_gains
from bruce.errors import ConfigError
from bruce.model.kinematics import fk


@pytest.fixture(scope="module")
def gains():
    return load_seesaw_gains()


def _stand(robot):
    return np.tile(np.asarray(robot.joints.stand, float), 2)


def test_upright_at_rest_keeps_the_standing_pose(robot, gains):
    b = SeesawBalancer(robot, gains)
    assert not b.ready
    q0 = _stand(robot)
    b.reset(q0, rot_z(0.7))                               # any heading: the reference is upright at that heading
    assert b.ready
    for _ in range(5):
        q = b.step(0.002, rot_z(0.7), np.zeros(3))
    np.testing.assert_allclose(q, q0, atol=1e-9)
    np.testing.assert_allclose(b.e, 0.0, atol=1e-12)
    assert b.ik_failures == 0


def test_a_pitched_torso_moves_the_board_estimate_against_the_error(robot, gains):
    b = SeesawBalancer(robot, gains)
    q0 = _stand(robot)
    b.reset(q0, np.eye(3))
    pitch = 0.05
    b.step(0.002, rot_y(pitch), np.zeros(3))
    np.testing.assert_allclose(b.e, [0.0, -pitch, 0.0], atol=1e-12)      # e = Log(R_b^T R_ref)
    a = log3(b.R_s)
    assert a[1] > 0.0 and abs(a[0]) < 1e-12 and abs(a[2]) < 1e-12        # estimate = -(kp e + ki eps): + pitch
    # the feet in the reference base frame follow the estimated board: the right mid-foot rotates with R_s
    th = b.q_ref[:5]
    mid_b = fk(robot, "r", th)["mid"]
    c = 0.5 * (fk(robot, "r", q0[:5])["mid"] + fk(robot, "l", q0[5:])["mid"])
    want = c + b.R_s @ (fk(robot, "r", q0[:5])["mid"] - c)
    np.testing.assert_allclose(mid_b, want, atol=1e-6)


def test_the_correction_is_bounded_and_the_integral_does_not_wind_up(robot, gains):
    b = SeesawBalancer(robot, gains)
    b.reset(_stand(robot), np.eye(3))
    for _ in range(200):
        b.step(0.01, exp3([0.0, 0.8, 0.0]), np.zeros(3))   # a large, persistent error
    assert np.linalg.norm(log3(b.R_s)) <= gains.max_correction + 1e-12
    assert np.linalg.norm(gains.ki * b.eps) <= gains.max_correction + gains.kp * 0.8 + 1e-9


def test_gravity_feed_forward_carries_the_weight(robot, gains):
    b = SeesawBalancer(robot, gains)
    tau = b.gravity_torques(_stand(robot), np.eye(3))
    assert tau.shape == (10,) and np.all(np.isfinite(tau))
    assert abs(tau[3]) > 0.1 and abs(tau[8]) > 0.1            # the knees hold the weight
    np.testing.assert_allclose(tau[[2, 3, 4]], tau[[7, 8, 9]], rtol=1e-9)   # mirrored legs, same pitch torques


def test_gains_come_from_demos_toml_ranged(tmp_path):
    g = load_seesaw_gains()
    assert all(f.name in dataclasses.asdict(g) for f in dataclasses.fields(g))
    p = tmp_path / "demos.toml"
    p.write_text("[seesaw]\nkp = -1.0\nki = 1.0\nkd = 0.1\njoint_kp = 1.0\njoint_kd = 1.0\nmax_correction = 0.5\n"
                 "gravity_ff = true\n")
    with pytest.raises(ConfigError) as e:
        load_seesaw_gains(str(p))
    assert "demos.toml [seesaw]" in str(e.value) and "kp" in str(e.value) and "\n" not in str(e.value)
