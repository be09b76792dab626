"""Numba kernel of the complementary-filter estimator (:mod:`bruce.control.estimator`), one call per tick.

The kernel allocates nothing: the estimator's persistent state lives in the caller's arrays (most of them the output
record's own arrays), and the leg kinematics come from the closed-form kernels of :mod:`bruce.model.kinematics`.
The equations and conventions are documented in :mod:`bruce.control.estimator`; ``P_*`` below index the
parameter vector, ``M_*`` the scalar state vector.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bruce import GRAVITY
from bruce.model.kinematics import leg_fk_jac

# parameter vector
P_ALPHA_GYRO, P_ALPHA_ACCEL, P_ALPHA_DQ, P_ALPHA_TILT, P_TILT_GATE, P_ALPHA_P, P_ALPHA_V, P_G, P_DT_MAX, \
    P_DEBOUNCE = range(10)
P_GYRO_BIAS = 10     # 3 values
P_ACCEL_BIAS = 13    # 3 values
N_PARAMS = 16
# scalar state vector
M_STARTED, M_T_PREV, M_TICKS, M_DT_CLAMPED, M_BAD_INPUT, M_DT = range(6)
N_MISC = 6
# leg-kinematics point rows (bruce.model.kinematics.POINT_INDEX)
_TOE, _MID, _HEEL, _ANKLE = 0, 1, 2, 3

# The estimator's float arrays (input copies, state, scratch, outputs) are views of one buffer and its bool arrays of
# another, so the per-tick kernels take a handful of arguments: numba unboxes every array argument on each call
# (~0.2-0.4 us each), which was most of the 33-argument cf_step call. Order: cf_step's arguments, then the model
# state and CoM arrays of the output kernels.
WS_LAYOUT = (("acc", (3,)), ("gyr", (3,)), ("qj", (10,)), ("dqj", (10,)), ("misc", (N_MISC,)), ("f", (3,)),
             ("lp", (2, 4, 3)), ("lR", (2, 3, 3)), ("lJv", (2, 4, 3, 5)), ("lJw", (2, 3, 5)), ("bvel", (2, 4, 3)),
             ("R_wb", (3, 3)), ("p_wb", (3,)), ("v_wb", (3,)), ("a_wb", (3,)), ("w_bb", (3,)), ("dq_joints", (10,)),
             ("anchors", (2, 3)), ("p_wc", (4, 3)), ("v_wc", (4, 3)), ("p_wa", (2, 3)), ("v_wa", (2, 3)),
             ("p_wm", (2, 3)), ("v_wm", (2, 3)), ("R_wf", (2, 3, 3)), ("quat_wb", (4,)), ("q", (17,)), ("v", (16,)),
             ("q_joints", (10,)), ("qb", (17,)), ("vb", (16,)), ("vb3", (3,)), ("Rc", (3,)), ("Rv", (3,)),
             ("p_com", (3,)), ("v_com", (3,)), ("dcm", (3,)))
BWS_LAYOUT = (("raw", (4,)), ("allow", (2,)), ("contacts", (4,)), ("stance", (2,)))


def _starts(layout) -> tuple[int, ...]:
    """Start offsets of the packed arrays, and the total size last."""
    out, n = [], 0
    for _, shape in layout:
        out.append(n)
        n += int(np.prod(shape))
    return tuple(out + [n])


_W = _starts(WS_LAYOUT)            # a tuple global: numba freezes it (constant offsets in the kernels)
_B = _starts(BWS_LAYOUT)
N_WS = _W[-1]
N_BWS = _B[-1]


@njit(cache=True)
def exp3(w, out):
    """Rotation matrix Exp(w) (Rodrigues) into ``out`` (3x3)."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th < 1e-12:
        a, b = 1.0, 0.5
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
    x, y, z = w[0], w[1], w[2]
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[0, 1] = -a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[1, 0] = a * z + b * x * y
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[1, 2] = -a * x + b * y * z
    out[2, 0] = -a * y + b * x * z
    out[2, 1] = a * x + b * y * z
    out[2, 2] = 1.0 - b * (x * x + y * y)


