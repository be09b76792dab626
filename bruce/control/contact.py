"""Gait phases and their stance legs, shared by the estimator and the controller."""

from __future__ import annotations

from enum import IntEnum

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
