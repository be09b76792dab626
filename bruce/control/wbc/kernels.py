"""Numba kernels of the whole-body controller: task rows, QP matrices, torques (no allocation of outputs).

The task-row layout is :data:`bruce.control.wbc.params.ROWS` (33 rows); the QP layout is
:mod:`bruce.control.wbc.qp`. Equations: dissertation 4.27-4.32 (tasks), 4.44-4.50 (QP), 4.29 (torques); the
frames and conventions are documented in :mod:`bruce.control.wbc.controller`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bruce.control.wbc.swing_ik import swing_references
from bruce.model.actuator import actuator_from_joint_torque, joint_from_actuator_torque
from bruce.model.dynamics import output_views

# Packed arrays (session 6, #22): numba unboxes every array argument on each call (~0.2-0.4 us each), so the
# per-tick kernels take a few buffers and cut the views inside. The arithmetic is that of the kernels they call.
N_ROWS = 33
# the five phase tables (weights, kp, kd: 33 rows each; fz_min, fz_max: 4 contact points) in one array
TABLE_SIZES = (N_ROWS, N_ROWS, N_ROWS, 4, 4)
TABLE_OFFSETS = (0, N_ROWS, 2 * N_ROWS, 3 * N_ROWS, 3 * N_ROWS + 4)
N_TABLES = 3 * N_ROWS + 8
# the QP's dense data P (NX x NX), q (NX), A (NC x NX), l (NC), u (NC) in one array (bruce.control.wbc.qp)
QP_NX = 28
QP_NC = 26
_QP_P1 = QP_NX * QP_NX
_QP_Q1 = _QP_P1 + QP_NX
_QP_A1 = _QP_Q1 + QP_NC * QP_NX
_QP_L1 = _QP_A1 + QP_NC
QP_BUF_SIZE = _QP_L1 + QP_NC

NV = 16
NQDD = 16


@njit(cache=True)
def log3(R, out):
    """Rotation vector Log(R) (angle in [0, pi]) into ``out`` (3)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c = 0.5 * (tr - 1.0)
    if c > 1.0:
        c = 1.0
    elif c < -1.0:
        c = -1.0
    th = math.acos(c)
    vx = R[2, 1] - R[1, 2]
    vy = R[0, 2] - R[2, 0]
    vz = R[1, 0] - R[0, 1]
    if th < 1e-6:
        out[0], out[1], out[2] = 0.5 * vx, 0.5 * vy, 0.5 * vz
        return
    if math.pi - th > 1e-4:
        k = th / (2.0 * math.sin(th))
        out[0], out[1], out[2] = k * vx, k * vy, k * vz
        return
    # near pi: axis from the diagonal of (R + I) / 2 = n n^T (sign from the antisymmetric part)
    d0 = math.sqrt(max(0.0, 0.5 * (R[0, 0] + 1.0)))
    d1 = math.sqrt(max(0.0, 0.5 * (R[1, 1] + 1.0)))
    d2 = math.sqrt(max(0.0, 0.5 * (R[2, 2] + 1.0)))
    if d0 >= d1 and d0 >= d2:
        n0 = d0
        n1 = (R[0, 1] + R[1, 0]) / (4.0 * n0)
        n2 = (R[0, 2] + R[2, 0]) / (4.0 * n0)
        if vx < 0.0:
            n0, n1, n2 = -n0, -n1, -n2
    elif d1 >= d2:
        n1 = d1
        n0 = (R[0, 1] + R[1, 0]) / (4.0 * n1)
        n2 = (R[1, 2] + R[2, 1]) / (4.0 * n1)
        if vy < 0.0:
            n0, n1, n2 = -n0, -n1, -n2
    else:
        n2 = d2
        n0 = (R[0, 2] + R[2, 0]) / (4.0 * n2)
        n1 = (R[1, 2] + R[2, 1]) / (4.0 * n2)
        if vz < 0.0:
            n0, n1, n2 = -n0, -n1, -n2
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    out[0], out[1], out[2] = th * n0 / nn, th * n1 / nn, th * n2 / nn


