"""bruce.control.rotations: the SO(3) helpers keep their promises (right-handed, radians, w >= 0 quaternions)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.control import rotations as R


def test_elementary_rotations_are_right_handed():
    # x -> y under +90 deg about z, y -> z about x, z -> x about y (right-hand rule)
    np.testing.assert_allclose(R.rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(R.rot_x(np.pi / 2) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(R.rot_y(np.pi / 2) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    # and each one is exp3 of its axis
    for rot, axis in ((R.rot_x, 0), (R.rot_y, 1), (R.rot_z, 2)):
        w = np.zeros(3)
        w[axis] = 0.7
        np.testing.assert_allclose(rot(0.7), R.exp3(w), atol=1e-14)


def test_log3_inverts_exp3_and_angle_in_0_pi():
    rng = np.random.default_rng(0)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = rng.uniform(0.0, np.pi - 1e-3)
        w = R.log3(R.exp3(axis * ang))
        np.testing.assert_allclose(w, axis * ang, atol=1e-9)
    # an angle beyond pi comes back as the equivalent rotation with angle <= pi
    w = R.log3(R.rot_z(1.5 * np.pi))
    assert np.linalg.norm(w) <= np.pi + 1e-12
    np.testing.assert_allclose(w, [0, 0, -0.5 * np.pi], atol=1e-12)
    # accepts lists (asarray)
    np.testing.assert_allclose(R.exp3([0.0, 0.0, 0.0]), np.eye(3))


@pytest.mark.parametrize("w", [[0.3, -0.2, 0.1], [np.pi - 0.01, 0, 0], [0, 3.0, 0.1], [0.1, 0.2, -3.1], [0, 0, 0]])
def test_quat_xyzw_matches_pinocchio_with_w_nonnegative(w):
    Rm = R.exp3(np.asarray(w, float))
    q = R.quat_xyzw(Rm)
    assert q[3] >= 0.0
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12
    ref = pin.Quaternion(Rm).coeffs()  # (x, y, z, w)
    ref = ref if ref[3] >= 0 else -ref
    np.testing.assert_allclose(q, ref, atol=1e-12)


def test_quat_xyzw_writes_into_out():
    out = np.zeros(4)
    q = R.quat_xyzw(R.rot_x(0.4), out=out)
    assert q is out
    np.testing.assert_allclose(out, [np.sin(0.2), 0, 0, np.cos(0.2)], atol=1e-15)


def test_yaw_of_reads_heading_through_pitch_and_roll():
    Rm = R.rot_z(2.5) @ R.rot_y(0.3) @ R.rot_x(-0.2)
    assert R.yaw_of(Rm) == pytest.approx(2.5, abs=1e-12)
    assert R.yaw_of(R.rot_z(-3.0)) == pytest.approx(-3.0, abs=1e-12)


def test_tilt_correction_turns_measured_up_toward_world_z():
    # base pitched by 0.2 rad with an estimate saying level: the accelerometer's +g lies off world z
    f_b = R.rot_y(0.2).T @ np.array([0.0, 0.0, 9.81])
    Rest = np.eye(3)
    full = R.tilt_correction(Rest, f_b, 1.0)
    np.testing.assert_allclose(full @ (Rest @ f_b) / 9.81, [0, 0, 1], atol=1e-12)  # alpha 1: all the way
    half = R.tilt_correction(Rest, f_b, 0.5)
    assert np.linalg.norm(R.log3(half)) == pytest.approx(0.1, abs=1e-12)  # a fraction alpha of the angle
    assert R.log3(half)[2] == pytest.approx(0.0, abs=1e-15)  # never a yaw correction (axis in the xy plane)


def test_tilt_correction_identity_cases():
    np.testing.assert_array_equal(R.tilt_correction(np.eye(3), np.zeros(3), 0.5), np.eye(3))  # free fall
    np.testing.assert_array_equal(R.tilt_correction(np.eye(3), np.array([np.nan, 0, 9.8]), 0.5), np.eye(3))
    np.testing.assert_array_equal(R.tilt_correction(np.eye(3), np.array([1.0, 0, 9.8]), 0.0), np.eye(3))
    np.testing.assert_array_equal(R.tilt_correction(np.eye(3), np.array([0, 0, 9.8]), 0.5), np.eye(3))  # level
    # upside down (g along -z): an alpha fraction of a half turn about x
    upside = R.tilt_correction(np.eye(3), np.array([0, 0, -9.8]), 0.25)
    np.testing.assert_allclose(R.log3(upside), [0.25 * np.pi, 0, 0], atol=1e-12)
