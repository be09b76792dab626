"""``bruce log plot``: PNG plots of chosen fields of a recording over time (one panel per field)."""

from __future__ import annotations

import os

import numpy as np

from bruce.errors import UserError
from bruce.log.fields import Selection, select
from bruce.log.reader import Log

MAX_LEGEND = 12  # components listed in a panel's legend


def stamp_mask(sel: Selection) -> np.ndarray:
    """Samples that are on the run's stamp clock. In a lockstep run (records with ``tick`` >= 0, stamped with
    simulated time) a record with ``tick`` == -1 is stamped with real (monotonic) time (schema convention), e.g. the
    safe stop's last command: it is left out when its stamp lies outside the simulated span."""
    ch = sel.channel
    keep = np.ones(len(ch), dtype=bool)
    if "tick" not in (ch.schema.dtype.names or ()) or len(ch) == 0:
        return keep
    tick = ch.records["tick"]
    sim = tick >= 0
    if not sim.any():
        return keep
    lo, hi = ch.t_ns[sim].min(), ch.t_ns[sim].max()
    return sim | ((ch.t_ns >= lo) & (ch.t_ns <= hi))


def time_axis(sel: Selection, clock: str, t0: int) -> np.ndarray:
    """Seconds since ``t0`` (ns) of each message: ``clock`` "stamp" (writer's t_ns) or "log" (recorder clock)."""
    t = sel.channel.t_ns if clock == "stamp" else sel.channel.log_ns
    return (t - t0) / 1e9


def plot_fields(log: Log, specs: list[str], out: str, clock: str = "stamp", title: str | None = None) -> list[str]:
    """Write a PNG with one panel per field spec to ``out``; returns the labels plotted. UserError on bad input."""
    if not specs:
        raise UserError("no field to plot (give --field SEGMENT.FIELD, repeatable)")
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        raise UserError(f"{out}: directory {d} does not exist")
    sels = [select(log, s) for s in specs]
    empty = [s.spec for s in sels if len(s.channel) == 0]
    if empty:
        raise UserError(f"no message recorded for {', '.join(empty)}")
    masks = [stamp_mask(s) if clock == "stamp" else np.ones(len(s.channel), dtype=bool) for s in sels]
    t0 = min(int((s.channel.t_ns[m] if clock == "stamp" else s.channel.log_ns).min()) for s, m in zip(sels, masks))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(sels), 1, figsize=(9, 2.4 * len(sels) + 0.6), sharex=True, squeeze=False)
    labels: list[str] = []
    for ax, sel, m in zip(axes[:, 0], sels, masks):
        t = time_axis(sel, clock, t0)[m]
        y = sel.values()[m]
        names = sel.labels()
        for k in range(y.shape[1]):
            ax.plot(t, y[:, k], lw=1.0, label=names[k] if y.shape[1] <= MAX_LEGEND else None)
        labels += names
        ax.set_ylabel(f"{sel.channel.segment}.{sel.field}" + (f" [{sel.unit}]" if sel.unit else ""), fontsize=8)
        ax.grid(True, alpha=0.3)
        if 1 < y.shape[1] <= MAX_LEGEND:
            ax.legend(fontsize=7, loc="best", ncol=min(y.shape[1], 4))
    xlab = "writer time stamp t_ns" if clock == "stamp" else "recorder clock"
    axes[-1, 0].set_xlabel(f"t [s] ({xlab}, from the first sample)")
    fig.suptitle(title or os.path.basename(log.path), fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return labels