@njit(cache=True)
def _mm3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _mtm3(A, B, out):
    """out = A^T B"""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


@njit(cache=True)
def _mmt3(A, B, out):
    """out = A B^T"""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]


@njit(cache=True)
def _rows_times_v(J, r0, v, out):
    """out (3) = J[r0:r0+3] @ v"""
    for i in range(3):
        s = 0.0
        for k in range(NV):
            s += J[r0 + i, k] * v[k]
        out[i] = s


@njit(cache=True)
def assemble_tasks(mass, v, A_G, A_G_dot_v, p_com, v_com, R_wb, J_c, Jdv_c, p_a, J_a, Jdv_a, R_f, J_w_f, Jdw_f,
                   r_p_com, r_v_com, r_a_com, r_R_torso, r_w_torso, r_dw_torso, r_p_ankle, r_v_ankle, r_a_ankle,
                   r_foot_yaw, r_foot_yaw_rate, r_foot_pitch, kp, kd, J, e):
    """Fill the stacked task Jacobian ``J`` (33x16) and ``e`` (33) = desired task acceleration minus drift."""
    tmp = np.empty(3)
    tmp2 = np.empty(3)
    M = np.empty((3, 3))
    # angular momentum damping (4.30): k_dot_des = -Kd k
    for i in range(3):
        h = 0.0
        for k in range(NV):
            J[i, k] = A_G[3 + i, k]
            h += A_G[3 + i, k] * v[k]
        e[i] = -kd[i] * h - A_G_dot_v[3 + i]
    # linear momentum: m (a_ref + Kp (c_ref - c) + Kd (v_ref - cdot))
    for i in range(3):
        r = 3 + i
        for k in range(NV):
            J[r, k] = A_G[i, k]
        e[r] = mass * (r_a_com[i] + kp[r] * (r_p_com[i] - p_com[i]) + kd[r] * (r_v_com[i] - v_com[i])) \
            - A_G_dot_v[i]
    # torso orientation, world axes: w_world = R_wb w_bb -> J = [0 R 0], no drift
    _mmt3(r_R_torso, R_wb, M)
    log3(M, tmp)
    for i in range(3):
        r = 6 + i
        for k in range(NV):
            J[r, k] = 0.0
        ww = 0.0
        for k in range(3):
            J[r, 3 + k] = R_wb[i, k]
            ww += R_wb[i, k] * v[3 + k]
        e[r] = r_dw_torso[i] + kp[r] * tmp[i] + kd[r] * (r_w_torso[i] - ww)
    # contacts: zero acceleration (4.32)
    for j in range(4):
        for i in range(3):
            r = 9 + 3 * j + i
            for k in range(NV):
                J[r, k] = J_c[j, i, k]
            e[r] = -Jdv_c[j, i]
    Rd = np.empty((3, 3))
    Rz = np.zeros((3, 3))
    Ry = np.zeros((3, 3))
    for leg in range(2):
        # swing ankle position (4.27), world
        for i in range(3):
            r = 21 + 3 * leg + i
            s = 0.0
            for k in range(NV):
                J[r, k] = J_a[leg, i, k]
                s += J_a[leg, i, k] * v[k]
            e[r] = r_a_ankle[leg, i] + kp[r] * (r_p_ankle[leg, i] - p_a[leg, i]) \
                + kd[r] * (r_v_ankle[leg, i] - s) - Jdv_a[leg, i]
        # swing foot orientation, foot frame: J = R_f^T J_w, target Kp Log(R_f^T R_des) + Kd (w_des - w)
        r0 = 27 + 3 * leg
        Rf = R_f[leg]
        for i in range(3):
            for k in range(NV):
                J[r0 + i, k] = Rf[0, i] * J_w_f[leg, 0, k] + Rf[1, i] * J_w_f[leg, 1, k] + Rf[2, i] * J_w_f[leg, 2, k]
        cy, sy = math.cos(r_foot_yaw[leg]), math.sin(r_foot_yaw[leg])
        cp, sp = math.cos(r_foot_pitch[leg]), math.sin(r_foot_pitch[leg])
        Rz[0, 0], Rz[0, 1], Rz[1, 0], Rz[1, 1], Rz[2, 2] = cy, -sy, sy, cy, 1.0
        Ry[0, 0], Ry[0, 2], Ry[1, 1], Ry[2, 0], Ry[2, 2] = cp, sp, 1.0, -sp, cp
        _mm3(Rz, Ry, Rd)
        _mtm3(Rf, Rd, M)
        log3(M, tmp)
        _rows_times_v(J, r0, v, tmp2)                      # foot angular velocity, foot frame
        wz = r_foot_yaw_rate[leg]
        for i in range(3):
            w_des = Rf[2, i] * wz                          # R_f^T [0, 0, wz]
            drift = Rf[0, i] * Jdw_f[leg, 0] + Rf[1, i] * Jdw_f[leg, 1] + Rf[2, i] * Jdw_f[leg, 2]
            e[r0 + i] = kp[r0 + i] * tmp[i] + kd[r0 + i] * (w_des - tmp2[i]) - drift


