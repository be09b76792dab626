"""Analytic leg IK (eqs 2.87-2.113): round trips over the working range, clear errors, never NaN."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bruce.errors import UserError
from bruce.model.ik import IKError, LegIK, ik
from bruce.model.kinematics import FOOT_POINTS, fk, kin_params, leg_fk, leg_index
from bruce.model.limits import LegLimits
from tests.model.test_kinematics import random_legs


@pytest.mark.parametrize("leg", ["r", "l"])
def test_fk_ik_round_trip_over_working_range(robot, leg):
    """Random poses within the joint limits (knee theta_4 <= 0, the IK branch): IK(FK(theta)) == theta for every
    foot point, and FK(IK(target)) == target."""
    solver = LegIK(robot, leg)
    kin = kin_params(robot)
    k = leg_index(leg)
    p, R = np.zeros((4, 3)), np.zeros((3, 3))
    for th in random_legs(robot, 400, seed=40 + k, knee_nonpositive=True):
        leg_fk(th, kin, k, p, R)
        for i, name in enumerate(FOOT_POINTS):
            sol = solver.solve(p[i].copy(), R[:, 0] * 2.5, name)      # direction length does not matter
            np.testing.assert_allclose(sol, th, atol=1e-9)
            back = fk(robot, leg, sol)
            np.testing.assert_allclose(back[name], p[i], atol=1e-9)


def test_ik_of_configured_stand_pose(robot):
    out = fk(robot, "l", robot.joints.stand)
    th = ik(robot, "l", out["mid"], out["R"][:, 0], "mid")
    np.testing.assert_allclose(th, robot.joints.stand, atol=1e-9)


def test_hyperextended_knee_is_solved_on_the_nonpositive_branch(robot):
    """theta_4 in (0, 0.25] is within limits, but the IK returns the s4 <= 0 branch (the dissertation's choice); the
    solution still reaches the same point and direction, or raises."""
    th = np.array([-np.pi / 2, np.pi / 2, -0.1, 0.2, -0.1])
    out = fk(robot, "r", th)
    try:
        sol = ik(robot, "r", out["ankle"], out["R"][:, 0], "ankle")
    except IKError:
        return
    assert sol[3] <= 0
    np.testing.assert_allclose(fk(robot, "r", sol)["ankle"], out["ankle"], atol=1e-9)


def test_unreachable_target_raises_clear_error_naming_target(robot):
    k = robot.kin
    far = [k.hx, -k.hy, -k.hz - k.a3 - k.a4 - k.a5 - 0.01]
    with pytest.raises(IKError) as e:
        ik(robot, "r", far, [1, 0, 0], "mid")
    msg = str(e.value)
    assert "unreachable" in msg and "right leg" in msg and "mid" in msg and "-0.4786" in msg
    assert "0.4148 m from the hip pitch axis" in msg
    assert isinstance(e.value, UserError) and "\n" not in msg


@pytest.mark.parametrize("x_dir, word", [([0, 0, 0], "zero length"), ([np.nan, 0, 1], "finite"),
                                         ([0, 0, 1], "parallel")])
def test_invalid_directions_raise(robot, x_dir, word):
    k = robot.kin
    with pytest.raises(IKError, match=word):
        ik(robot, "l", [k.hx, k.hy, -0.4], x_dir, "ankle")


def test_reversed_foot_violates_limits(robot):
    with pytest.raises(IKError, match="joint limits"):
        ik(robot, "l", [0.03, 0.076, -0.42], [-1, 0, 0], "mid")
    th = ik(robot, "l", [0.03, 0.076, -0.42], [-1, 0, 0], "mid", check_limits=False)
    assert np.all(np.isfinite(th))


def test_ankle_outside_knee_dependent_range_is_reported(robot):
    """A straight leg with the toe pitched 80 deg down: inside the constant ankle limit (1.5 rad) only after the
    table, which allows at most 60 deg of DH ankle at a straight knee (Table 2.3 row 0 deg)."""
    L = LegLimits.from_robot(robot)
    th = np.array([-np.pi / 2, np.pi / 2, 0.0, -0.05, 0.0])
    lo, hi = L.ankle_range(th[3])
    th[4] = hi + 0.05
    assert th[4] < robot.joints.upper[4]
    out = fk(robot, "r", th)
    with pytest.raises(IKError, match="Table 2.3"):
        ik(robot, "r", out["ankle"], out["R"][:, 0], "ankle")


def test_unknown_point_and_bad_shapes(robot):
    with pytest.raises(IKError, match="unknown foot point"):
        ik(robot, "r", [0, 0, -0.4], [1, 0, 0], "knee")
    with pytest.raises(IKError, match="3 values"):
        ik(robot, "r", [0, -0.4], [1, 0, 0])


@settings(max_examples=300, deadline=None)
@given(p=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       x=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       point=st.sampled_from(FOOT_POINTS), leg=st.sampled_from("rl"), limits=st.booleans())
def test_ik_never_returns_nan(robot, p, x, point, leg, limits):
    """Any target: either an IKError, or finite angles whose FK reaches the target."""
    try:
        th = ik(robot, leg, p, x, point, check_limits=limits)
    except IKError:
        return
    assert np.all(np.isfinite(th))
    out = fk(robot, leg, th)
    np.testing.assert_allclose(out[point], p, atol=1e-7)
    np.testing.assert_allclose(out["R"][:, 0], np.asarray(x) / np.linalg.norm(x), atol=1e-7)