@njit(cache=True)
def _matmul3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _matvec3(A, x, out):
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@njit(cache=True)
def tilt_rotation(R, f, alpha, out):
    """World-frame rotation turning ``R f`` a fraction ``alpha`` of the way toward +z (eqs. 4.9-4.15)."""
    g = np.empty(3)
    _matvec3(R, f, g)
    ng = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    w = np.zeros(3)
    if ng > 1e-6 and alpha > 0.0:
        s = math.sqrt(g[0] * g[0] + g[1] * g[1])
        if s < 1e-12 * ng:
            if g[2] < 0.0:
                w[0] = alpha * math.pi
        else:
            dphi = math.atan2(s, g[2])
            w[0] = g[1] / s * alpha * dphi
            w[1] = -g[0] / s * alpha * dphi
    exp3(w, out)


@njit(cache=True)
def _orthonormalise(R):
    """Gram-Schmidt on the columns (keeps R a rotation against round-off)."""
    n = math.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2 + R[2, 0] ** 2)
    for i in range(3):
        R[i, 0] /= n
    d = R[0, 0] * R[0, 1] + R[1, 0] * R[1, 1] + R[2, 0] * R[2, 1]
    for i in range(3):
        R[i, 1] -= d * R[i, 0]
    n = math.sqrt(R[0, 1] ** 2 + R[1, 1] ** 2 + R[2, 1] ** 2)
    for i in range(3):
        R[i, 1] /= n
    R[0, 2] = R[1, 0] * R[2, 1] - R[2, 0] * R[1, 1]
    R[1, 2] = R[2, 0] * R[0, 1] - R[0, 0] * R[2, 1]
    R[2, 2] = R[0, 0] * R[1, 1] - R[1, 0] * R[0, 1]