@njit(cache=True)
def fill_qp(J, e, w, w_qdd, w_f, H, Cv_G, J_c, fzmin, fzmax, P, q, A, l, u):
    """QP data (4.44-4.50): ``P`` (28x28, full symmetric), ``q``, the dynamics rows of ``A`` with ``l = u``, and the
    normal-force bounds."""
    nr = J.shape[0]
    for a in range(NQDD):
        for b in range(a, NQDD):
            s = 0.0
            for r in range(nr):
                s += J[r, a] * w[r] * J[r, b]
            s *= 2.0
            if a == b:
                s += 2.0 * w_qdd
            P[a, b] = s
            P[b, a] = s
        s = 0.0
        for r in range(nr):
            s += J[r, a] * w[r] * e[r]
        q[a] = -2.0 * s
    for k in range(NQDD, P.shape[0]):
        P[k, k] = 2.0 * w_f
        q[k] = 0.0
    for i in range(6):
        for k in range(NQDD):
            A[i, k] = H[i, k]
        for j in range(4):
            for c in range(3):
                A[i, NQDD + 3 * j + c] = -J_c[j, c, i]
        l[i] = -Cv_G[i]
        u[i] = -Cv_G[i]
    for j in range(4):
        l[6 + 5 * j + 4] = fzmin[j]
        u[6 + 5 * j + 4] = fzmax[j]


@njit(cache=True)
def joint_torques(H, Cv_G, J_c, qdd, f, out):
    """tau = S_a (H qdd + C v + G - sum_j J_cj^T f_j) (4.29) into ``out`` (10)."""
    for i in range(10):
        r = 6 + i
        s = Cv_G[r]
        for k in range(NQDD):
            s += H[r, k] * qdd[k]
        for j in range(4):
            for c in range(3):
                s -= J_c[j, c, r] * f[3 * j + c]
        out[i] = s


