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


def test_cf_tick_on_the_packed_buffers_equals_cf_step():
    """Session 6: cf_tick (the packed-buffer call) gives cf_step's outputs and the unnormalised quaternion, bit for
    bit, over a few ticks with contact changes."""
    rng = np.random.default_rng(7)
    prm = np.zeros(K.N_PARAMS)
    prm[[K.P_ALPHA_GYRO, K.P_ALPHA_ACCEL, K.P_ALPHA_DQ, K.P_ALPHA_TILT]] = 0.5, 0.3, 0.4, 0.02
    prm[[K.P_TILT_GATE, K.P_ALPHA_P, K.P_ALPHA_V, K.P_G, K.P_DT_MAX, K.P_DEBOUNCE]] = 0.2, 0.1, 0.2, 9.81, 0.01, 2
    kin = np.array([0.03, 0.075, 0.04, 0.0, 0.2, 0.2, 0.024, 0.05, 0.035])
    ws, bws = np.zeros(K.N_WS), np.zeros(K.N_BWS, dtype=np.bool_)
    v = K.ws_views(ws, bws)
    v["R_wb"][:] = np.eye(3)
    v["allow"][:] = True
    sep = {name: a.copy() for name, a in v.items()}            # the same state as separate arrays
    s1, s2 = np.zeros(4, dtype=np.int64), np.zeros(4, dtype=np.int64)
    names = ("misc", "f")
    for k in range(6):
        acc, gyr = np.array([0.1, -0.2, 9.8]) + rng.normal(scale=0.1, size=3), rng.normal(scale=0.2, size=3)
        qj = np.tile([0.0, 0.05, 0.45, -0.95, 0.5], 2) + rng.normal(scale=0.02, size=10)
        dqj, raw = rng.normal(size=10), rng.random(4) > 0.3
        for d in (v, sep):
            d["acc"][:], d["gyr"][:], d["qj"][:], d["dqj"][:], d["raw"][:] = acc, gyr, qj, dqj, raw
        ok = K.cf_tick(0.002 * k, ws, bws, s1, prm, kin)
        ok_ref = K.cf_step(0.002 * k, sep["acc"], sep["gyr"], sep["qj"], sep["dqj"], sep["raw"], sep["allow"], prm,
                           kin, *(sep[n] for n in names), s2,
                           *(sep[n] for n in ("lp", "lR", "lJv", "lJw", "bvel", "R_wb", "p_wb", "v_wb", "a_wb", "w_bb",
                                              "dq_joints", "contacts", "stance", "anchors", "p_wc", "v_wc", "p_wa",
                                              "v_wa", "p_wm", "v_wm", "R_wf")))
        K.quat_unnormalised(sep["R_wb"], sep["quat_wb"])
        assert ok == ok_ref and np.array_equal(s1, s2)
        for name in sep:
            assert np.array_equal(v[name], sep[name]), (k, name)
    K.pack_model_state_ws(ws, 1.5)
    K.pack_model_state(sep["p_wb"], sep["w_bb"], sep["qj"], sep["dq_joints"], sep["quat_wb"], 1.5, sep["q"], sep["v"],
                       sep["q_joints"], sep["qb"], sep["vb"])
    v["vb3"][:] = sep["vb3"][:] = [0.1, 0.2, 0.3]
    K.com_outputs_ws(ws, 5.0)
    sep["v"][:3] = sep["vb3"]
    K.com_outputs(sep["p_wb"], sep["v_wb"], sep["Rc"], sep["Rv"], 5.0, sep["p_com"], sep["v_com"], sep["dcm"])
    for name in sep:
        assert np.array_equal(v[name], sep[name]), name
