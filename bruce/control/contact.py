"""Gait phases and their stance legs, shared by the estimator and the controller."""

from __future__ import annotations

from bruce.enums import Phase


def stance_legs(phase: int) -> tuple[bool, bool]:
    """``(right_in_stance, left_in_stance)`` for a phase."""
    p = Phase(int(phase))
    return (p in (Phase.DOUBLE, Phase.RIGHT_STANCE), p in (Phase.DOUBLE, Phase.LEFT_STANCE))
