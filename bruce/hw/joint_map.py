"""Joint (DH) space <-> actuator space for the driver, on 10-vectors (right leg first), with preallocated outputs.

A thin adapter over :mod:`bruce.model.actuator` (dissertation eqs. 2.114-2.119, the foundation's kernels), so the
driver never re-derives the transmission. Actuator order = ``robot.actuators.ids_right + ids_left``.
"""

from __future__ import annotations

import numpy as np

from bruce.model import actuator as am


class JointMap:
    """Positions [rad], velocities [rad/s], torques [N*m]. Every call returns a new array."""

    n = 10

    def joints_from_actuators(self, p: np.ndarray, v: np.ndarray, kappa: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, dq, tau = np.empty(10), np.empty(10), np.empty(10)
        am.joint_from_actuator_pos(np.ascontiguousarray(p, float), q)
        am.joint_from_actuator_vel(np.ascontiguousarray(v, float), dq)
        am.joint_from_actuator_torque(np.ascontiguousarray(kappa, float), tau)
        return q, dq, tau

    def actuator_pos(self, q: np.ndarray) -> np.ndarray:
        out = np.empty(10)
        am.actuator_from_joint_pos(np.ascontiguousarray(q, float), out)
        return out

    def actuator_vel(self, dq: np.ndarray) -> np.ndarray:
        out = np.empty(10)
        am.actuator_from_joint_vel(np.ascontiguousarray(dq, float), out)
        return out

    def actuator_torque(self, tau: np.ndarray) -> np.ndarray:
        out = np.empty(10)
        am.actuator_from_joint_torque(np.ascontiguousarray(tau, float), out)
        return out

    def joint_torque(self, kappa: np.ndarray) -> np.ndarray:
        out = np.empty(10)
        am.joint_from_actuator_torque(np.ascontiguousarray(kappa, float), out)
        return out