@njit(cache=True)
def cf_step(t, acc, gyr, qj, dqj, raw_con, phase_allow, prm, kin,
            misc, f_filt, streak, lp, lR, lJv, lJw, bvel,
            R, p, v, a_w, w, dq, con, stance, anchors, p_wc, v_wc, p_wa, v_wa, p_wm, v_wm, R_wf):
    """One estimator tick. Inputs: ``t`` [s], ``acc``/``gyr`` (3), ``qj``/``dqj`` (10), ``raw_con`` (4 bool),
    ``phase_allow`` (2 bool: legs the planner phase allows as stance). Scratch: ``lp`` (2,4,3), ``lR`` (2,3,3),
    ``lJv`` (2,4,3,5), ``lJw`` (2,3,5), ``bvel`` (2,4,3). State/outputs: the rest. Returns False (state held) on
    non-finite input."""
    for i in range(3):
        if not (math.isfinite(acc[i]) and math.isfinite(gyr[i])):
            misc[M_BAD_INPUT] += 1
            return False
    for i in range(10):
        if not (math.isfinite(qj[i]) and math.isfinite(dqj[i])):
            misc[M_BAD_INPUT] += 1
            return False
    if not math.isfinite(t):
        misc[M_BAD_INPUT] += 1
        return False
    g = prm[P_G]
    first = misc[M_STARTED] == 0.0
    # --- contact debouncing
    n_deb = prm[P_DEBOUNCE]
    for j in range(4):
        if first:
            con[j] = raw_con[j]
            streak[j] = 0
        elif raw_con[j] != con[j]:
            streak[j] += 1
            if streak[j] >= n_deb:
                con[j] = raw_con[j]
                streak[j] = 0
        else:
            streak[j] = 0
    st = np.empty(2, dtype=np.bool_)
    st[0] = (con[0] or con[1]) and phase_allow[0]
    st[1] = (con[2] or con[3]) and phase_allow[1]
    # --- filters (4.1-4.5); keep the previous values for the predictions
    w_prev = np.empty(3)
    f_prev = np.empty(3)
    R_prev = np.empty((3, 3))
    for i in range(3):
        w_prev[i] = w[i]
        f_prev[i] = f_filt[i]
        for k in range(3):
            R_prev[i, k] = R[i, k]
    if first:
        for i in range(3):
            w[i] = gyr[i] - prm[P_GYRO_BIAS + i]
            f_filt[i] = acc[i] - prm[P_ACCEL_BIAS + i]
            w_prev[i] = w[i]
            f_prev[i] = f_filt[i]
        for i in range(10):
            dq[i] = dqj[i]
        dt = 0.0
    else:
        dt = t - misc[M_T_PREV]
        if dt > prm[P_DT_MAX]:
            misc[M_DT_CLAMPED] += 1
            dt = prm[P_DT_MAX]
        if dt < 0.0:
            dt = 0.0
        aw, af = prm[P_ALPHA_GYRO], prm[P_ALPHA_ACCEL]
        for i in range(3):
            w[i] += aw * ((gyr[i] - prm[P_GYRO_BIAS + i]) - w[i])
            f_filt[i] += af * ((acc[i] - prm[P_ACCEL_BIAS + i]) - f_filt[i])
        ad = prm[P_ALPHA_DQ]
        for i in range(10):
            dq[i] += ad * (dqj[i] - dq[i])
    misc[M_T_PREV] = t
    misc[M_DT] = dt
    nf = math.sqrt(f_filt[0] ** 2 + f_filt[1] ** 2 + f_filt[2] ** 2)
    gravity_like = abs(nf - g) <= prm[P_TILT_GATE] * g
    # --- orientation (4.6-4.15)
    tmp = np.empty((3, 3))
    dR = np.empty((3, 3))
    if first:
        eye = np.eye(3)
        if gravity_like:
            tilt_rotation(eye, f_filt, 1.0, dR)
            for i in range(3):
                for k in range(3):
                    R[i, k] = dR[i, k]
        else:
            for i in range(3):
                for k in range(3):
                    R[i, k] = eye[i, k]
    elif dt > 0.0:
        wdt = np.empty(3)
        for i in range(3):
            wdt[i] = w_prev[i] * dt
        exp3(wdt, dR)
        _matmul3(R_prev, dR, tmp)
        if gravity_like:
            tilt_rotation(tmp, f_filt, prm[P_ALPHA_TILT], dR)
            _matmul3(dR, tmp, R)
        else:
            for i in range(3):
                for k in range(3):
                    R[i, k] = tmp[i, k]
        _orthonormalise(R)
    # --- leg kinematics in the base frame: points, velocities w x p + J dtheta
    for leg in range(2):
        leg_fk_jac(qj[5 * leg:5 * leg + 5], kin, leg, lp[leg], lR[leg], lJv[leg], lJw[leg])
        for k in range(4):
            for i in range(3):
                s = 0.0
                for j in range(5):
                    s += lJv[leg, k, i, j] * dq[5 * leg + j]
                bvel[leg, k, i] = s
            px, py, pz = lp[leg, k, 0], lp[leg, k, 1], lp[leg, k, 2]
            bvel[leg, k, 0] += w[1] * pz - w[2] * py
            bvel[leg, k, 1] += w[2] * px - w[0] * pz
            bvel[leg, k, 2] += w[0] * py - w[1] * px
    # --- position/velocity (4.16-4.22)
    Rp = np.empty(3)
    if first:
        # world origin under the base; height from the stance mid points (z = 0) or the lowest sole point
        zsum, n = 0.0, 0
        zmin = 1e300
        for leg in range(2):
            _matvec3(R, lp[leg, _MID], Rp)
            if st[leg]:
                zsum += Rp[2]
                n += 1
            for k in (_TOE, _HEEL):
                _matvec3(R, lp[leg, k], Rp)
                zmin = min(zmin, Rp[2])
        p[0] = 0.0
        p[1] = 0.0
        p[2] = -(zsum / n if n > 0 else zmin)
        for i in range(3):
            v[i] = 0.0
        for leg in range(2):
            _matvec3(R, lp[leg, _MID], Rp)
            for i in range(3):
                anchors[leg, i] = p[i] + Rp[i]
            stance[leg] = st[leg]
        misc[M_STARTED] = 1.0
    a_prev = np.empty(3)
    _matvec3(R_prev, f_prev, a_prev)
    a_prev[2] -= g
    p_pred = np.empty(3)
    v_pred = np.empty(3)
    for i in range(3):
        p_pred[i] = p[i] + v[i] * dt + 0.5 * a_prev[i] * dt * dt
        v_pred[i] = v[i] + a_prev[i] * dt
    _matvec3(R, f_filt, a_w)
    a_w[2] -= g
    p_bar = np.zeros(3)
    v_bar = np.zeros(3)
    Rv = np.empty(3)
    n = 0
    for leg in range(2):
        if st[leg]:
            _matvec3(R, lp[leg, _MID], Rp)
            if not stance[leg]:
                for i in range(3):
                    anchors[leg, i] = p_pred[i] + Rp[i]      # touchdown: re-anchor from the estimate
            _matvec3(R, bvel[leg, _MID], Rv)
            for i in range(3):
                p_bar[i] += anchors[leg, i] - Rp[i]
                v_bar[i] -= Rv[i]
            n += 1
        stance[leg] = st[leg]
    if n > 0:
        ap, av = prm[P_ALPHA_P], prm[P_ALPHA_V]
        for i in range(3):
            p[i] = ap * p_bar[i] / n + (1.0 - ap) * p_pred[i]
            v[i] = av * v_bar[i] / n + (1.0 - av) * v_pred[i]
    else:
        for i in range(3):
            p[i] = p_pred[i]
            v[i] = v_pred[i]
    misc[M_TICKS] += 1
    # --- world-frame foot outputs
    for leg in range(2):
        for c, k in ((0, _TOE), (1, _HEEL)):
            _matvec3(R, lp[leg, k], Rp)
            _matvec3(R, bvel[leg, k], Rv)
            for i in range(3):
                p_wc[2 * leg + c, i] = p[i] + Rp[i]
                v_wc[2 * leg + c, i] = v[i] + Rv[i]
        _matvec3(R, lp[leg, _ANKLE], Rp)
        _matvec3(R, bvel[leg, _ANKLE], Rv)
        for i in range(3):
            p_wa[leg, i] = p[i] + Rp[i]
            v_wa[leg, i] = v[i] + Rv[i]
        _matvec3(R, lp[leg, _MID], Rp)
        _matvec3(R, bvel[leg, _MID], Rv)
        for i in range(3):
            p_wm[leg, i] = p[i] + Rp[i]
            v_wm[leg, i] = v[i] + Rv[i]
        _matmul3(R, lR[leg], R_wf[leg])
    return True


