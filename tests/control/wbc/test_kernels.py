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


# --- session 6: the packed-argument kernels against the kernels they call, on the same inputs


def _random_dynamics(rng):
    """A closed-form RobotDynamics at a random configuration (its packed buffer holds the model terms)."""
    from bruce.config import load_robot
    from bruce.model.dynamics import RobotDynamics

    dyn = RobotDynamics(load_robot(), points="closed_form")
    q = np.r_[rng.normal(scale=0.1, size=3), 0.0, 0.0, 0.0, 1.0, np.tile([0.0, 0.1, 0.4, -0.9, 0.5], 2)]
    q[3:7] = rng.normal(size=4)
    q[3:7] /= np.linalg.norm(q[3:7])
    dyn.update(q, rng.normal(size=16))
    return dyn


def test_blend_packed_equals_blend_tables():
    from bruce.control.wbc.kernels import N_TABLES, TABLE_OFFSETS, blend_packed, table_views

    rng = np.random.default_rng(3)
    sizes = (33, 33, 33, 4, 4)
    for s in (0.0, 0.37, 1.0):
        frm = rng.normal(size=N_TABLES)
        t = [rng.normal(size=k) for k in sizes]
        cur, work = np.zeros(N_TABLES), np.zeros(N_TABLES)
        blend_packed(s, frm, *t, cur, work)
        ref_c = [np.zeros(k) for k in sizes]
        ref_w = [np.zeros(k) for k in sizes]
        blend_tables(s, *table_views(frm), *t, *ref_c, *ref_w)
        assert np.array_equal(cur, np.concatenate(ref_c)) and np.array_equal(work, np.concatenate(ref_w))
        assert TABLE_OFFSETS[-1] + sizes[-1] == N_TABLES


def test_tasks_and_qp_equals_the_three_kernels():
    from bruce.control.wbc.kernels import (N_TABLES, QP_BUF_SIZE, assemble_tasks, fill_qp, pack_qp, qp_views,
                                           table_views, tasks_and_qp)

    rng = np.random.default_rng(4)
    d = _random_dynamics(rng)
    refs = [rng.normal(size=s) for s in ((3,), (3,), (3,), (3, 3), (3,), (3,), (2, 3), (2, 3), (2, 3), (2,), (2,),
                                         (2,))]
    tables = np.abs(rng.normal(size=N_TABLES))
    p_idx = np.arange(0, 28 * 28, 3, dtype=np.int64)
    a_idx = np.arange(0, 26 * 28, 5, dtype=np.int64)
    J, e, qbuf, Px, Ax = np.zeros((33, 16)), np.zeros(33), rng.normal(size=QP_BUF_SIZE), np.zeros(p_idx.size), \
        np.zeros(a_idx.size)
    P, q, A, l, u = qp_views(qbuf)
    l[:] = -np.abs(l)
    u[:] = np.abs(u)
    ref_qbuf = qbuf.copy()
    ok = tasks_and_qp(d.mass, d.packed, *refs, tables, 0.01, 0.001, J, e, qbuf, p_idx, a_idx, Px, Ax)
    rJ, re, rPx, rAx = np.zeros((33, 16)), np.zeros(33), np.zeros(p_idx.size), np.zeros(a_idx.size)
    w, kp, kd, fzmin, fzmax = table_views(tables)
    assemble_tasks(d.mass, d.v, d.A_G, d.A_G_dot_v, d.p_com, d.v_com, d.R_wb, d.J_c, d.Jdv_c, d.p_a, d.J_a, d.Jdv_a,
                   d.R_f, d.J_w_f, d.Jdw_f, *refs, kp, kd, rJ, re)
    rP, rq, rA, rl, ru = qp_views(ref_qbuf)
    fill_qp(rJ, re, w, 0.01, 0.001, d.H, d.Cv_G, d.J_c, fzmin, fzmax, rP, rq, rA, rl, ru)
    ok_ref = pack_qp(rP, rA, rq, rl, ru, p_idx, a_idx, rPx, rAx)
    assert ok == ok_ref
    for a, b in ((J, rJ), (e, re), (qbuf, ref_qbuf), (Px, rPx), (Ax, rAx)):
        assert np.array_equal(a, b)


