"""An external push on the torso (pure data; no simulator import, so the CLI stays light)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Push:
    """An external force on the torso: at ``t`` [s] for ``duration`` [s], ``force`` [N] toward ``angle_deg`` in the
    heading frame (0 forward, 90 left, 180 backward, -90 right)."""

    t: float
    force: float
    angle_deg: float
    duration: float = 0.1