@njit(cache=True)
def quat_unnormalised(R, quat):
    """The quaternion ``(x, y, z, w)``, ``w >= 0``, of rotation ``R`` before its final normalisation: the scalar
    steps of :func:`bruce.control.rotations.quat_xyzw` (same expressions, so the same bits); the caller divides by
    ``sqrt(quat @ quat)`` (a BLAS dot, kept in numpy) through :func:`pack_model_state`."""
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        s = 2.0 * np.sqrt(t + 1.0)
        quat[3] = 0.25 * s
        quat[0] = (R[2, 1] - R[1, 2]) / s
        quat[1] = (R[0, 2] - R[2, 0]) / s
        quat[2] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        quat[3] = (R[2, 1] - R[1, 2]) / s
        quat[0] = 0.25 * s
        quat[1] = (R[0, 1] + R[1, 0]) / s
        quat[2] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        quat[3] = (R[0, 2] - R[2, 0]) / s
        quat[0] = (R[0, 1] + R[1, 0]) / s
        quat[1] = 0.25 * s
        quat[2] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        quat[3] = (R[1, 0] - R[0, 1]) / s
        quat[0] = (R[0, 2] + R[2, 0]) / s
        quat[1] = (R[1, 2] + R[2, 1]) / s
        quat[2] = 0.25 * s
    if quat[3] < 0.0:
        for i in range(4):
            quat[i] *= -1.0


