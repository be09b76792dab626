"""``bruce campaign plot``: the survival map of a campaign's results table.

Panel 1 (polar): push angle [deg, heading frame, 0 forward, 90 left] vs push force [N], green survived, red fell,
grey failed/lost. Panel 2: the same runs by gait phase at the push (fraction of the step elapsed; right/left stance)
vs push angle, with the survival rate per phase bin. Panel 3, when a velocity was sampled: commanded vs measured mean
velocity.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.errors import UserError

COLORS = {"survived": "tab:green", "fell": "tab:red", "failed": "0.6"}
PHASE_BINS = 5


def _outcome(r: dict[str, Any]) -> str:
    if r.get("status") != "ok":
        return "failed"
    return "survived" if r.get("survived") else "fell"


def plot_campaign(table: Any, path: str, name: str = "") -> None:
    """Write the survival map of a results table (pyarrow) to ``path`` (``name``: the campaign's, for the title)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table.to_pylist()
    if not rows:
        raise UserError("the results table has no rows")
    cols = set(table.column_names)
    angle_col = "in.push_angle" if "in.push_angle" in cols else "sim.pushes.0.angle"
    force_col = "in.push_force" if "in.push_force" in cols else "sim.pushes.0.force"
    pushed = [r for r in rows if r.get(angle_col) is not None and r.get(force_col) is not None]
    vel = [k for k in ("vx", "vy", "yaw_rate") if f"in.{k}" in cols
           and len({r[f"in.{k}"] for r in rows}) > 1]
    n = 2 + bool(vel)
    fig = plt.figure(figsize=(5.2 * n, 5.0))
    ok = [r for r in rows if r.get("status") == "ok"]
    surv = sum(1 for r in ok if r.get("survived"))
    scen = rows[0].get("sim.scenario", "")
    fig.suptitle(f"campaign {name} (scenario {scen}): {len(rows)} runs, survived {surv}/{len(ok)} completed")

    ax = fig.add_subplot(1, n, 1, projection="polar")
    if pushed:
        for o, c in COLORS.items():
            sel = [r for r in pushed if _outcome(r) == o]
            if sel:
                ax.scatter(np.deg2rad([r[angle_col] for r in sel]), [r[force_col] for r in sel], s=18, c=c,
                           label=f"{o} ({len(sel)})", alpha=0.8, edgecolors="none")
        fmax = max(r[force_col] for r in pushed)
        ax.set_rlim(0, 1.1 * fmax if fmax > 0 else 1.0)
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
    ax.set_title("push angle [deg] vs force [N]", fontsize=10)

    bx = fig.add_subplot(1, n, 2)
    phased = [r for r in pushed if r.get("phase.0.fraction") is not None]
    for o, c in COLORS.items():
        for stance, marker in ((0, "o"), (1, "s"), (-1, "^")):
            sel = [r for r in phased if _outcome(r) == o and r.get("phase.0.stance") == stance]
            if sel:
                bx.scatter([r["phase.0.fraction"] for r in sel], [r[angle_col] for r in sel], s=18, c=c,
                           marker=marker, alpha=0.8, edgecolors="none")
    edges = np.linspace(0.0, 1.0, PHASE_BINS + 1)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [r for r in phased if r.get("status") == "ok" and lo <= r["phase.0.fraction"] <= hi]
        if sel:
            rate = sum(1 for r in sel if r["survived"]) / len(sel)
            bx.text(0.5 * (lo + hi), 1.02, f"{100 * rate:.0f} %", transform=bx.get_xaxis_transform(),
                    ha="center", fontsize=8)
    bx.set_xlim(0, 1)
    bx.set_xlabel("gait phase at the push [step fraction]\n(o right stance, s left stance, ^ double support)")
    bx.set_ylabel("push angle [deg]")
    bx.set_title("survival by gait phase (rate per bin above)", fontsize=10, pad=16)

    if vel:
        cx = fig.add_subplot(1, n, 3)
        for j, k in enumerate(("vx", "vy", "yaw_rate")):
            if k not in vel:
                continue
            sel = [r for r in ok if r.get(f"in.{k}") is not None]
            cx.scatter([r[f"in.{k}"] for r in sel], [r[f"sim.mean_velocity.{j}"] for r in sel], s=14, label=k)
        lim = cx.get_xlim()
        cx.plot(lim, lim, "k--", lw=0.8)
        cx.set_xlabel("commanded")
        cx.set_ylabel("measured mean (m/s, rad/s)")
        cx.legend(fontsize=8)
        cx.set_title("velocity tracking", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
