"""bruce.control.openloop: the open-loop LIP walker (eqs 2.152-2.165) as a pure component: timing of the pattern,
standing until the start, the swing foot's lift, and finite joint references.

(The walker in MuJoCo: tests/scenarios/test_gaits_demos.py.)"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.control.openloop import OpenLoopWalker, load_openloop_params


@pytest.fixture(scope="module")
def walker(robot):
    p = dataclasses.replace(load_openloop_params(), n_steps=3)
    w = OpenLoopWalker(robot, p)
    w.reset(1.0, np.tile(np.asarray(robot.joints.stand, float), 2))
    return w


def test_duration_is_the_double_stances_and_the_steps(walker):
    p = walker.params
    n_u = walker.pattern.u_ref.shape[0]
    assert walker.duration == pytest.approx(p.T_d + (n_u - 1) * (p.T_s + p.T_d) + p.T_d)
    assert walker.ready and walker.ik_failures == 0


def test_before_the_start_delay_the_references_are_the_standing_pose(robot, walker):
    q0 = np.tile(np.asarray(robot.joints.stand, float), 2)
    c, yaw, feet, yaws = walker.references(-0.3)
    c0, _, feet0, _ = walker.references(0.0)
    np.testing.assert_array_equal(c, c0)
    np.testing.assert_array_equal(feet, feet0)
    np.testing.assert_allclose(feet[:, 2], 0.0)
    assert yaw == yaws[0] == yaws[1] == 0.0
    q, dq = walker.step(1.0)            # t = reset time: still start_delay to go
    # the pattern puts the CoM over the feet midpoint: the standing pose's CoM is 0.13 mm off it sideways, so the
    # hip rolls move by 0.35 mrad and nothing else
    np.testing.assert_allclose(q, q0, atol=1e-3)
    np.testing.assert_allclose(q[[0, 2, 3, 4, 5, 7, 8, 9]], q0[[0, 2, 3, 4, 5, 7, 8, 9]], atol=1e-6)
    np.testing.assert_array_equal(dq, 0.0)   # the first tick has no previous one


def test_the_swing_foot_lifts_by_swing_height_at_mid_stance_and_lands(walker):
    p = walker.params
    a, b, kind, k = walker._segs[1]
    assert kind == "ss" and k == 0
    _, _, mid, _ = walker.references(0.5 * (a + b))
    sw = 0                                              # step 0: the left foot stands, the right swings
    assert mid[sw, 2] == pytest.approx(p.swing_height)
    assert mid[1 - sw, 2] == 0.0
    _, _, end, _ = walker.references(b)
    np.testing.assert_allclose(end[:, 2], 0.0, atol=1e-12)
    _, _, start, _ = walker.references(a)
    assert end[sw, 0] > start[sw, 0]                   # it moved forward (vx > 0)


def test_past_the_end_the_references_hold(walker):
    r1, r2 = walker.references(walker.duration), walker.references(walker.duration + 5.0)
    for x, y in zip(r1, r2):
        np.testing.assert_array_equal(x, y)


def test_joint_references_are_finite_with_finite_difference_rates(robot):
    p = dataclasses.replace(load_openloop_params(), n_steps=2, start_delay=0.0)
    w = OpenLoopWalker(robot, p)
    w.reset(0.0, np.tile(np.asarray(robot.joints.stand, float), 2))
    q_prev = None
    for k in range(1, 40):
        t = 0.01 * k + p.T_d                             # into the first single stance
        q, dq = w.step(t)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(dq))
        if q_prev is not None:
            np.testing.assert_allclose(dq, (q - q_prev) / 0.01, atol=1e-9)
        q_prev = q.copy()
    assert w.ik_failures == 0
