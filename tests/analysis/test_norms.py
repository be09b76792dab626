"""Weighted induced norms against brute force over the unit ball, and the design optimizer against a grid."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bruce.analysis import biped5 as B
from bruce.analysis.norms import induced_norm, weighted_norm

RNG = np.random.default_rng(22)


def _spd(n: int) -> np.ndarray:
    A = RNG.normal(size=(n, n))
    return A @ A.T + 0.5 * np.eye(n)


def _vnorm(x: np.ndarray, p: str) -> np.ndarray:
    return {"1": np.abs(x).sum(-1), "2": np.sqrt((x * x).sum(-1)), "inf": np.abs(x).max(-1)}[p]


@pytest.mark.parametrize("p", ["1", "2", "inf"])
@pytest.mark.parametrize("weighted", [False, True])
def test_weighted_norm_is_the_max_over_the_weighted_unit_ball(p, weighted):
    """max ||W_G G u||_p over ||W_a u||_p = 1, by brute force in u: samples never exceed the formula (22), the
    best sample comes close, and for 1 and inf the maximum is attained at a vertex of the unit ball of W_a u."""
    G = RNG.normal(size=(2, 6))
    Wg = _spd(2) if weighted else None
    Wa = _spd(6) if weighted else None
    want = weighted_norm(G, p, Wg, Wa)
    u = RNG.normal(size=(200_000, 6)) * RNG.exponential(size=(200_000, 1))
    Wa_ = np.eye(6) if Wa is None else Wa
    Wg_ = np.eye(2) if Wg is None else Wg
    u /= _vnorm(u @ Wa_.T, p)[:, None]
    vals = _vnorm(u @ G.T @ Wg_.T, p)
    assert vals.max() <= want * (1 + 1e-12)
    # refine the best samples by random hill climbing on the ball's surface (the max of a convex function over
    # a convex ball is on its boundary), moving v = W_a u (the ball of v is the plain p-ball, well conditioned);
    # brute force must then come close to the formula's value
    best = vals.max()
    Wa_inv = np.linalg.inv(Wa_)
    for u0 in u[np.argsort(-vals)[:10]]:
        v = Wa_ @ u0
        f, step = _vnorm(Wg_ @ G @ u0, p), 0.5
        for _ in range(3000):
            cand = v + step * RNG.normal(size=6)
            cand /= _vnorm(cand, p)
            fc = _vnorm(Wg_ @ G @ (Wa_inv @ cand), p)
            if fc > f:
                v, f = cand, fc
            else:
                step *= 0.998
        best = max(best, f)
    assert best <= want * (1 + 1e-12)
    assert best >= want * (1 - 2e-2)
    if p == "1":
        verts = np.linalg.inv(Wa_) @ np.eye(6)  # u = W_a^-1 (+-e_j)
        best = max(_vnorm(Wg_ @ G @ verts[:, j], p) for j in range(6))
        assert best == pytest.approx(want, rel=1e-12)
    if p == "inf":
        signs = np.array(list(itertools.product([-1.0, 1.0], repeat=6)))
        best = _vnorm(signs @ np.linalg.inv(Wa_).T @ G.T @ Wg_.T, p).max()
        assert best == pytest.approx(want, rel=1e-12)
    if p == "2":  # the top singular vector attains it
        A = Wg_ @ G @ np.linalg.inv(Wa_)
        v = np.linalg.svd(A)[2][0]
        u_star = np.linalg.solve(Wa_, v)
        assert _vnorm(Wg_ @ G @ u_star, p) == pytest.approx(want, rel=1e-12)


def test_norm_definitions_on_a_known_matrix():
    A = np.array([[1.0, -2.0, 0.0], [3.0, 0.0, -4.0]])
    assert induced_norm(A, "1") == 4.0
    assert induced_norm(A, "inf") == 7.0
    assert induced_norm(A, 2) == pytest.approx(np.linalg.norm(A, 2))
    assert weighted_norm(A, "inf", [2.0, 1.0], [1.0, 2.0, 4.0]) == pytest.approx(max(2 * (1 + 1), 3 + 1))
    with pytest.raises(ValueError):
        induced_norm(A, "3")


def test_diagonal_weights_as_vectors_equal_matrices():
    G = RNG.normal(size=(2, 6))
    wa = np.array([6, 6 / 9, 6 / 4, 6 / 4, 6 / 9, 6])
    for p in ("1", "2", "inf"):
        assert weighted_norm(G, p, [9, 1], wa) == pytest.approx(weighted_norm(G, p, np.diag([9, 1]), np.diag(wa)))


# ------------------------------------------------------------------------------------------ optimizer

@pytest.mark.parametrize("gain,rows,norm", [("oa", "xy", "2"), ("va", "y", "1")])
def test_optimizer_inside_bounds_and_not_beaten_by_a_grid_point(gain, rows, norm):
    """The optimizer (stage-1 grid of 2 levels = the vertices only, then DE and polish) on a 2-per-range pose
    grid must stay inside Table II's bounds and beat (or tie) every point of an independent 3-level grid
    over the 7 parameters (2187 points, which includes all mid-points the optimizer's stage 1 never saw)."""
    cfg = B.load_biped5()
    res = B.optimize(gain, rows, norm, n=2, cfg=cfg, levels=2, de_maxiter=12, seed=1, progress=None)
    x = res.params.as_array()
    assert np.all(x >= cfg.lower() - 1e-12) and np.all(x <= cfg.upper() + 1e-12)
    assert np.all(x[7:] == 0.0)
    again = B.grid_objectives(res.params, 2, cfg).objective(gain, rows, norm)
    assert again == pytest.approx(res.objective, rel=1e-12)
    lo, hi = cfg.lower()[:7], cfg.upper()[:7]
    grid = B.pose_grid(cfg, 2)
    wg, Wa_inv = B.weights(None, None)
    from bruce.analysis.kernels import ROWS

    gi, ri, ni = ("va", "wa", "ma", "oa").index(gain), ROWS.index(rows), ("1", "2", "inf").index(norm)
    best = -np.inf
    for pt in itertools.product(*[np.linspace(a, b, 3) for a, b in zip(lo, hi)]):
        phys = B.physical(B.Biped5Params(*pt), cfg.mass_total, cfg.length_total, cfg.hip_width_ratio)
        best = max(best, B._grid_with(phys, grid, wg, Wa_inv).mean[gi, ri, ni])
    assert res.objective >= best - 1e-12 * abs(best)
    assert res.stage_best["polish"] >= res.stage_best["de"] >= res.stage_best["grid"]
