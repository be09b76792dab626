"""Which components make up the stack, in pipeline order (shared by every runner)."""

from __future__ import annotations

from bruce.config import RobotConfig
from bruce.threads.component import Component

PIPELINE = ("estimation", "high_level", "low_level")
"""Control components after the driver, in the order a tick flows through them."""


def make_component(name: str, robot: RobotConfig, gait: str = "walk", deadline_s: float = 0.010,
                   corrupt: list[tuple[float, float]] | None = None) -> Component:
    """Build one control component by name (imports lazily: each process loads only what it runs).
    ``corrupt``: windows ``(t, duration)`` in which its outputs are NaN (fault injection)."""
    if corrupt:
        from bruce.threads.faults import OutputCorruptor

        return OutputCorruptor(make_component(name, robot, gait, deadline_s), corrupt)
    if name == "estimation":
        from bruce.threads.estimation import EstimationComponent

        return EstimationComponent(robot, gait)
    if name == "high_level":
        from bruce.threads.high_level import HighLevelComponent

        return HighLevelComponent(robot, gait)
    if name == "low_level":
        from bruce.threads.low_level import LowLevelComponent

        return LowLevelComponent(robot, deadline_s)
    raise ValueError(f"unknown component {name!r} (known: {', '.join(PIPELINE)})")
