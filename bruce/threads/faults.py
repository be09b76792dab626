"""Fault injection into a component's outputs (tests and ``--corrupt PROC@T[:DUR]``): the records a component
publishes during a window get every float field set to NaN, as a numerically broken solver or estimator would.
The consumers must take their safe fallback and count it; nothing may propagate NaN to the actuators."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.threads.component import Component


class OutputCorruptor(Component):
    """Wraps ``inner``; between ``t`` and ``t + duration`` [s] its outputs are replaced by NaN-filled copies."""

    def __init__(self, inner: Component, windows: list[tuple[float, float]]) -> None:
        self.inner = inner
        self.windows = list(windows)
        self.name, self.inputs, self.outputs = inner.name, inner.inputs, inner.outputs
        self.trigger, self.rate_hz = inner.trigger, inner.rate_hz
        self.every, self.sync = inner.every, inner.sync
        self.corrupted_ticks = 0

    def warmup(self) -> None:
        self.inner.warmup()

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        out = self.inner.step(tick, t, inputs)
        if any(t0 <= t < t0 + d for t0, d in self.windows):
            self.corrupted_ticks += 1
            bad = {}
            for n, rec in out.items():
                c = rec.copy()
                for f in c.dtype.names:
                    if c.dtype[f].base.kind == "f":
                        c[f] = np.nan
                bad[n] = c
            return bad
        return out

    def safe_outputs(self, tick: int, t: float) -> dict[str, np.void]:
        return self.inner.safe_outputs(tick, t)
