"""One gait cycle per gait, from the driver's trajectory log (issue 10): CoM height, foot contact states, planned
stance duration. Pure plotting of logged arrays (matplotlib, Agg); used by ``bruce sim --plot`` style scripts and the
figures of docs/gaits.md."""

from __future__ import annotations

import numpy as np

from bruce.enums import WalkMode


def cycle_window(log: dict[str, np.ndarray], t_from: float, n_cycles: int = 2) -> tuple[float, float]:
    """``(t0, t1)`` spanning ``n_cycles`` gait cycles after ``t_from``: from one lift-off of the right foot (its
    ground-truth contact opening) to the ``n_cycles``-th next one (the whole log when it never lifts)."""
    t, c = log["t"], log["contact"][:, 0].astype(bool)
    k = np.nonzero((t >= t_from)[1:] & c[:-1] & ~c[1:])[0] + 1
    if len(k) < n_cycles + 1:
        return float(t[0]), float(t[-1])
    return float(t[k[0]]), float(t[k[n_cycles]])


def plot_gait_cycles(logs: dict[str, dict[str, np.ndarray]], path: str, t_from: float = 4.0,
                     n_cycles: int = 2) -> dict[str, tuple[float, float]]:
    """One column per gait (``logs``: gait name -> log arrays): CoM height (truth), contact of each foot (truth,
    shaded), the planner's stance duration. Returns the plotted window per gait."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(logs)
    fig, axes = plt.subplots(3, len(names), figsize=(3.2 * len(names), 6.5), sharey="row", squeeze=False)
    windows = {}
    for j, name in enumerate(names):
        L = logs[name]
        t0, t1 = cycle_window(L, t_from, n_cycles)
        windows[name] = (t0, t1)
        m = (L["t"] >= t0) & (L["t"] <= t1)
        t = L["t"][m] - t0
        a, b, c = axes[0, j], axes[1, j], axes[2, j]
        a.plot(t, L["com"][m, 2], "k")
        a.set_title(name)
        for leg, (lab, col) in enumerate((("right", "tab:green"), ("left", "tab:orange"))):
            on = L["contact"][m, leg].astype(float)
            b.fill_between(t, leg, leg + 0.8 * on, step="post", color=col, alpha=0.6, label=f"{lab} foot contact")
        air = ~L["contact"][m].any(axis=1)
        b.fill_between(t, -0.2, -0.2 + 0.15 * air, step="post", color="tab:blue", alpha=0.6, label="flight")
        st = L["stance_plan"][m]
        c.plot(t, np.where(L["mode_plan"][m] == WalkMode.WALK, L["T_step_plan"][m], np.nan), "k", label="planned T_s")
        c.set_xlabel("t in window [s]")
        if j == 0:
            a.set_ylabel("CoM height [m]")
            b.set_ylabel("contact")
            b.set_yticks([0.4, 1.4])
            b.set_yticklabels(["right", "left"])
            c.set_ylabel("T_s [s]")
            b.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{n_cycles} gait cycles" + (" per gait" if len(names) > 1 else "") + "\n(MuJoCo, true contacts)",
                 fontsize=10 if len(names) > 1 else 9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return windows
