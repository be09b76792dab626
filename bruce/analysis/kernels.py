"""numba kernels shared by the 5-link biped and the BRUCE monitor: H-bar blocks, the four horizontal gains
and their weighted induced norms for a 3D model with a spherical passive contact.

Layout conventions (all float64, preallocated by the caller):
- ``H`` is the augmented inertia ``[0 (3) | p (3) | a (na)]``, ``c`` the contact -> COM vector (3,) [m].
- ``G`` (4, 2, na) receives ``va, wa, ma, oa`` (index order of :data:`bruce.analysis.gains.GAIN_NAMES`), rows
  world x, y.
- ``nrm`` (4, 3, 3) receives norms ``[gain, rows (xy, x, y), norm (1, 2, inf)]``.
The math is that of :mod:`bruce.analysis.gains` (which is the readable reference these are tested against).
"""

from __future__ import annotations

import numba as nb
import numpy as np

ROWS = ("xy", "x", "y")
SING_RTOL = 1e-9


@nb.njit(cache=True)
def inv3_sym(A: np.ndarray, out: np.ndarray) -> None:
    """Inverse of a 3x3 matrix by the adjugate (A is the SPD H_pp); ``out`` must not alias ``A``."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    co0 = e * i - f * h
    co1 = f * g - d * i
    co2 = d * h - e * g
    det = a * co0 + b * co1 + c * co2
    r = 1.0 / det
    out[0, 0] = co0 * r
    out[1, 0] = co1 * r
    out[2, 0] = co2 * r
    out[0, 1] = (c * h - b * i) * r
    out[1, 1] = (a * i - c * g) * r
    out[2, 1] = (b * g - a * h) * r
    out[0, 2] = (b * f - c * e) * r
    out[1, 2] = (c * d - a * f) * r
    out[2, 2] = (a * e - b * d) * r


@nb.njit(cache=True)
def hbar_blocks(H: np.ndarray, na: int, Hpp_inv: np.ndarray, X: np.ndarray, Hb0a: np.ndarray,
                Hbaa: np.ndarray) -> None:
    """Eq. (6) for ``p = 3..5``: ``Hb0a`` (3, na) and ``Hbaa`` (na, na). ``X`` (3, na) is scratch."""
    inv3_sym(H[3:6, 3:6], Hpp_inv)
    for r in range(3):
        for j in range(na):
            acc = 0.0
            for s in range(3):
                acc += Hpp_inv[r, s] * H[3 + s, 6 + j]
            X[r, j] = acc
    for r in range(3):
        for j in range(na):
            acc = H[r, 6 + j]
            for s in range(3):
                acc -= H[r, 3 + s] * X[s, j]
            Hb0a[r, j] = acc
    for i in range(na):
        for j in range(i, na):
            acc = H[6 + i, 6 + j]
            for s in range(3):
                acc -= H[6 + i, 3 + s] * X[s, j]
            Hbaa[i, j] = acc
            Hbaa[j, i] = acc


@nb.njit(cache=True)
def solve_momentum(Hbaa: np.ndarray, Hb0a: np.ndarray, L: np.ndarray, M: np.ndarray) -> bool:
    """``M = Hb0a Hbaa^-1`` (3, na) by Cholesky; if ``Hbaa`` is singular (a pivot below ``SING_RTOL`` times the
    largest diagonal) by the eigenvalue pseudo-inverse instead. Returns True when singular. ``L`` is scratch."""
    na = Hbaa.shape[0]
    dmax = 0.0
    for i in range(na):
        if Hbaa[i, i] > dmax:
            dmax = Hbaa[i, i]
    ok = True
    for j in range(na):
        s = Hbaa[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= SING_RTOL * dmax:
            ok = False
            break
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, na):
            t = Hbaa[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    if ok:
        for r in range(3):
            # solve L y = Hb0a[r]; then L^T x = y  (Hbaa symmetric: M[r] = Hbaa^-1 Hb0a[r])
            for i in range(na):
                t = Hb0a[r, i]
                for k in range(i):
                    t -= L[i, k] * M[r, k]
                M[r, i] = t / L[i, i]
            for i in range(na - 1, -1, -1):
                t = M[r, i]
                for k in range(i + 1, na):
                    t -= L[k, i] * M[r, k]
                M[r, i] = t / L[i, i]
        return False
    w, V = np.linalg.eigh(Hbaa)
    wmax = w[na - 1]
    for r in range(3):
        for j in range(na):
            M[r, j] = 0.0
    for k in range(na):
        if w[k] > SING_RTOL * wmax:
            for r in range(3):
                proj = 0.0
                for i in range(na):
                    proj += Hb0a[r, i] * V[i, k]
                proj /= w[k]
                for j in range(na):
                    M[r, j] += proj * V[j, k]
    return True


@nb.njit(cache=True)
def horizontal_gains(Hb0a: np.ndarray, M: np.ndarray, c: np.ndarray, m: float, G: np.ndarray) -> None:
    """``G[0..3]`` = va, wa, ma, oa (rows x, y) from ``Hb0a`` and ``M = Hb0a Hbaa^-1``.

    ``[c x]`` rows: x = (0, -cz, cy), y = (cz, 0, -cx)."""
    na = Hb0a.shape[1]
    cx, cy, cz = c[0], c[1], c[2]
    kv = 1.0 / m
    kw = 1.0 / (m * (cx * cx + cy * cy + cz * cz))
    for j in range(na):
        G[0, 0, j] = Hb0a[0, j] * kv
        G[0, 1, j] = Hb0a[1, j] * kv
        G[1, 0, j] = (-cz * Hb0a[1, j] + cy * Hb0a[2, j]) * kw
        G[1, 1, j] = (cz * Hb0a[0, j] - cx * Hb0a[2, j]) * kw
        G[2, 0, j] = M[0, j]
        G[2, 1, j] = M[1, j]
        G[3, 0, j] = -cz * M[1, j] + cy * M[2, j]
        G[3, 1, j] = cz * M[0, j] - cx * M[2, j]


@nb.njit(cache=True)
def weighted_norms(G: np.ndarray, wg: np.ndarray, Wa_inv: np.ndarray, A: np.ndarray, nrm: np.ndarray) -> None:
    """``nrm[g, r, n]``: induced norm n (1, 2, inf) of ``diag(wg)[rows] G[g][rows] Wa_inv`` for rows xy, x, y.
    ``A`` (2, na) is scratch."""
    na = G.shape[2]
    for g in range(G.shape[0]):
        for r in range(2):
            for j in range(na):
                acc = 0.0
                for k in range(na):
                    acc += G[g, r, k] * Wa_inv[k, j]
                A[r, j] = wg[r] * acc
        s00 = 0.0
        s11 = 0.0
        s01 = 0.0
        a0 = 0.0
        a1 = 0.0
        c1 = 0.0
        m0 = 0.0
        m1 = 0.0
        for j in range(na):
            x = A[0, j]
            y = A[1, j]
            s00 += x * x
            s11 += y * y
            s01 += x * y
            ax = abs(x)
            ay = abs(y)
            a0 += ax
            a1 += ay
            if ax + ay > c1:
                c1 = ax + ay
            if ax > m0:
                m0 = ax
            if ay > m1:
                m1 = ay
        h = 0.5 * (s00 - s11)
        lam = 0.5 * (s00 + s11) + np.sqrt(h * h + s01 * s01)
        nrm[g, 0, 0] = c1
        nrm[g, 0, 1] = np.sqrt(lam)
        nrm[g, 0, 2] = a0 if a0 > a1 else a1
        nrm[g, 1, 0] = m0
        nrm[g, 1, 1] = np.sqrt(s00)
        nrm[g, 1, 2] = a0
        nrm[g, 2, 0] = m1
        nrm[g, 2, 1] = np.sqrt(s11)
        nrm[g, 2, 2] = a1


class GainScratch:
    """Preallocated work arrays for :func:`gains_and_norms` (one per thread of use)."""

    def __init__(self, na: int) -> None:
        self.Hpp_inv = np.zeros((3, 3))
        self.X = np.zeros((3, na))
        self.Hb0a = np.zeros((3, na))
        self.Hbaa = np.zeros((na, na))
        self.L = np.zeros((na, na))
        self.M = np.zeros((3, na))
        self.A = np.zeros((2, na))


@nb.njit(cache=True)
def gains_and_norms_kernel(H: np.ndarray, c: np.ndarray, m: float, wg: np.ndarray, Wa_inv: np.ndarray,
                           Hpp_inv: np.ndarray, X: np.ndarray, Hb0a: np.ndarray, Hbaa: np.ndarray,
                           L: np.ndarray, M: np.ndarray, A: np.ndarray, G: np.ndarray, nrm: np.ndarray) -> bool:
    """H-bar blocks, the four horizontal gains into ``G`` and their norms into ``nrm``; returns singular."""
    na = H.shape[0] - 6
    hbar_blocks(H, na, Hpp_inv, X, Hb0a, Hbaa)
    sing = solve_momentum(Hbaa, Hb0a, L, M)
    horizontal_gains(Hb0a, M, c, m, G)
    weighted_norms(G, wg, Wa_inv, A, nrm)
    return sing
