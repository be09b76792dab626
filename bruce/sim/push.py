"""External pushes on a body of the robot (pure data and arithmetic; no simulator import, so the CLI stays light).

A push is horizontal, in the heading frame (the base's yaw), applied at the centre of mass of one link (MuJoCo's
``xfrc_applied`` acts at the body's COM). The links a push may hit (:data:`PUSH_BODIES`) map to the bodies of the
generated model (:func:`bruce.model.mjcf.build_mjcf` names each body after the joint that moves it: the thigh is the
``hip_pitch`` body, the shank the ``knee`` body, the foot the ``ankle`` body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PUSH_BODIES = {"torso": "base", "thigh_r": "hip_pitch_r", "thigh_l": "hip_pitch_l", "shank_r": "knee_r",
               "shank_l": "knee_l", "foot_r": "ankle_r", "foot_l": "ankle_l"}
"""Push target name -> MuJoCo body name of the generated model."""


@dataclass(frozen=True)
class Push:
    """An external force on link ``body`` (:data:`PUSH_BODIES`): at ``t`` [s] for ``duration`` [s], ``force`` [N]
    toward ``angle_deg`` in the heading frame (0 forward, 90 left, 180 backward, -90 right)."""

    t: float
    force: float
    angle_deg: float
    duration: float = 0.1
    body: str = "torso"


def push_bodies(pushes: tuple[Push, ...]) -> tuple[str, ...]:
    """The push targets of ``pushes``, each once, in first-appearance order (torso first when it is one)."""
    return tuple(dict.fromkeys(p.body for p in pushes))


def push_forces(pushes: tuple[Push, ...], targets: tuple[str, ...], t: float, yaw: float) -> np.ndarray:
    """``(len(targets), 3)`` world forces [N] at time ``t`` [s] on each target, for the heading ``yaw`` [rad].

    The arithmetic of one torso push is the one the driver always had (the figures of earlier runs stay valid)."""
    f = np.zeros((len(targets), 3))
    for p in pushes:
        if p.t <= t < p.t + p.duration:
            a = yaw + np.deg2rad(p.angle_deg)
            f[targets.index(p.body)] += p.force * np.array([np.cos(a), np.sin(a), 0.0])
    return f
