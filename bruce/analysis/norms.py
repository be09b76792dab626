"""Weighted induced matrix norms (eq. 22): ``||G||_{W_G, W_a} = ||W_G G W_a^-1||_p`` for p in {1, 2, inf}.

``max ||W_G G u||_p  s.t.  ||W_a u||_p = 1`` equals the induced p-norm of ``W_G G W_a^-1`` (substitute
``v = W_a u``). Weights may be given as full symmetric positive definite matrices or as 1-D diagonals.
"""

from __future__ import annotations

import numpy as np

NORMS = ("1", "2", "inf")


def _weight(W: np.ndarray | None, n: int, what: str) -> np.ndarray | None:
    if W is None:
        return None
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = np.diag(W)
    if W.shape != (n, n):
        raise ValueError(f"{what} must be {n}x{n} (or a length-{n} diagonal), got shape {W.shape}")
    return W


def induced_norm(A: np.ndarray, p: str | int | float) -> float:
    """Induced matrix norm: ``"1"`` max column abs sum, ``"2"`` largest singular value, ``"inf"`` max row abs sum."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    key = str(p).lower().replace(".0", "")
    if key == "1":
        return float(np.abs(A).sum(axis=0).max())
    if key == "2":
        return float(np.linalg.svd(A, compute_uv=False)[0])
    if key in ("inf", "infinity"):
        return float(np.abs(A).sum(axis=1).max())
    raise ValueError(f"norm must be 1, 2 or inf, got {p!r}")


def weighted_norm(G: np.ndarray, p: str | int | float, W_G: np.ndarray | None = None,
                  W_a: np.ndarray | None = None) -> float:
    """Eq. (22): ``||W_G G W_a^-1||_p``. ``W_G`` is n_G x n_G, ``W_a`` n_a x n_a (or diagonals); None = identity."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    Wg = _weight(W_G, G.shape[0], "W_G")
    Wa = _weight(W_a, G.shape[1], "W_a")
    A = G if Wg is None else Wg @ G
    if Wa is not None:
        A = np.linalg.solve(Wa.T, A.T).T  # A @ inv(Wa)
    return induced_norm(A, p)
