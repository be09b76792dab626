"""The joint command the whole-body controller produces (DH joint space, 10 joints, right leg first)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bruce.shm.schemas import CommandMode  # the one numbering, shared with the drivers and command_joints

MODE_DAMPING = int(CommandMode.DAMPING)
"""Joint damping only (``tau = -kd dq`` in the actuator)."""
MODE_TORQUE = int(CommandMode.TORQUE)
"""Feed-forward torque only."""
MODE_PD = int(CommandMode.PD_TORQUE)
"""``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` evaluated by the actuator at 2 kHz (BEAR "force" mode)."""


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
class JointCommand:
    """One command for the actuators. Arrays are owned by the controller and overwritten next tick.

    ``tau_ff`` [N m], ``q_ref`` [rad], ``dq_ref`` [rad/s], ``kp`` [N m/rad], ``kd`` [N m s/rad] per joint;
    ``mode`` one of :data:`MODE_DAMPING`, :data:`MODE_TORQUE`, :data:`MODE_PD`; ``t`` the state time it was computed
    for [s]. ``qdd`` (16) and ``forces`` (4x3, world, toe_r/heel_r/toe_l/heel_l) are the QP solution, for logging.
    """

    t: float = 0.0
    mode: int = MODE_DAMPING
    tau_ff: np.ndarray = field(default_factory=lambda: np.zeros(10))
    q_ref: np.ndarray = field(default_factory=lambda: np.zeros(10))
    dq_ref: np.ndarray = field(default_factory=lambda: np.zeros(10))
    kp: np.ndarray = field(default_factory=lambda: np.zeros(10))
    kd: np.ndarray = field(default_factory=lambda: np.zeros(10))
    qdd: np.ndarray = field(default_factory=lambda: np.zeros(16))
    forces: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))
    status: WbcStatus = field(default_factory=WbcStatus)
