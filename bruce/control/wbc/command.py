"""What the whole-body controller produces: the one joint-command type (:mod:`bruce.control.joint_command`, DH
joint space, 10 joints, right leg first) extended by the QP solution and the controller's health."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bruce.control.joint_command import MODE_DAMPING, MODE_PD, MODE_TORQUE, JointCommand

__all__ = ["JointCommand", "MODE_DAMPING", "MODE_PD", "MODE_TORQUE", "WbcCommand", "WbcStatus"]


@dataclass
class WbcStatus:
    """Health of the last tick and counters since construction."""

    solver_ok: bool = True
    solver_status: str = ""
    solver_iterations: int = 0
    fallback: bool = False             # this tick's command is the fallback (solver failure or safety stop)
    safety_stop: bool = False          # latched safety damping (tilt or lost contact); reset() clears it
    safety_reason: str = ""
    saturated: int = 0                 # actuators clamped this tick (current/torque limit, actuator space)
    ticks: int = 0
    solver_failures: int = 0
    fallback_ticks: int = 0
    saturation_ticks: int = 0          # ticks with at least one clamped joint
    saturated_joints: int = 0          # actuator-ticks clamped in total


@dataclass
class WbcCommand(JointCommand):
    """The whole-body controller's output: the one :class:`~bruce.control.joint_command.JointCommand` (what goes to
    the actuators; arrays owned by the controller and overwritten next tick) plus the QP solution for logging:
    ``qdd`` (16) and ``forces`` (4x3, world, toe_r/heel_r/toe_l/heel_l), and the controller's ``status``."""

    qdd: np.ndarray = field(default_factory=lambda: np.zeros(16))
    forces: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    status: WbcStatus = field(default_factory=WbcStatus)
