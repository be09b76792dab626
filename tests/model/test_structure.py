"""bruce.model.structure: the kinematic tree as plain data (Table 2.4 placements, foot points of eq. 2.10)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.config import LINK_NAMES
from bruce.enums import CONTACTS, FOOT_POINTS, LEGS
from bruce.model import structure as S


def test_joint_order_and_names_right_leg_first(robot):
    js = S.all_joints(robot)
    assert [j.name for j in js] == [f"{n}_{leg}" for leg in LEGS for n in LINK_NAMES]
    assert [j.index for j in js] == list(range(5)) * 2
    for j in js:
        assert (j.lower, j.upper) == (robot.joints.lower[j.index], robot.joints.upper[j.index])
        assert j.inertia == robot.link(j.name[:-2], j.leg)


def test_hip_yaw_placement_mirrors_the_legs(robot):
    k = robot.kin
    r, l = S.leg_joints(robot, "r")[0], S.leg_joints(robot, "l")[0]
    np.testing.assert_array_equal(r.p_parent, [k.hx, -k.hy, -k.hz])
    np.testing.assert_array_equal(l.p_parent, [k.hx, k.hy, -k.hz])
    # the rest of the chain is the same for both legs (modified DH, Table 2.4)
    for a, b in zip(S.leg_joints(robot, "r")[1:], S.leg_joints(robot, "l")[1:]):
        np.testing.assert_array_equal(a.R_parent, b.R_parent)
        np.testing.assert_array_equal(a.p_parent, b.p_parent)


def test_placements_are_rotations_with_exact_zeros(robot):
    for j in S.all_joints(robot):
        np.testing.assert_allclose(j.R_parent @ j.R_parent.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(j.R_parent) == pytest.approx(1.0)
        assert set(np.unique(j.R_parent)) <= {-1.0, 0.0, 1.0}   # cos(pi/2) = 6e-17 rounded to an exact 0
    R2 = S.leg_joints(robot, "r")[1].R_parent
    np.testing.assert_array_equal(R2, S.rot_x(-np.pi / 2).round(15) + 0.0)


def test_foot_points_sit_on_the_sole_at_the_toe_mid_heel_offsets(robot):
    k = robot.kin
    for leg in LEGS:
        fps = {f.point: f for f in S.foot_points(robot, leg)}
        assert tuple(fps) == FOOT_POINTS
        np.testing.assert_array_equal(fps["toe"].p_5, [k.a5, k.a_toe, 0.0])
        np.testing.assert_array_equal(fps["mid"].p_5, [k.a5, 0.0, 0.0])
        np.testing.assert_array_equal(fps["heel"].p_5, [k.a5, -k.a_heel, 0.0])
        np.testing.assert_array_equal(fps["ankle"].p_5, np.zeros(3))
        for f in fps.values():
            assert f.name == f"{f.point}_{leg}"
            np.testing.assert_array_equal(f.R_5f, S.R_5F)
            assert f.R_5f is not S.R_5F   # a copy per point: the module constant cannot be changed through it
    assert S.foot_a6(robot, "toe") == k.a_toe and S.foot_a6(robot, "heel") == -k.a_heel
    with pytest.raises(KeyError):
        S.foot_a6(robot, "ankle")


def test_R_5F_maps_the_ankle_frame_to_the_foot_frame():
    """eq. 2.10: the foot x axis (forward) is the ankle link's y, the foot z (up) its -x (the sole is at +a5 x)."""
    np.testing.assert_array_equal(S.R_5F[:, 0], [0, 1, 0])
    np.testing.assert_array_equal(S.R_5F[:, 2], [-1, 0, 0])
    assert np.linalg.det(S.R_5F) == 1.0


def test_contact_points_are_the_contacts_vocabulary():
    assert tuple(f"{p}_{leg}" for p, leg in S.CONTACT_POINTS) == CONTACTS
