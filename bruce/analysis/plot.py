"""Figure 4 of the paper: the four baseline horizontal gain ellipses (2-norm images of the unit input ball)
at poses through a swing phase, with a stick figure of each pose.

The swing phase (s from 0 to 1): the stance leg rotates from +pi/6 to -pi/6 about x (hip moves from behind the
stance foot to in front of it, walking direction +y), the swing thigh from -pi/6 (foot behind) to +pi/6, the
swing knee bends as ``(pi/3) sin(pi s)``; body upright, no roll.
"""

from __future__ import annotations

import numpy as np

from bruce.analysis import biped5 as B
from bruce.analysis.gains import GAIN_NAMES, gain_basis, horizontal_gains

LABELS = {"va": "linear velocity gain G_va [m]", "wa": "angular velocity gain G_wa [-]",
          "ma": "linear momentum gain G_ma [1/m]", "oa": "angular momentum gain G_oa [-]"}


def swing_poses(n: int = 5) -> np.ndarray:
    """(n, 7) key poses ``(px, py, bx, by, lx, ly, k)`` through a swing phase (module docstring)."""
    s = np.linspace(0.0, 1.0, n)
    a = np.pi / 6
    out = np.zeros((n, 7))
    out[:, 0] = a * (1 - 2 * s)
    out[:, 4] = -a * (1 - 2 * s)
    out[:, 6] = (np.pi / 3) * np.sin(np.pi * s)
    return out


def ellipse(G: np.ndarray, n: int = 100) -> np.ndarray:
    """(n, 2) boundary of ``{G u : ||u||_2 <= 1}`` for a 2 x k matrix ``G``."""
    U, S, _ = np.linalg.svd(G, full_matrices=False)
    t = np.linspace(0, 2 * np.pi, n)
    return (U @ (S[:, None] * np.vstack([np.cos(t), np.sin(t)]))).T


def plot_gain_ellipses(p: B.Biped5Params, out: str, n_poses: int = 5, cfg: B.Biped5Config | None = None) -> None:
    """Write the figure to ``out`` (format from the suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = cfg or B.load_biped5()
    poses = swing_poses(n_poses)
    fig, axes = plt.subplots(5, n_poses, figsize=(2.6 * n_poses, 12.5), squeeze=False)
    for j, q in enumerate(poses):
        pts = B.stick_points(p, q, cfg.mass_total, cfg.length_total, cfg.hip_width_ratio)
        ax = axes[0, j]
        ch = pts["chain"]
        ax.plot(ch[:3, 1], ch[:3, 2], "-o", color="tab:blue", ms=3, label="stance leg")
        ax.plot(ch[3:, 1], ch[3:, 2], "-o", color="tab:orange", ms=3, label="swing leg")
        ax.plot([pts["hip_mid"][1], pts["body_top"][1]], [pts["hip_mid"][2], pts["body_top"][2]], "-", color="k")
        ax.plot(pts["com"][:, 1], pts["com"][:, 2], "k.", ms=6)
        ax.axhline(0, color="0.7", lw=0.8)
        ax.set_aspect("equal")
        ax.set_xlim(-0.8, 0.8)
        ax.set_ylim(-0.05, 1.15)
        ax.set_title(f"pose {j + 1}: px={q[0]:+.2f} lx={q[4]:+.2f} k={q[6]:.2f}", fontsize=8)
        ax.set_xlabel("y (walking) [m]", fontsize=7)
        if j == 0:
            ax.set_ylabel("z [m]", fontsize=7)
            ax.legend(fontsize=6, loc="upper left")
        H, c = B.augmented_inertia(p, q, cfg.mass_total, cfg.length_total, cfg.hip_width_ratio)
        gains = horizontal_gains(gain_basis(H, c, cfg.mass_total))
        for i, g in enumerate(GAIN_NAMES):
            e = ellipse(gains[g])
            ax = axes[1 + i, j]
            ax.plot(e[:, 0], e[:, 1], color=f"C{i}")
            ax.fill(e[:, 0], e[:, 1], color=f"C{i}", alpha=0.2)
            r = 1.1 * np.abs(e).max()
            ax.set_xlim(-r, r)
            ax.set_ylim(-r, r)
            ax.set_aspect("equal")
            ax.axhline(0, color="0.8", lw=0.6)
            ax.axvline(0, color="0.8", lw=0.6)
            ax.tick_params(labelsize=6)
            if j == 0:
                ax.set_ylabel(LABELS[g] + "\ny", fontsize=7)
            ax.set_xlabel("x", fontsize=7)
    fig.suptitle("2-norm horizontal gain ellipses through a swing phase  "
                 + ", ".join(f"{k}={v:.3g}" for k, v in p.as_dict().items()), fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
