"""Numba kernel filling the (condensed) footstep QP's values in place each tick: Px, q, Ax, l, u.

The formulation is documented in :mod:`bruce.control.dcm.footstep_qp`. The DCM-offset variables ``b_k`` are
eliminated through the DCM equalities (3.94)-(3.95): ``b_k = G_k z + h_k`` with ``z = [p_1..p_N, eta, T_f]``
(coordinates relative to the current stance foot), which leaves a box-constrained QP in ``2N + 2`` variables (OSQP
needs far fewer iterations on it than on the sparse form with equalities: median 75 vs 270, worst 250 vs >4000 on
random cold starts). Legs coded 0 = right, 1 = left; ``legs[k]`` is the stance leg of cycle ``k`` (0 = current).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def assemble(N: int, legs: np.ndarray, Lnom: np.ndarray, bnom: np.ndarray, cdnom: np.ndarray, R: np.ndarray,
             QL: np.ndarray, QB: np.ndarray, e: np.ndarray, cd1: np.ndarray, rhs1: np.ndarray, bounds: np.ndarray,
             Lmin: np.ndarray, Lmax: np.ndarray, idx_tf_reach: np.ndarray, idx_rot: np.ndarray,
             idx_rotm: np.ndarray, G: np.ndarray, h: np.ndarray, H: np.ndarray, Px: np.ndarray, Ax: np.ndarray,
             q: np.ndarray, l: np.ndarray, u: np.ndarray, Ln: np.ndarray, bn: np.ndarray) -> None:
    """Fill ``Px`` (dense upper triangle, CSC order), ``q``, ``Ax``, ``l``, ``u`` and the affine maps ``G (N, 2, n)``,
    ``h (N, 2)`` of ``b_k = G_k z + h_k``; ``H (n, n)`` is scratch.

    ``bounds = [eta_lo, eta_hi, tf_lo, tf_hi, T_f_nom, w_s, w_f, eta_nom]``; ``Lnom/bnom/cdnom[leg]`` robot-frame
    nominal values (b including the offset); ``R[k]``, ``QL[k] = R W_L R^T``, ``QB[k] = R W_b R^T`` for k = 0..N-1.
    """
    n = 2 * N + 2
    ie, it = 2 * N, 2 * N + 1
    Tfn = bounds[4]
    eta_n = bounds[7]
    # nominal lengths and offsets in the world
    for k in range(N):
        la = legs[k]
        lb = legs[k + 1]
        for i in range(2):
            Ln[k, i] = R[k, i, 0] * Lnom[la, 0] + R[k, i, 1] * Lnom[la, 1]
            bn[k, i] = R[k, i, 0] * bnom[lb, 0] + R[k, i, 1] * bnom[lb, 1]
    # affine maps of the DCM offsets
    for k in range(N):
        for i in range(2):
            for j in range(n):
                G[k, i, j] = 0.0
    for i in range(2):
        G[0, i, 2 * 0 + i] = -1.0
        G[0, i, ie] = e[i]
        G[0, i, it] = cd1[i]
        h[0, i] = rhs1[i]
    for k in range(N - 1):
        lc = legs[k + 2]
        for i in range(2):
            for j in range(n):
                G[k + 1, i, j] = eta_n * G[k, i, j]
            G[k + 1, i, 2 * k + i] += 1.0
            G[k + 1, i, 2 * (k + 1) + i] -= 1.0
            v = Tfn * (R[k, i, 0] * cdnom[lc, 0] + R[k, i, 1] * cdnom[lc, 1])
            h[k + 1, i] = eta_n * h[k, i] + v
    # Hessian H = sum D^T QL D + G^T QB G + diag(w) (times 2 below), and q
    for i in range(n):
        q[i] = 0.0
        for j in range(n):
            H[i, j] = 0.0
    for k in range(N):
        # step-length term: L_k = p_k - p_{k-1} (p_0 = 0)
        for a in range(2):
            for b in range(2):
                w = QL[k, a, b]
                H[2 * k + a, 2 * k + b] += w
                if k > 0:
                    H[2 * (k - 1) + a, 2 * (k - 1) + b] += w
                    H[2 * k + a, 2 * (k - 1) + b] -= w
                    H[2 * (k - 1) + a, 2 * k + b] -= w
            g = QL[k, a, 0] * Ln[k, 0] + QL[k, a, 1] * Ln[k, 1]
            q[2 * k + a] -= g
            if k > 0:
                q[2 * (k - 1) + a] += g
        # DCM-offset term: b_k - bn_k = G_k z + (h_k - bn_k)
        r0 = h[k, 0] - bn[k, 0]
        r1 = h[k, 1] - bn[k, 1]
        w0 = QB[k, 0, 0] * r0 + QB[k, 0, 1] * r1
        w1 = QB[k, 1, 0] * r0 + QB[k, 1, 1] * r1
        for i in range(n):
            gi0 = QB[k, 0, 0] * G[k, 0, i] + QB[k, 1, 0] * G[k, 1, i]    # (QB G)^T rows
            gi1 = QB[k, 0, 1] * G[k, 0, i] + QB[k, 1, 1] * G[k, 1, i]
            q[i] += G[k, 0, i] * w0 + G[k, 1, i] * w1
            for j in range(i, n):
                H[i, j] += gi0 * G[k, 0, j] + gi1 * G[k, 1, j]
    H[ie, ie] += bounds[5]
    H[it, it] += bounds[6]
    q[ie] -= bounds[5] * eta_n
    q[it] -= bounds[6] * Tfn
    # Px: dense upper triangle in CSC order (column j holds rows 0..j); the p-p block was filled in full
    m = 0
    for j in range(n):
        for i in range(j + 1):
            Px[m] = 2.0 * H[i, j]
            m += 1
    for i in range(n):
        q[i] *= 2.0
    # constraints: reach rows 0..2N-1, eta row 2N, T_f row 2N+1
    for k in range(N):
        for i in range(2):
            for j in range(2):
                Ax[idx_rot[k, 2 * i + j]] = R[k, j, i]                 # R^T
                if k > 0:
                    Ax[idx_rotm[k - 1, 2 * i + j]] = -R[k, j, i]
    for i in range(2):
        Ax[idx_tf_reach[i]] = -(R[0, 0, i] * cd1[0] + R[0, 1, i] * cd1[1])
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
        l[2 * k] = Lmin[la, 0] + s0
        l[2 * k + 1] = Lmin[la, 1] + s1
        u[2 * k] = Lmax[la, 0] + s0
        u[2 * k + 1] = Lmax[la, 1] + s1
    l[2 * N] = bounds[0]
    u[2 * N] = bounds[1]
    l[2 * N + 1] = bounds[2]
    u[2 * N + 1] = bounds[3]


@nb.njit(cache=True)
def offsets(N: int, G: np.ndarray, h: np.ndarray, z: np.ndarray, b: np.ndarray) -> None:
    """``b_k = G_k z + h_k`` into ``b (N, 2)``."""
    n = z.shape[0]
    for k in range(N):
        for i in range(2):
            s = h[k, i]
            for j in range(n):
                s += G[k, i, j] * z[j]
            b[k, i] = s


@nb.njit(cache=True)
def valid_push(Px: np.ndarray, Ax: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> bool:
    """All values finite and ``l <= u`` (OSQP silently ignores a bad update)."""
    for v in Px:
        if not np.isfinite(v):
            return False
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


@nb.njit(cache=True)
def all_finite(x: np.ndarray) -> bool:
    """Every entry of the 1-D array ``x`` finite (the solution check, without numpy's temporaries)."""
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@nb.njit(cache=True)
def plan_outputs(N: int, G: np.ndarray, h: np.ndarray, z: np.ndarray, px: float, py: float, foot: np.ndarray,
                 b: np.ndarray) -> None:
    """World footholds ``foot[k] = z[2k:2k+2] + (px, py)`` and the offsets ``b`` (:func:`offsets`) of a solution."""
    for k in range(N):
        foot[k, 0] = z[2 * k] + px
        foot[k, 1] = z[2 * k + 1] + py
    offsets(N, G, h, z, b)


@nb.njit(cache=True)
def shifted_start(x: np.ndarray, shift: np.ndarray, N: int, eta_nom: float, T_f: float, xs: np.ndarray) -> None:
    """Warm start of a new step from the previous solution ``x``: footholds moved one step forward and re-expressed
    relative to the new stance foot (``+ shift``), the last one extrapolated (``2 p_{N-1} - p_{N-2}``, ``2 p_1`` for
    N = 2, 0 for N = 1), then ``eta_nom`` and ``T_f`` (elementwise, the operations of the numpy form it replaces)."""
    for k in range(N - 1):
        for i in range(2):
            xs[2 * k + i] = x[2 * (k + 1) + i] + shift[i]
    for i in range(2):
        if N > 2:
            xs[2 * (N - 1) + i] = 2.0 * xs[2 * (N - 2) + i] - xs[2 * (N - 3) + i]
        elif N > 1:
            xs[2 * (N - 1) + i] = 2.0 * xs[2 * (N - 2) + i] - 0.0
        else:
            xs[2 * (N - 1) + i] = 0.0
    xs[2 * N] = eta_nom
    xs[2 * N + 1] = T_f
