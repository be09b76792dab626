"""Dissertation fig. 4.5 on the simulated BRUCE: the same pushes with N = 1, 2, 3 preview steps of the footstep
planner, one row per N, columns as the dissertation's fig. 3.7: (a) CoM, estimated DCM and stance feet in the plane;
(b) lateral positions over time; (c) lateral CoM velocity; (d) the planned step duration. Pushes are grey bands, left
and right stance amber and green as in the dissertation.

And the numbers behind "the system performs better with more steps planned in advance": per push, how far the CoM is
thrown off the path it walked before the push (:func:`push_deviation`).

Pure plotting and arithmetic on the driver's trajectory logs (``SimDriverComponent.log.arrays()``: world frame,
metres, seconds); ``bruce rom fig45`` runs the simulations and writes the figure.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_COM, _DCM, _FOOT_R, _FOOT_L, _PUSH = "tab:blue", "tab:purple", "tab:green", "tab:orange", "0.5"
PRE_S = 1.0
"""Seconds before a push over which the walked path (a straight line fitted to the CoM) is measured."""
AFTER_S = 2.0
"""Seconds after a push over which its deviation is measured (the full robot's push judge uses the same 2 s)."""


def push_deviation(log: dict[str, np.ndarray], t_push: float, duration: float) -> dict[str, float | None]:
    """How far a push throws the CoM off its path [m]: the CoM minus the straight line fitted to the CoM (truth, xy)
    over the :data:`PRE_S` before the push, extrapolated; ``max``: the largest distance within :data:`AFTER_S` after
    the push's end, ``end``: the distance then. ``None`` if the run did not last that long."""
    t, com = log["t"], log["com"][:, :2]
    pre = (t >= t_push - PRE_S) & (t < t_push)
    t_end = t_push + duration + AFTER_S
    if pre.sum() < 3 or t[-1] < t_end:
        return {"max": None, "end": None}
    A = np.stack([t[pre] - t_push, np.ones(pre.sum())], axis=1)
    coef, *_ = np.linalg.lstsq(A, com[pre], rcond=None)            # rows: velocity, position at t_push
    post = (t >= t_push) & (t <= t_end)
    line = coef[1] + np.outer(t[post] - t_push, coef[0])
    d = np.linalg.norm(com[post] - line, axis=1)
    return {"max": float(d.max()), "end": float(d[-1])}


def _lateral_velocity(log: dict[str, np.ndarray]) -> np.ndarray:
    t, y = log["t"], log["com"][:, 1]
    return np.gradient(y, t) if len(t) > 1 else np.zeros_like(y)


def plot_fig45(runs: dict[int, tuple[dict[str, np.ndarray], dict[str, Any]]], path: str, title: str = "") -> None:
    """Write the figure (PNG/PDF/SVG by extension) of ``runs``: preview steps N -> (trajectory log, run summary)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(runs)
    fig, axes = plt.subplots(len(ns), 4, figsize=(18, 3.4 * len(ns)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.6, 1, 1, 1]})
    for row, n in zip(axes, ns):
        log, summ = runs[n]
        t, com, dcm, feet = log["t"], log["com"], log["dcm_est"], log["feet"]
        st = log["stance_plan"]
        a, b, c, d = row
        a.plot(com[:, 0], com[:, 1], color=_COM, lw=1.4, label="CoM")
        a.plot(dcm[:, 0], dcm[:, 1], color=_DCM, lw=0.9, alpha=0.8, label="DCM (estimated)")
        for leg, (name, col) in enumerate((("right foot", _FOOT_R), ("left foot", _FOOT_L))):
            on = log["contact"][:, leg]
            a.plot(feet[on, leg, 0], feet[on, leg, 1], ".", ms=2, color=col, label=name)
        b.plot(t, com[:, 1], color=_COM, lw=1.4, label="CoM y")
        b.plot(t, dcm[:, 1], color=_DCM, lw=0.9, alpha=0.8, label="DCM y")
        for leg, col in ((0, _FOOT_R), (1, _FOOT_L)):
            on = log["contact"][:, leg]
            b.plot(t[on], feet[on, leg, 1], ".", ms=1.5, color=col)
        c.plot(t, _lateral_velocity(log), color=_COM, lw=1.0, label="CoM vy")
        d.plot(t, np.where(st >= 0, log["T_step_plan"], np.nan), color="k", lw=1.1, label="planned T_s")
        for ax in (b, c, d):
            for leg, col in ((0, _FOOT_R), (1, "#ffbf00")):
                ax.fill_between(t, 0, 1, where=st == leg, color=col, alpha=0.18, lw=0,
                                transform=ax.get_xaxis_transform())
            for p in summ.get("pushes", []):
                ax.axvspan(p["t"], p["t"] + p["duration"], color=_PUSH, alpha=0.45, lw=0)
            ax.set_xlabel("t [s]")
        for p in summ.get("pushes", []):
            k = int(np.searchsorted(t, p["t"]))
            if k < len(com):
                ang = np.deg2rad(p["angle"])
                a.annotate("", xy=(com[k, 0], com[k, 1]),
                           xytext=(com[k, 0] - 0.08 * np.cos(ang), com[k, 1] - 0.08 * np.sin(ang)),
                           arrowprops=dict(arrowstyle="->", color="red", lw=1.4))
        devs = [push_deviation(log, p["t"], p["duration"])["end"] for p in summ.get("pushes", [])]
        dev = ", ".join("-" if v is None else f"{100 * v:.1f}" for v in devs)
        verdict = f"fell at {summ['t_fell']:.2f} s" if summ.get("fell") else "stayed up"
        a.set_title(f"N = {n}: {verdict}; CoM off its path {AFTER_S:g} s after each push: {dev} cm", fontsize=10)
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
        b.set_ylabel("y [m]")
        c.set_ylabel("vy [m/s]")
        d.set_ylabel("T_s [s]")
        if n == ns[0]:
            a.legend(fontsize=7, loc="upper left", ncol=2)
            b.set_title("(b) lateral positions", fontsize=10)
            c.set_title("(c) lateral CoM velocity", fontsize=10)
            d.set_title("(d) planned step duration", fontsize=10)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
