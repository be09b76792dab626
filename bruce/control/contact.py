"""Foot-switch debouncing and the contact/phase bookkeeping shared by the estimator and the controller."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Phase(IntEnum):
    """Gait phase as the planner publishes it (vendor numbering 0..2, plus flight)."""

    DOUBLE = 0
    RIGHT_STANCE = 1
    LEFT_STANCE = 2
    FLIGHT = 3


def stance_legs(phase: int) -> tuple[bool, bool]:
    """``(right_in_stance, left_in_stance)`` for a phase."""
    p = Phase(int(phase))
    return (p in (Phase.DOUBLE, Phase.RIGHT_STANCE), p in (Phase.DOUBLE, Phase.LEFT_STANCE))


class Debouncer:
    """Per-switch debouncing: a reading must differ from the current state for ``n`` consecutive ticks to flip it.

    ``n <= 1`` passes readings through.
    """

    def __init__(self, count: int, n: int):
        self.n = max(1, int(n))
        self.state = np.zeros(count, dtype=bool)
        self._streak = np.zeros(count, dtype=np.int64)
        self._started = False

    def update(self, raw: np.ndarray) -> np.ndarray:
        """Feed one reading (bool array); returns the debounced state (owned array)."""
        raw = np.asarray(raw, dtype=bool)
        if not self._started:
            self.state[:] = raw
            self._started = True
            return self.state
        differ = raw != self.state
        self._streak[differ] += 1
        self._streak[~differ] = 0
        flip = self._streak >= self.n
        self.state[flip] = raw[flip]
        self._streak[flip] = 0
        return self.state