@njit(cache=True)
def pack_qp(P, A, q, l, u, p_idx, a_idx, Px, Ax):
    """Validate the dense QP data (all finite, ``l <= u``, no NaN bounds) and gather the CSC values of the fixed
    patterns into ``Px`` (upper triangle of P) and ``Ax``. Returns False (nothing to push) on invalid data."""
    n = P.shape[1]
    for k in range(p_idx.size):
        x = P[p_idx[k] // n, p_idx[k] % n]
        if not math.isfinite(x):
            return False
        Px[k] = x
    m = A.shape[1]
    for k in range(a_idx.size):
        x = A[a_idx[k] // m, a_idx[k] % m]
        if not math.isfinite(x):
            return False
        Ax[k] = x
    for i in range(q.size):
        if not math.isfinite(q[i]):
            return False
    for i in range(l.size):
        if math.isnan(l[i]) or math.isnan(u[i]) or l[i] > u[i]:
            return False
    return True


@njit(cache=True)
def kkt_residuals(P, A, q, l, u, x, y, out):
    """Residuals of the solution against OUR matrices: ``out = [primal, dual, primal_scale, dual_scale]`` with
    primal ``max(dist(Ax, [l, u]))``, dual ``max|P x + q + A^T y|``, scales ``1 + max|Ax|`` and
    ``1 + max(max|P x|, max|q|)``. False if x or y is not finite."""
    for i in range(x.size):
        if not math.isfinite(x[i]):
            return False
    for i in range(y.size):
        if not math.isfinite(y[i]):
            return False
    nx, nc = x.size, y.size
    rp, sp = 0.0, 0.0
    for i in range(nc):
        s = 0.0
        for k in range(nx):
            s += A[i, k] * x[k]
        sp = max(sp, abs(s))
        rp = max(rp, l[i] - s, s - u[i])
    rd, sd, sq = 0.0, 0.0, 0.0
    for k in range(nx):
        s = 0.0
        for j in range(nx):
            s += P[k, j] * x[j]
        sd = max(sd, abs(s))
        sq = max(sq, abs(q[k]))
        g = s + q[k]
        for i in range(nc):
            g += A[i, k] * y[i]
        rd = max(rd, abs(g))
    out[0] = rp
    out[1] = rd
    out[2] = 1.0 + sp
    out[3] = 1.0 + max(sd, sq)
    return True


@njit(cache=True)
def all_finite(a, b):
    """True if every entry of the 1-D arrays ``a`` and ``b`` is finite (one call instead of four numpy ones)."""
    for i in range(a.size):
        if not math.isfinite(a[i]):
            return False
    for i in range(b.size):
        if not math.isfinite(b[i]):
            return False
    return True


@njit(cache=True)
def _blend1(s, a, b, cur, work):
    t = 1.0 - s
    for i in range(cur.size):
        x = a[i] * t + s * b[i]        # as np.multiply(a, 1 - s, out=cur); cur += s * b: same two roundings
        cur[i] = x
        work[i] = x


@njit(cache=True)
def blend_tables(s, f0, f1, f2, f3, f4, t0, t1, t2, t3, t4, c0, c1, c2, c3, c4, w0, w1, w2, w3, w4):
    """Phase blending (4.4.6) of the five tables (weights, kp, kd, fz_min, fz_max): ``c_k = (1 - s) f_k + s t_k``
    (blended state) and ``w_k = c_k`` (working copy the contact gate may scale)."""
    _blend1(s, f0, t0, c0, w0)
    _blend1(s, f1, t1, c1, w1)
    _blend1(s, f2, t2, c2, w2)
    _blend1(s, f3, t3, c3, w3)
    _blend1(s, f4, t4, c4, w4)


@njit(cache=True)
def pd_references(q, dq, qdd, dt, q_ref, dq_ref):
    """One-tick prediction of the joint references: ``dq_ref = dq + qdd_j dt``, ``q_ref = q + dq_ref dt`` (10)."""
    for i in range(q.size):
        d = dq[i] + qdd[6 + i] * dt
        dq_ref[i] = d
        q_ref[i] = q[i] + d * dt


@njit(cache=True)
def clamp_actuator_torques(tau, lim, kappa):
    """Clamp joint torques ``tau`` (10) so the actuator torques ``kappa = V^T tau`` stay within ``+-lim`` (then map
    back into ``tau``); returns the number of clamped actuators (``tau`` untouched if none)."""
    actuator_from_joint_torque(tau, kappa)
    sat = 0
    for i in range(kappa.size):
        if abs(kappa[i]) > lim:
            sat += 1
    if sat:
        for i in range(kappa.size):
            kappa[i] = min(max(kappa[i], -lim), lim)
        joint_from_actuator_torque(kappa, tau)
    return sat


@njit(cache=True)
def any_true(a):
    """``a.any()`` for a 1-D bool array (the foot switches) without the ufunc-reduce overhead."""
    for i in range(a.size):
        if a[i]:
            return True
    return False


@njit(cache=True)
def table_views(buf):
    """``(w, kp, kd, fz_min, fz_max)``: views of the packed tables (layout :data:`TABLE_OFFSETS`)."""
    return (buf[0:N_ROWS], buf[N_ROWS:2 * N_ROWS], buf[2 * N_ROWS:3 * N_ROWS], buf[3 * N_ROWS:3 * N_ROWS + 4],
            buf[3 * N_ROWS + 4:3 * N_ROWS + 8])


@njit(cache=True)
def qp_views(buf):
    """``(P, q, A, l, u)``: views of the packed QP data (layout ``QP_*``)."""
    return (buf[0:_QP_P1].reshape((QP_NX, QP_NX)), buf[_QP_P1:_QP_Q1],
            buf[_QP_Q1:_QP_A1].reshape((QP_NC, QP_NX)), buf[_QP_A1:_QP_L1], buf[_QP_L1:QP_BUF_SIZE])


@njit(cache=True)
def blend_packed(s, frm, t0, t1, t2, t3, t4, cur, work):
    """:func:`blend_tables` on the packed tables: ``frm``, ``cur``, ``work`` are (:data:`N_TABLES`) arrays, the
    targets the table's five arrays. Same expression per element as :func:`_blend1`."""
    t = 1.0 - s
    tabs = (t0, t1, t2, t3, t4)
    for k in range(5):
        b = tabs[k]
        o = TABLE_OFFSETS[k]
        for i in range(TABLE_SIZES[k]):
            x = frm[o + i] * t + s * b[i]
            cur[o + i] = x
            work[o + i] = x


@njit(cache=True)
def tasks_and_qp(mass, dbuf, r_p_com, r_v_com, r_a_com, r_R_torso, r_w_torso, r_dw_torso, r_p_ankle, r_v_ankle,
                 r_a_ankle, r_foot_yaw, r_foot_yaw_rate, r_foot_pitch, tables, w_qdd, w_f, J, e, qbuf, p_idx, a_idx,
                 Px, Ax):
    """:func:`assemble_tasks`, :func:`fill_qp` and :func:`pack_qp` in one call, on the packed model terms ``dbuf``
    (:class:`bruce.model.dynamics.RobotDynamics`), the packed working tables and the packed QP data. Returns
    :func:`pack_qp`'s validity."""
    d = output_views(dbuf)    # (q, v, H, Cv_G, A_G, A_G_dot_v, p_com, v_com, p_wb, R_wb, p_c, J_c, Jdv_c, p_a, J_a,
    #                           Jdv_a, p_m, R_f, J_w_f, Jdw_f)
    v, H, Cv_G, A_G, A_G_dot_v, p_com, v_com, R_wb, J_c, Jdv_c = d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[9], d[11], d[12]
    p_a, J_a, Jdv_a, R_f, J_w_f, Jdw_f = d[13], d[14], d[15], d[17], d[18], d[19]
    w, kp, kd, fzmin, fzmax = table_views(tables)
    P, q, A, l, u = qp_views(qbuf)
    assemble_tasks(mass, v, A_G, A_G_dot_v, p_com, v_com, R_wb, J_c, Jdv_c, p_a, J_a, Jdv_a, R_f, J_w_f, Jdw_f,
                   r_p_com, r_v_com, r_a_com, r_R_torso, r_w_torso, r_dw_torso, r_p_ankle, r_v_ankle, r_a_ankle,
                   r_foot_yaw, r_foot_yaw_rate, r_foot_pitch, kp, kd, J, e)
    fill_qp(J, e, w, w_qdd, w_f, H, Cv_G, J_c, fzmin, fzmax, P, q, A, l, u)
    return pack_qp(P, A, q, l, u, p_idx, a_idx, Px, Ax)


@njit(cache=True)
def pack_qp_packed(qbuf, p_idx, a_idx, Px, Ax):
    """:func:`pack_qp` on the packed QP data."""
    P, q, A, l, u = qp_views(qbuf)
    return pack_qp(P, A, q, l, u, p_idx, a_idx, Px, Ax)


@njit(cache=True)
def check_solution(qbuf, x, y, res, check, x_keep, y_keep):
    """:func:`kkt_residuals` of the solver's ``x``/``y`` against the packed QP data, then the residual test:
    returns 0 (non-finite solution), 1 (``res[0] > check res[2]`` or ``res[1] > check res[3]``) or 2 (accepted:
    ``x``/``y`` copied into ``x_keep``/``y_keep``)."""
    P, q, A, l, u = qp_views(qbuf)
    if not kkt_residuals(P, A, q, l, u, x, y, res):
        return 0
    if res[0] > check * res[2] or res[1] > check * res[3]:
        return 1
    for i in range(x.size):
        x_keep[i] = x[i]
    for i in range(y.size):
        y_keep[i] = y[i]
    return 2


@njit(cache=True)
def solution_outputs(x, dbuf, qdd, forces, tau, last_good):
    """From the QP solution ``x`` (28): ``qdd`` (16), ``forces`` (4x3) and the joint torques (:func:`joint_torques`)
    into ``tau``; if every torque is finite it is also kept in ``last_good``. Returns that finiteness."""
    d = output_views(dbuf)
    H, Cv_G, J_c = d[2], d[3], d[11]
    for i in range(NQDD):
        qdd[i] = x[i]
    for j in range(4):
        for c in range(3):
            forces[j, c] = x[NQDD + 3 * j + c]
    joint_torques(H, Cv_G, J_c, qdd, x[NQDD:], tau)
    for i in range(tau.size):
        if not math.isfinite(tau[i]):
            return False
    for i in range(tau.size):
        last_good[i] = tau[i]
    return True


@njit(cache=True)
def joint_references(q, dq, qdd, dt, stance, gains, swing_ik, R_wb, p_wb, v_wb, w_bb, p_ankle, v_ankle, foot_yaw,
                     foot_yaw_rate, foot_pitch, kin, lim, lo, hi, damping, theta_ik, dtheta_ik, ik_valid, q_ref,
                     dq_ref, kp, kd):
    """The joint references of a tick with the closed-form swing IK (:class:`ClosedFormSwingIK`), as the
    controller's Python loop computes them: :func:`pd_references`, then per leg the stance gains (``gains`` rows
    0, 1: stance kp, kd; ``ik_valid`` cleared) or the swing gains (rows 2, 3) and, if ``swing_ik``, the leg's
    :func:`swing_references`, whose solution replaces the leg's references when it succeeds."""
    pd_references(q, dq, qdd, dt, q_ref, dq_ref)
    for i in range(2):
        o = 5 * i
        if stance[i]:
            for j in range(5):
                kp[o + j] = gains[0, j]
                kd[o + j] = gains[1, j]
            ik_valid[i] = False
            continue
        for j in range(5):
            kp[o + j] = gains[2, j]
            kd[o + j] = gains[3, j]
        if not swing_ik:
            continue
        if swing_references(i, R_wb, p_wb, v_wb, w_bb, p_ankle[i], v_ankle[i], foot_yaw[i], foot_yaw_rate[i],
                            foot_pitch[i], kin, lim, lo, hi, damping, theta_ik[i], dtheta_ik[i]):
            for j in range(5):
                q_ref[o + j] = theta_ik[i, j]
                dq_ref[o + j] = dtheta_ik[i, j]


@njit(cache=True)
def clamp_into(tau, lim, kappa, out):
    """:func:`clamp_actuator_torques`, then ``out = tau`` (the command's feed-forward torque); returns the number of
    clamped actuators."""
    sat = clamp_actuator_torques(tau, lim, kappa)
    for i in range(tau.size):
        out[i] = tau[i]
    return sat