@njit(cache=True)
def pack_model_state(p_wb, w_bb, qj, dq, quat, norm, q, v, q_joints, qb, vb):
    """The model configuration/velocity outputs after :func:`cf_step`: ``quat /= norm`` (the normalisation of
    :func:`quat_unnormalised`), ``q = [p_wb, quat, qj]``, ``v[3:] = [w_bb, dq]`` (``v[:3] = v_wb R`` stays a
    numpy product), ``q_joints = qj`` and the base-frame CoM inputs ``qb[7:] = qj``, ``vb[3:6] = w_bb``,
    ``vb[6:] = dq``. One call instead of ten numpy slice copies."""
    for i in range(4):
        quat[i] = quat[i] / norm
    for i in range(3):
        q[i] = p_wb[i]
        v[3 + i] = w_bb[i]
        vb[3 + i] = w_bb[i]
    for i in range(4):
        q[3 + i] = quat[i]
    for i in range(qj.size):
        q[7 + i] = qj[i]
        q_joints[i] = qj[i]
        qb[7 + i] = qj[i]
        v[6 + i] = dq[i]
        vb[6 + i] = dq[i]


@njit(cache=True)
def com_outputs(p_wb, v_wb, Rc, Rv, omega, p_com, v_com, dcm):
    """``p_com = p_wb + R c_b``, ``v_com = v_wb + R cdot_b``, ``dcm = p_com + v_com / omega`` (elementwise, as the
    numpy expressions they replace)."""
    for i in range(3):
        pc = p_wb[i] + Rc[i]
        vc = v_wb[i] + Rv[i]
        p_com[i] = pc
        v_com[i] = vc
        dcm[i] = pc + vc / omega


@njit(cache=True)
def _ws(ws, k):
    """1-D view of array ``k`` of the float buffer (``WS_LAYOUT`` order)."""
    return ws[_W[k]:_W[k + 1]]


@njit(cache=True)
def cf_tick(t, ws, bws, streak, prm, kin):
    """:func:`cf_step` on the packed buffers (``WS_LAYOUT``, ``BWS_LAYOUT``), then, if it accepted the input,
    :func:`quat_unnormalised` of the new orientation. Same arithmetic as the 33-argument call."""
    R = _ws(ws, 11).reshape((3, 3))
    ok = cf_step(t, _ws(ws, 0), _ws(ws, 1), _ws(ws, 2), _ws(ws, 3), bws[_B[0]:_B[1]], bws[_B[1]:_B[2]], prm, kin,
                 _ws(ws, 4), _ws(ws, 5), streak, _ws(ws, 6).reshape((2, 4, 3)), _ws(ws, 7).reshape((2, 3, 3)),
                 _ws(ws, 8).reshape((2, 4, 3, 5)), _ws(ws, 9).reshape((2, 3, 5)), _ws(ws, 10).reshape((2, 4, 3)),
                 R, _ws(ws, 12), _ws(ws, 13), _ws(ws, 14), _ws(ws, 15), _ws(ws, 16), bws[_B[2]:_B[3]],
                 bws[_B[3]:_B[4]], _ws(ws, 17).reshape((2, 3)), _ws(ws, 18).reshape((4, 3)),
                 _ws(ws, 19).reshape((4, 3)), _ws(ws, 20).reshape((2, 3)), _ws(ws, 21).reshape((2, 3)),
                 _ws(ws, 22).reshape((2, 3)), _ws(ws, 23).reshape((2, 3)), _ws(ws, 24).reshape((2, 3, 3)))
    if ok:
        quat_unnormalised(R, _ws(ws, 25))
    return ok