def test_check_solution_and_solution_outputs():
    from bruce.control.wbc.kernels import (QP_BUF_SIZE, check_solution, joint_torques, kkt_residuals, qp_views,
                                           solution_outputs)

    rng = np.random.default_rng(5)
    qbuf = rng.normal(size=QP_BUF_SIZE)
    P, q, A, l, u = qp_views(qbuf)
    x, y = rng.normal(size=28), rng.normal(size=26)
    for check in (1e9, 1e-9):                               # accepted, then rejected by the residual test
        r, ref = np.zeros(4), np.zeros(4)
        xk, yk = np.zeros(28), np.zeros(26)
        code = check_solution(qbuf, x, y, r, check, xk, yk)
        assert kkt_residuals(P, A, q, l, u, x, y, ref) and np.array_equal(r, ref)
        if check > 1.0:
            assert code == 2 and np.array_equal(xk, x) and np.array_equal(yk, y)
        else:
            assert code == 1 and not xk.any()
    assert check_solution(qbuf, np.r_[x[:27], np.nan], y, np.zeros(4), 1e9, np.zeros(28), np.zeros(26)) == 0
    d = _random_dynamics(rng)
    qdd, forces, tau, keep = np.zeros(16), np.zeros((4, 3)), np.zeros(10), np.zeros(10)
    assert solution_outputs(x, d.packed, qdd, forces, tau, keep)
    ref = np.zeros(10)
    joint_torques(d.H, d.Cv_G, d.J_c, x[:16].copy(), x[16:].copy(), ref)
    assert np.array_equal(qdd, x[:16]) and np.array_equal(forces, x[16:].reshape(4, 3))
    assert np.array_equal(tau, ref) and np.array_equal(keep, ref)
    keep[:] = 7.0
    assert not solution_outputs(np.r_[x[:16], np.inf, x[17:]], d.packed, qdd, forces, tau, keep)
    assert np.all(keep == 7.0)                                # the last good torque is kept


def test_joint_references_equals_the_controller_loop(robot):
    """The one-kernel joint references equal the controller's Python loop (pd_references, gains, the closed-form
    swing IK) on a swing tick, for each stance pattern."""
    from bruce.control.estimator import EstimatorOutput
    from bruce.control.wbc import WbcReferences, WholeBodyController, load_wbc_params

    rng = np.random.default_rng(6)
    a = WholeBodyController(robot, load_wbc_params())
    b = WholeBodyController(robot, load_wbc_params())
    est = EstimatorOutput()
    est.q_joints[:] = np.tile([0.0, 0.05, 0.45, -0.95, 0.5], 2)
    est.dq_joints[:] = rng.normal(scale=0.1, size=10)
    est.p_wb[:] = [0.0, 0.0, 0.43]
    ref = WbcReferences()
    ref.p_ankle[:] = [[0.01, -0.05, 0.1], [0.0, 0.05, 0.12]]
    ref.v_ankle[:] = rng.normal(scale=0.1, size=(2, 3))
    ref.foot_yaw[:], ref.foot_yaw_rate[:], ref.foot_pitch[:] = [0.05, -0.02], [0.1, 0.0], [0.02, -0.03]
    qdd = rng.normal(size=16)
    for phase in (0, 1, 2, 3):
        for c in (a, b):
            c._phase, c._dt = phase, 0.002
        a._joint_references(est, ref, qdd)
        b._joint_references_cf(est, b._contiguous_refs(ref), qdd)
        for f in ("q_ref", "dq_ref", "kp", "kd"):
            assert np.array_equal(getattr(a.cmd, f), getattr(b.cmd, f)), (phase, f)
        assert np.array_equal(a._theta_ik, b._theta_ik) and np.array_equal(a._dtheta_ik, b._dtheta_ik)
        assert np.array_equal(a._ik_valid, b._ik_valid)
    assert a._theta_ik.any()                                    # the swing IK solved (not only the PD refs)
