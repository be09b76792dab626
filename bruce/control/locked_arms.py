"""The controllers' locked arms (issue 25, ``[arms] model = "bodies"``: :func:`bruce.model.pin_model.locked_arms_model`)
moved to an arm posture in place, so that the 16-joint model's inertia is that of the arms' pose. The low level
follows the arm swing with it (:mod:`bruce.threads.low_level`); quasi-static: the arms' velocity is not in the model.
Kept apart from :mod:`bruce.control.arm_swing` so that the arms process does not import pinocchio. Frames: base
frame b; units SI.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.config import RobotConfig
from bruce.model.arms import ArmsConfig, arm_frames, torso_inertia


class LockedArms:
    """The base body of a locked-arms pinocchio model (torso + the six arm links) at an arm posture, in place.

    :func:`bruce.model.pin_model.set_arm_posture` does the same from the config (~3.5 ms a call: it parses the
    arms); this keeps the torso and the links' constants and sums them with stacked arrays, for a caller that moves
    the arms every tick. Updates only when the posture moved by more than ``tol`` [rad] since the last one written
    (deterministic: the same postures give the same updates)."""

    def __init__(self, robot: RobotConfig, arms: ArmsConfig, tol: float) -> None:
        self.arms = arms
        self.torso = torso_inertia(robot, arms)
        self.tol = tol
        self.m = np.array([j.inertia.mass for j in arms.joints])
        self.c = np.array([j.inertia.com for j in arms.joints])             # (6, 3) COM in the link frame
        self.I = np.array([j.inertia.inertia for j in arms.joints])         # (6, 3, 3) about the COM, link frame
        self.mass = float(self.torso.mass + self.m.sum())
        self.q: np.ndarray | None = None                                    # posture last written
        self.updates = 0

    def inertia(self, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``(mass, com, inertia about the com)`` of torso + arms at ``q`` (6 rad), base frame."""
        fr = arm_frames(self.arms, q)
        R = np.array([f[0] for f in fr])
        c = np.array([f[1] for f in fr]) + np.einsum("kij,kj->ki", R, self.c)       # link COMs, base frame
        I = np.einsum("kij,kjl,kml->kim", R, self.I, R)                               # R I R^T
        t = self.torso
        com = (t.mass * t.com + self.m @ c) / self.mass
        d = c - com
        dt = t.com - com
        shift = self.m[:, None, None] * (np.einsum("ki,ki->k", d, d)[:, None, None] * np.eye(3)
                                         - np.einsum("ki,kj->kij", d, d))
        whole = (t.inertia + t.mass * (float(dt @ dt) * np.eye(3) - np.outer(dt, dt)) + I.sum(0) + shift.sum(0))
        return self.mass, com, 0.5 * (whole + whole.T)

    def apply(self, model: pin.Model, q: np.ndarray) -> bool:
        """Write the base body's inertia of ``model`` for posture ``q`` unless it is within ``tol`` of the last one
        written; returns whether it wrote."""
        if self.q is not None and float(np.max(np.abs(q - self.q))) <= self.tol:
            return False
        m, com, inertia = self.inertia(q)
        model.inertias[1] = pin.Inertia(m, com, inertia)
        self.q = np.array(q, float)
        self.updates += 1
        return True
