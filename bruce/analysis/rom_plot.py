"""Figures of the reduced-order experiments (matplotlib, Agg backend, written to a file; never shown). They live
here, not in :mod:`bruce.control.rom`, so that the controllers' package stays pure (no files written).

``plot_push``: figure 3.7 style, CoM/DCM/feet in the plane, lateral positions over time with stance shading (amber
left, green right, darker in stance than in flight; gray = push), lateral velocity, solved T_s* and T_f* over time.
``plot_push_rows``: the same, one row per run (figure 3.7: N = 1, 2, 3).
``plot_region``: figure 3.6 style polar plot of the maximum force per push direction, simulated (shaded) and
theoretical (dashed).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from bruce.control.rom.sim import RomResult

_LEFT, _RIGHT, _PUSH = "#f5b041", "#58d68d", "#b0b0b0"


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade(ax: Any, res: RomResult, push: tuple[float, float] | None) -> None:
    t = res.t
    if t.size < 2:
        return
    key = res.leg.astype(int) * 2 + res.flight.astype(int)
    start = 0
    for i in range(1, t.size + 1):
        if i == t.size or key[i] != key[start]:
            col = _LEFT if res.leg[start] == 1 else _RIGHT
            ax.axvspan(t[start], t[min(i, t.size - 1)], color=col, alpha=0.18 if res.flight[start] else 0.4, lw=0)
            start = i
    if push is not None:
        ax.axvspan(push[0], push[0] + push[1], color=_PUSH, alpha=0.6, lw=0)


def plot_push(res: RomResult, path: str, title: str = "", push: tuple[float, float] | None = None) -> None:
    """Write the four-panel push-recovery figure to ``path``."""
    plot_push_rows({"": res}, path, title, push)


def plot_push_rows(rows: dict[str, RomResult], path: str, title: str = "",
                   push: tuple[float, float] | None = None) -> None:
    """Figure 3.7: one four-panel row (:func:`plot_push`) per run, e.g. ``{"N = 1": res1, ...}``; the key labels the
    row (its first panel's y axis)."""
    plt = _mpl()
    fig, axs = plt.subplots(len(rows), 4, figsize=(18, 4.2 * len(rows)), squeeze=False)
    for row, (label, res) in zip(axs, rows.items()):
        _push_row(row, res, push)
        if label:
            row[0].set_ylabel(f"{label}\ny [m]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _push_row(axs: Any, res: RomResult, push: tuple[float, float] | None) -> None:
    ax = axs[0]
    ax.plot(res.c[:, 0], res.c[:, 1], label="CoM")
    ax.plot(res.xi[:, 0], res.xi[:, 1], "--", label="DCM")
    for leg, col, name in ((1, "#d68910", "left foot"), (0, "#239b56", "right foot")):
        pts = np.array([s["p"] for s in res.steps if (s["leg"] == "l") == (leg == 1)])
        if pts.size:
            ax.plot(pts[:, 0], pts[:, 1], "s", color=col, ms=5, label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.set_title("(a) plane")
    ax = axs[1]
    _shade(ax, res, push)
    ax.plot(res.t, res.c[:, 1], label="CoM y")
    ax.plot(res.t, res.xi[:, 1], "--", label="DCM y")
    ax.plot(res.t, res.p[:, 1], "k", lw=0.8, label="stance foot y")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    ax.set_title("(b) lateral positions")
    ax = axs[2]
    _shade(ax, res, push)
    ax.plot(res.t, res.cd[:, 1], label="CoM vy")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("vy [m/s]")
    ax.set_title("(c) lateral velocity")
    ax = axs[3]
    _shade(ax, res, push)
    ts = np.where(res.flight, np.nan, res.T_s)
    ax.plot(res.t, ts, label="T_s*")
    ax.plot(res.t, res.T_f, label="T_f*")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("duration [s]")
    ax.legend(fontsize=7)
    ax.set_title("(d) solved durations")
    if res.fell and res.t_fell is not None:
        for a in axs[1:]:
            a.axvline(res.t_fell, color="r", lw=1)


def plot_region(angles_deg: Sequence[float], series: dict[str, tuple[Sequence[float], Sequence[float]]],
                path: str, title: str = "") -> None:
    """Polar force-region plot; ``series[label] = (max_force_sim, max_force_theory)`` [N]."""
    plt = _mpl()
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(111, projection="polar")
    th = np.radians(np.append(np.asarray(angles_deg, float), angles_deg[0]))
    for i, (label, (sim, theory)) in enumerate(series.items()):
        col = f"C{i}"
        s = np.append(np.asarray(sim, float), sim[0])
        t = np.append(np.asarray(theory, float), theory[0])
        ax.fill(th, s, color=col, alpha=0.3, label=f"{label} (sim)")
        ax.plot(th, t, "--", color=col, label=f"{label} (theory)")
    ax.set_title(title or "max force [N] per push direction")
    ax.legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.1, -0.12))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
