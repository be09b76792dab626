"""The figure of one run in the style of dissertation fig. 4.4, from the driver's trajectory log and the run summary:
(a) CoM, estimated DCM and stance feet in the plane (world frame, metres) with the pushes as arrows and the slats
drawn where the terrain has them; (b) the planned step duration over time with stance shading and push bands.
Pure plotting (matplotlib, Agg) of logged arrays; ``bruce sim --plot`` and ``bruce launch sim --plot`` write it."""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.sim.settings import load_sim_settings
from bruce.sim.terrain import slats_of

# one colour per quantity, the same in both panels
_COM, _DCM, _FOOT_R, _FOOT_L, _PUSH, _SLAT = "tab:blue", "tab:purple", "tab:green", "tab:orange", "red", "tan"
_ARROW_M = 0.08   # drawn length of a push arrow [m] (direction only; its force is in the legend)


def plot_run(log: dict[str, np.ndarray], summary: dict[str, Any], path: str) -> None:
    """Write the two-panel figure of a run to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 7.5), gridspec_kw={"height_ratios": [1.3, 1]})
    com, dcm, feet = log["com"], log["dcm_est"], log["feet"]
    slats = slats_of(str(summary.get("terrain", "flat")), load_sim_settings().terrain)
    for x0, length, width, _h in slats:
        a.add_patch(Rectangle((x0, -width / 2), length, width, color=_SLAT, alpha=0.35, lw=0))
    a.plot(com[:, 0], com[:, 1], color=_COM, label="CoM (truth)", lw=1.5)
    a.plot(dcm[:, 0], dcm[:, 1], color=_DCM, label="DCM (estimated)", lw=1.0, alpha=0.8)
    for leg, (name, col) in enumerate((("right foot (stance)", _FOOT_R), ("left foot (stance)", _FOOT_L))):
        on = log["contact"][:, leg]
        a.plot(feet[on, leg, 0], feet[on, leg, 1], ".", ms=2, color=col, label=name)
    pushes = summary.get("pushes", [])
    for p in pushes:
        k = int(np.searchsorted(log["t"], p["t"]))
        if k < len(com):
            ang = np.deg2rad(p["angle"])
            a.annotate("", xy=(com[k, 0], com[k, 1]),
                       xytext=(com[k, 0] - _ARROW_M * np.cos(ang), com[k, 1] - _ARROW_M * np.sin(ang)),
                       arrowprops=dict(arrowstyle="->", color=_PUSH, lw=1.5))
    handles, _ = a.get_legend_handles_labels()
    if pushes:
        forces = sorted({float(p["force"]) for p in pushes})
        handles.append(Line2D([], [], color=_PUSH, marker=">", lw=1.5,
                              label="push, direction (" + ", ".join(f"{f:g}" for f in forces) + " N)"))
    if slats:
        handles.append(Patch(color=_SLAT, alpha=0.35, label=f"slats ({slats[0][3] * 100:g} cm)"))
    # axes that fit the path (an equal aspect would stretch y to the x range of a long walk; slats beyond the
    # path would stretch x)
    for axis, lim, pad_min in ((0, a.set_xlim, 0.1), (1, a.set_ylim, 0.05)):
        v = np.concatenate([com[:, axis], dcm[:, axis], feet[..., axis].ravel()])
        v = v[np.isfinite(v)]
        if v.size:
            pad = max(pad_min, 0.1 * float(np.ptp(v)))
            lim(float(v.min()) - pad, float(v.max()) + pad)
    a.set_xlabel("x [m] (world)")
    a.set_ylabel("y [m] (world)")
    a.legend(handles=handles, loc="upper left", fontsize=8, ncol=2)
    verdict = f"fell at {summary['t_fell']:.2f} s" if summary.get("fell") else "stayed up"
    a.set_title(f"{summary['scenario']}: {verdict}, {summary['steps']} steps, "
                f"vx {summary['mean_velocity'][0]:.2f} m/s")
    t = log["t"]
    st = log["stance_plan"]
    T = np.where(st >= 0, log["T_step_plan"], np.nan)
    b.plot(t, T, color="k", lw=1.2, label="planned step duration T_s")
    for leg, col in ((0, _FOOT_R), (1, _FOOT_L)):
        b.fill_between(t, 0, 1, where=st == leg, color=col, alpha=0.25, transform=b.get_xaxis_transform(),
                       label=("right" if leg == 0 else "left") + " stance")
    for i, p in enumerate(pushes):
        b.axvspan(p["t"], p["t"] + p["duration"], color=_PUSH, alpha=0.35, lw=0, label="push" if i == 0 else None)
    b.set_xlabel("t [s]")
    b.set_ylabel("T_s [s]")
    b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
