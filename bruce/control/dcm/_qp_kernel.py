"""Numba kernel filling the footstep QP's values in place (Ax, q, l, u) each tick.

The formulation is documented in :mod:`bruce.control.dcm.footstep_qp`; this is the same arithmetic in one compiled
call (the numpy version cost ~100 us per tick in small-array overhead). Coordinates relative to the current stance
foot; legs coded 0 = right, 1 = left; ``legs[k]`` is the stance leg of cycle ``k`` (0 = current).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def assemble(N: int, legs: np.ndarray, Lnom: np.ndarray, bnom: np.ndarray, cdnom: np.ndarray, R: np.ndarray,
             QL: np.ndarray, QB: np.ndarray, e: np.ndarray, cd1: np.ndarray, rhs1: np.ndarray, bounds: np.ndarray,
             Lmin: np.ndarray, Lmax: np.ndarray, idx_eta_col: np.ndarray, idx_tf_col: np.ndarray,
             idx_tf_reach: np.ndarray, idx_rot: np.ndarray, idx_rotm: np.ndarray, Ax: np.ndarray, q: np.ndarray,
             l: np.ndarray, u: np.ndarray, Ln: np.ndarray, bn: np.ndarray) -> None:
    """``bounds = [eta_lo, eta_hi, tf_lo, tf_hi, T_f_nom, w_s, w_f, eta_nom]``; ``Lnom/bnom/cdnom[leg]`` robot-frame
    nominal (b already including the offset); ``R[k]``, ``QL[k]``, ``QB[k]`` per preview step k = 0..N-1."""
    Tfn = bounds[4]
    for i in range(2):
        Ax[idx_eta_col[i]] = -e[i]
        Ax[idx_tf_col[i]] = -cd1[i]
    for k in range(N):
        # R^T entries, row-major (i, j) -> R[j, i]
        for i in range(2):
            for j in range(2):
                Ax[idx_rot[k, 2 * i + j]] = R[k, j, i]
                if k > 0:
                    Ax[idx_rotm[k - 1, 2 * i + j]] = -R[k, j, i]
    for i in range(2):
        Ax[idx_tf_reach[i]] = -(R[0, 0, i] * cd1[0] + R[0, 1, i] * cd1[1])
    # nominal lengths and offsets in the world
    for k in range(N):
        la = legs[k]
        lb = legs[k + 1]
        for i in range(2):
            Ln[k, i] = R[k, i, 0] * Lnom[la, 0] + R[k, i, 1] * Lnom[la, 1]
            bn[k, i] = R[k, i, 0] * bnom[lb, 0] + R[k, i, 1] * bnom[lb, 1]
    l[0] = rhs1[0]
    l[1] = rhs1[1]
    u[0] = rhs1[0]
    u[1] = rhs1[1]
    for k in range(N - 1):
        lc = legs[k + 2]
        for i in range(2):
            v = Tfn * (R[k, i, 0] * cdnom[lc, 0] + R[k, i, 1] * cdnom[lc, 1])
            l[2 + 2 * k + i] = v
            u[2 + 2 * k + i] = v
    rr = 2 * N
    for k in range(N):
        la = legs[k]
        s0 = 0.0
        s1 = 0.0
        if k > 0:
            lc = legs[k + 1]
            w0 = R[k - 1, 0, 0] * cdnom[lc, 0] + R[k - 1, 0, 1] * cdnom[lc, 1]
            w1 = R[k - 1, 1, 0] * cdnom[lc, 0] + R[k - 1, 1, 1] * cdnom[lc, 1]
            s0 = Tfn * (R[k, 0, 0] * w0 + R[k, 1, 0] * w1)
            s1 = Tfn * (R[k, 0, 1] * w0 + R[k, 1, 1] * w1)
        l[rr + 2 * k] = Lmin[la, 0] + s0
        l[rr + 2 * k + 1] = Lmin[la, 1] + s1
        u[rr + 2 * k] = Lmax[la, 0] + s0
        u[rr + 2 * k + 1] = Lmax[la, 1] + s1
    l[4 * N] = bounds[0]
    u[4 * N] = bounds[1]
    l[4 * N + 1] = bounds[2]
    u[4 * N + 1] = bounds[3]
    for i in range(4 * N + 2):
        q[i] = 0.0
    for k in range(N):
        for i in range(2):
            g = QL[k, i, 0] * Ln[k, 0] + QL[k, i, 1] * Ln[k, 1]
            q[4 * k + i] += -2.0 * g
            if k > 0:
                q[4 * (k - 1) + i] += 2.0 * g
            q[4 * k + 2 + i] = -2.0 * (QB[k, i, 0] * bn[k, 0] + QB[k, i, 1] * bn[k, 1])
    q[4 * N] = -2.0 * bounds[5] * bounds[7]
    q[4 * N + 1] = -2.0 * bounds[6] * Tfn


@nb.njit(cache=True)
def valid_push(Ax: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> bool:
    """All values finite and ``l <= u`` (OSQP silently ignores a bad update)."""
    for v in Ax:
        if not np.isfinite(v):
            return False
    for v in q:
        if not np.isfinite(v):
            return False
    for i in range(l.shape[0]):
        if not (np.isfinite(l[i]) and np.isfinite(u[i]) and l[i] <= u[i]):
            return False
    return True
