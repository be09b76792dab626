"""The WBC's small numba kernels give exactly the numbers of the numpy expressions they replaced (issue 22)."""

from __future__ import annotations

import numpy as np

from bruce.control.wbc.kernels import all_finite, any_true, blend_tables, clamp_actuator_torques, pd_references
from bruce.model.actuator import actuator_from_joint_torque, joint_from_actuator_torque


def test_blend_tables_equals_numpy_blend():
    rng = np.random.default_rng(0)
    for s in (0.0, 0.37, 1.0):
        f = [rng.normal(size=k) for k in (33, 33, 33, 4, 4)]
        t = [rng.normal(size=k) for k in (33, 33, 33, 4, 4)]
        cur = [np.zeros(k) for k in (33, 33, 33, 4, 4)]
        work = [np.zeros(k) for k in (33, 33, 33, 4, 4)]
        blend_tables(s, *f, *t, *cur, *work)
        for a, b, c, w in zip(f, t, cur, work):
            ref = np.empty_like(a)
            np.multiply(a, 1.0 - s, out=ref)
            ref += s * b
            assert np.array_equal(c, ref) and np.array_equal(w, ref)


def test_clamp_actuator_torques_equals_numpy_clamp():
    rng = np.random.default_rng(1)
    lim = 2.0
    for _ in range(200):
        tau = rng.normal(scale=2.0, size=10)
        ref = tau.copy()
        kappa = np.zeros(10)
        actuator_from_joint_torque(ref, kappa)
        n_ref = int(np.count_nonzero(np.abs(kappa) > lim))
        if n_ref:
            np.clip(kappa, -lim, lim, out=kappa)
            joint_from_actuator_torque(kappa, ref)
        n = clamp_actuator_torques(tau, lim, np.zeros(10))
        assert n == n_ref
        assert np.array_equal(tau, ref)


def test_pd_references_and_checks():
    rng = np.random.default_rng(2)
    q, dq, qdd = rng.normal(size=10), rng.normal(size=10), rng.normal(size=16)
    dt = 0.002
    q_ref, dq_ref = np.zeros(10), np.zeros(10)
    pd_references(q, dq, qdd, dt, q_ref, dq_ref)
    d = dq + qdd[6:] * dt
    assert np.array_equal(dq_ref, d) and np.array_equal(q_ref, q + d * dt)
    assert all_finite(q, dq) and not all_finite(q, np.r_[dq[:9], np.nan]) and not all_finite(np.r_[np.inf], dq)
    assert any_true(np.array([False, False, True, False])) and not any_true(np.zeros(4, dtype=bool))
