"""bruce.control.estimator_kernels: the estimator's small kernels against the Python functions they replace
(bit for bit where the docstring promises the same expressions) and the layout of the model outputs.

(tilt_rotation against rotations.tilt_correction, and the whole kernel through the estimator:
tests/control/test_estimator.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control import estimator_kernels as K
from bruce.control.rotations import exp3, quat_xyzw


@pytest.mark.parametrize("w", [[0.0, 0.0, 0.0], [1e-14, 0.0, 0.0], [0.3, -0.2, 0.1], [0.0, 3.0, 0.1],
                               [np.pi - 1e-3, 0.0, 0.0]])
def test_exp3_is_rodrigues(w):
    out = np.empty((3, 3))
    K.exp3(np.asarray(w, float), out)
    np.testing.assert_allclose(out, exp3(np.asarray(w, float)), atol=1e-15)


@pytest.mark.parametrize("w", [[0.3, -0.2, 0.1], [np.pi - 0.01, 0, 0], [0, 3.0, 0.1], [0.1, 0.2, -3.1],
                               [0.0, 0.0, 0.0]])
def test_quat_then_normalised_is_quat_xyzw_bit_for_bit(w):
    R = exp3(np.asarray(w, float))
    q = np.empty(4)
    K.quat_unnormalised(R, q)
    q /= np.sqrt(q @ q)
    np.testing.assert_array_equal(q, quat_xyzw(R))


def test_pack_model_state_layout():
    p_wb, w_bb = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])
    qj, dq = np.arange(10.0), -np.arange(10.0)
    quat = np.array([0.0, 0.0, 2.0, 0.0])
    q, v, q_joints, qb, vb = np.zeros(17), np.full(16, 7.0), np.zeros(10), np.zeros(17), np.full(16, 7.0)
    K.pack_model_state(p_wb, w_bb, qj, dq, quat, 2.0, q, v, q_joints, qb, vb)
    np.testing.assert_array_equal(quat, [0, 0, 1, 0])                  # normalised in place
    np.testing.assert_array_equal(q, np.r_[p_wb, quat, qj])
    np.testing.assert_array_equal(v[:3], 7.0)                          # v[:3] stays the caller's (numpy) product
    np.testing.assert_array_equal(v[3:], np.r_[w_bb, dq])
    np.testing.assert_array_equal(q_joints, qj)
    np.testing.assert_array_equal(qb[7:], qj)
    np.testing.assert_array_equal(qb[:7], 0.0)
    np.testing.assert_array_equal(vb[3:], np.r_[w_bb, dq])
    np.testing.assert_array_equal(vb[:3], 7.0)


def test_com_outputs_and_the_dcm():
    p_wb, v_wb = np.array([0.1, 0.2, 0.4]), np.array([0.3, 0.0, -0.1])
    Rc, Rv = np.array([0.01, -0.02, -0.05]), np.array([0.0, 0.1, 0.0])
    p, v, xi = np.empty(3), np.empty(3), np.empty(3)
    K.com_outputs(p_wb, v_wb, Rc, Rv, 5.0, p, v, xi)
    np.testing.assert_array_equal(p, p_wb + Rc)
    np.testing.assert_array_equal(v, v_wb + Rv)
    np.testing.assert_array_equal(xi, (p_wb + Rc) + (v_wb + Rv) / 5.0)   # xi = c + cdot / omega


def test_tilt_rotation_is_identity_without_a_measurement_or_a_gain():
    out = np.empty((3, 3))
    K.tilt_rotation(np.eye(3), np.zeros(3), 0.5, out)
    np.testing.assert_array_equal(out, np.eye(3))
    K.tilt_rotation(np.eye(3), np.array([1.0, 0.0, 9.8]), 0.0, out)
    np.testing.assert_array_equal(out, np.eye(3))
