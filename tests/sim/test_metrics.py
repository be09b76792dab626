"""bruce.sim.metrics: the outcome of a run from ground truth (fall rule, divergence, distance, heading-frame mean
velocity after the first walking second, push verdicts; pure).

(flight_fraction is asserted by tests/scenarios/test_gaits.py::test_flight_metric_counts_ticks_without_contact.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.config import load_runtime
from bruce.control.rotations import rot_x, rot_z
from bruce.model.stand import stand_com_height
from bruce.sim.metrics import Metrics
from bruce.sim.push import Push

H = 0.36
Z3 = np.zeros(3)


def _m(**kw):
    return Metrics(H, 45.0, 0.6, **kw)


def test_for_robot_takes_the_stand_height_and_the_runtime_fall_rule(robot):
    m = Metrics.for_robot(robot, ground_height=0.01)
    fall = load_runtime()
    assert m.nominal_com_height == stand_com_height(robot)
    assert (m.tilt_deg, m.com_height_fraction, m.ground_height) == (fall.tilt_deg, fall.com_height_fraction, 0.01)


def test_fall_by_com_height_above_the_ground_latches_the_first_time():
    m = _m(ground_height=0.1)
    m.update(0.0, np.array([0, 0, 0.1 + 0.61 * H]), np.eye(3), Z3, Z3, False)
    assert not m.fell
    m.update(0.5, np.array([0, 0, 0.1 + 0.59 * H]), np.eye(3), Z3, Z3, False)   # below 60 % above the ground
    m.update(0.6, np.array([0, 0, 0.0]), np.eye(3), Z3, Z3, False)
    assert m.fell and m.t_fell == 0.5


def test_fall_by_tilt_and_max_tilt():
    m = _m()
    p = np.array([0, 0, H])
    m.update(0.0, p, rot_x(np.radians(30)), Z3, Z3, False)
    assert not m.fell and m.max_tilt_deg == pytest.approx(30.0)
    m.update(0.1, p, rot_z(2.0) @ rot_x(np.radians(46)), Z3, Z3, False)   # yaw does not count, tilt does
    assert m.fell and m.t_fell == 0.1 and m.max_tilt_deg == pytest.approx(46.0)


def test_divergence_is_a_failed_run_and_the_first_reason_counts():
    m = _m()
    m.update(0.0, np.array([0, 0, H]), np.eye(3), Z3, Z3, False)
    m.diverge(1.25, "Nan, Inf or huge value in QACC at t=1.25 s")
    m.diverge(2.0, "later")
    s = m.summary()
    assert s["fell"] and s["t_fell"] == 1.25 and s["failure"].startswith("Nan, Inf")


def test_distance_and_mean_velocity_in_the_heading_frame_after_the_first_walking_second():
    m = _m()
    R = rot_z(np.pi / 2)                     # heading: world +y
    v_w = np.array([0.0, 0.2, 0.0])          # forward in the heading frame
    w_b = np.array([0.0, 0.0, 0.1])
    for k in range(301):
        t = 0.01 * k
        v = v_w if t >= 1.0 else np.array([5.0, 5.0, 0.0])   # the first second is not averaged
        m.update(t, np.array([0.0, 0.2 * t, H]), R, v, w_b, walking=True)
    s = m.summary()
    np.testing.assert_allclose(s["mean_velocity"], [0.2, 0.0, 0.1], atol=1e-12)
    assert s["distance_m"] == pytest.approx(0.6)
    assert _m().summary()["mean_velocity"] == [0.0, 0.0, 0.0] and _m().summary()["distance_m"] == 0.0


def test_a_push_is_survived_unless_the_fall_comes_before_the_next_push_or_2_s_after_it():
    pushes = (Push(1.0, 20.0, 0.0, 0.1), Push(5.0, 20.0, 90.0, 0.1), Push(20.0, 5.0, 0.0, 0.1))
    m = _m(pushes=pushes)
    up, down = np.array([0, 0, H]), np.array([0, 0, 0.1])
    for k in range(0, 100):                  # up until 4.0 s: push 1 judged at 3.1 s, survived
        m.update(0.04 * k, up, np.eye(3), Z3, Z3, False)
    m.update(6.5, down, np.eye(3), Z3, Z3, False)   # falls 1.5 s after push 2 (before 5.1 + 2)
    m.update(10.0, down, np.eye(3), Z3, Z3, False)  # the run ends before push 3
    p = m.summary()["pushes"]
    assert [x["survived"] for x in p] == [True, False, False]
    assert [x["applied"] for x in p] == [True, True, False]
    assert p[1] == {"t": 5.0, "force": 20.0, "angle": 90.0, "duration": 0.1, "body": "torso", "applied": True,
                    "survived": False}