@njit(cache=True)
def pack_model_state_ws(ws, norm):
    """:func:`pack_model_state` on the packed buffer."""
    pack_model_state(_ws(ws, 12), _ws(ws, 15), _ws(ws, 2), _ws(ws, 16), _ws(ws, 25), norm, _ws(ws, 26), _ws(ws, 27),
                     _ws(ws, 28), _ws(ws, 29), _ws(ws, 30))


@njit(cache=True)
def com_outputs_ws(ws, omega):
    """``v[:3] = vb3`` (the numpy product ``v_wb R``), then :func:`com_outputs` on the packed buffer."""
    v, vb3 = _ws(ws, 27), _ws(ws, 31)
    for i in range(3):
        v[i] = vb3[i]
    com_outputs(_ws(ws, 12), _ws(ws, 13), _ws(ws, 32), _ws(ws, 33), omega, _ws(ws, 34), _ws(ws, 35), _ws(ws, 36))


def ws_views(ws: np.ndarray, bws: np.ndarray) -> dict[str, np.ndarray]:
    """``{name: view}`` of every array of the two packed buffers, shaped as ``WS_LAYOUT``/``BWS_LAYOUT`` say."""
    out = {}
    for layout, starts, buf in ((WS_LAYOUT, _W, ws), (BWS_LAYOUT, _B, bws)):
        for k, (name, shape) in enumerate(layout):
            out[name] = buf[starts[k]:starts[k + 1]].reshape(shape)
    return out


def warm_up() -> None:
    """Compile (or load from the cache) :func:`cf_step` and the output kernels with the argument types the
    estimator uses."""
    z3, z10 = np.zeros(3), np.zeros(10)
    prm = np.zeros(N_PARAMS)
    prm[P_G] = GRAVITY
    prm[P_DEBOUNCE] = 1.0
    kin = np.array([0.03, 0.075, 0.04, 0.0, 0.2, 0.2, 0.024, 0.05, 0.035])
    q = np.tile(np.array([-np.pi / 2, np.pi / 2, 0.5, -1.0, 0.5]), 2)
    cf_step(0.0, np.array([0.0, 0.0, GRAVITY]), z3.copy(), q, z10.copy(), np.ones(4, dtype=np.bool_),
            np.ones(2, dtype=np.bool_), prm, kin, np.zeros(N_MISC), z3.copy(), np.zeros(4, dtype=np.int64),
            np.zeros((2, 4, 3)), np.zeros((2, 3, 3)), np.zeros((2, 4, 3, 5)), np.zeros((2, 3, 5)),
            np.zeros((2, 4, 3)), np.eye(3), z3.copy(), z3.copy(), z3.copy(), z3.copy(), z10.copy(),
            np.zeros(4, dtype=np.bool_), np.zeros(2, dtype=np.bool_), np.zeros((2, 3)), np.zeros((4, 3)),
            np.zeros((4, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
            np.zeros((2, 3, 3)))
    quat = np.array([0.0, 0.0, 0.0, 1.0])
    quat_unnormalised(np.eye(3), quat)
    pack_model_state(z3, z3, z10, z10.copy(), quat, 1.0, np.zeros(17), np.zeros(16), z10.copy(), np.zeros(17),
                     np.zeros(16))
    com_outputs(z3, z3, z3, z3, 1.0, z3.copy(), z3.copy(), z3.copy())
    ws, bws = np.zeros(N_WS), np.zeros(N_BWS, dtype=np.bool_)
    v = ws_views(ws, bws)
    v["acc"][2] = GRAVITY
    v["qj"][:] = q
    v["R_wb"][:] = np.eye(3)
    bws[:] = True
    cf_tick(0.0, ws, bws, np.zeros(4, dtype=np.int64), prm, kin)
    pack_model_state_ws(ws, 1.0)
    com_outputs_ws(ws, 1.0)
