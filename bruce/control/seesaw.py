"""Kinematic seesaw balancing (dissertation section 2.3.3, eqs 2.146-2.151): keep the torso upright on a tilting
board with the leg IK alone, estimating the board orientation from the on-board IMU with a PID on SO(3).

Pure component (no I/O, no clock). Frames: world ``w`` (the estimator's), base ``b``, seesaw ``s`` (attached to the
board, ``R_s = I`` at the start, its translation disregarded as in the dissertation). Its origin is placed at the
midpoint of the feet (the dissertation puts it at the base, ``p_s = 0``: rotating the feet about the base moves them
~7 cm backwards under the torso at 10 deg of pitch, the CoM leaves the feet and BRUCE tips over its toes in MuJoCo). At :meth:`reset` the
feet are where the initial joint angles put them; their pose in the seesaw frame, ``^sT_f`` (2.148), is fixed from then
on (no slipping). Each tick (2.149-2.151)::

    e_k   = Log(R_b,k^T R_b^ref)                                  base orientation error (base axes)
    eps_k = eps_{k-1} + (K_p e_k - K_d w_b,k) dt                   integral state
    R_s,k = R_s,0 Exp(K_p e_k + K_i eps_k - K_d w_b,k)             estimated seesaw orientation
    ^bT_f = (T_b^ref)^-1 T_s,k ^sT_f                               feet in the reference base frame (2.147-2.148)

and the analytic IK (:mod:`bruce.model.ik`) turns ``^bT_f`` into the ten joint references, tracked by the joints' PD.
The PID is written in base axes; with the torso held near the reference the base and world axes differ only by the
residual error. Sign: with rigid legs the base ends up at ``R_b = R_s R_s,est^T R_b^ref``, so
``e = Log(R_b^T R_b^ref) ~ theta_s,est - theta_s`` and the estimate must move AGAINST ``e``: we use
``R_s,k = R_s,0 Exp(-(K_p e_k + K_i eps_k - K_d w_b,k))`` (the printed sign, with (2.149) as printed, is positive
feedback: the torso fell over backwards in 0.3 s in MuJoCo). The integral removes the steady error a pure P term
leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce import GRAVITY
from bruce.config import RobotConfig, dataclass_from_table, load_toml
from bruce.control.rotations import exp3, log3, rot_z, yaw_of


@dataclass(frozen=True)
class SeesawGains:
    """Diagonal PID gains of (2.150)-(2.151) (the same on the three axes) and the joint PD of the IK tracking."""

    kp: float                  # 1
    ki: float                  # 1/s
    kd: float                  # s
    joint_kp: float            # N m/rad
    joint_kd: float            # N m s/rad
    max_correction: float      # rad, bound of |Exp argument|
    gravity_ff: bool           # feed-forward of the weight on the joints (SeesawBalancer.gravity_torques)


SEESAW_RANGES = {"kp": (0.0, 100.0), "ki": (0.0, 1000.0), "kd": (0.0, 100.0), "joint_kp": (0.0, 5000.0),
                 "joint_kd": (0.0, 500.0), "max_correction": (0.0, 3.2)}


def load_seesaw_gains(path: str | None = None) -> SeesawGains:
    """``[seesaw]`` of ``config/demos.toml`` (or ``path``)."""
    return dataclass_from_table(SeesawGains, load_toml(path or "demos").get("seesaw"), "demos.toml [seesaw]",
                                SEESAW_RANGES)


class SeesawBalancer:
    """The kinematic balancer: :meth:`reset` once with the standing pose, then :meth:`step` every tick."""

    def __init__(self, robot: RobotConfig, gains: SeesawGains) -> None:
        from bruce.model.ik import LegIK

        self.robot = robot
        self.gains = gains
        self.ik = [LegIK(robot, leg, check_limits=True) for leg in "rl"]
        self.q_ref = np.zeros(10)
        self.R_s = np.eye(3)
        self.e = np.zeros(3)
        self.eps = np.zeros(3)
        self.R_b_ref = np.eye(3)
        self._p_s = np.zeros((2, 3))       # mid-foot points in the seesaw frame
        self._x_s = np.zeros((2, 3))       # foot x directions in the seesaw frame
        self.ik_failures = 0
        self.ready = False

    def reset(self, q_joints: np.ndarray, R_wb: np.ndarray) -> None:
        """Fix ``^sT_f`` from the current joint angles (DH, 10) and base orientation; the reference is the upright
        torso at the current heading; the seesaw frame starts aligned with the world."""
        from bruce.model.kinematics import fk

        self.R_b_ref = rot_z(yaw_of(np.asarray(R_wb, float)))
        R_wb = np.asarray(R_wb, float)
        for i, leg in enumerate("rl"):
            f = fk(self.robot, leg, np.asarray(q_joints, float)[5 * i:5 * i + 5])
            self._p_s[i] = R_wb @ f["mid"]                 # T_s,0 = I, p_b disregarded
            self._x_s[i] = R_wb @ f["R"][:, 0]
        self.q_ref[:] = q_joints
        self.R_s[:] = np.eye(3)
        self.e[:] = 0.0
        self.eps[:] = 0.0
        self.ready = True

    def step(self, dt: float, R_wb: np.ndarray, w_bb: np.ndarray) -> np.ndarray:
        """One tick: the estimated base orientation and base angular velocity (base axes) -> joint references (10,).
        A failed IK keeps the previous references (counted in ``ik_failures``)."""
        g = self.gains
        R_wb = np.asarray(R_wb, float)
        w = np.asarray(w_bb, float)
        self.e[:] = log3(R_wb.T @ self.R_b_ref)                         # (2.149)
        self.eps += (g.kp * self.e - g.kd * w) * dt                     # (2.151)
        a = -(g.kp * self.e + g.ki * self.eps - g.kd * w)               # (2.150), sign: see the module docstring
        n = float(np.linalg.norm(a))
        if n > g.max_correction:
            a *= g.max_correction / n
            self.eps *= g.max_correction / max(n, 1e-12)               # anti-windup
        self.R_s[:] = exp3(a)                                           # R_s,0 = I
        Rt = self.R_b_ref.T @ self.R_s
        c = self._p_s.mean(axis=0)                   # the seesaw frame's origin: the feet midpoint (see docstring)
        for i in range(2):
            p_b = self.R_b_ref.T @ (c + self.R_s @ (self._p_s[i] - c))
            x_b = Rt @ self._x_s[i]
            ik = self.ik[i]
            if ik.solve_status(p_b, x_b, 1) == 0:
                self.q_ref[5 * i:5 * i + 5] = ik.theta
            else:
                self.ik_failures += 1
        return self.q_ref

    def gravity_torques(self, q_joints: np.ndarray, R_wb: np.ndarray) -> np.ndarray:
        """Feed-forward joint torques (10,) holding the robot's weight, shared equally by the two mid-foot points:
        ``tau_leg = -J_mid^T f`` with the ground force ``f = R_wb^T [0, 0, m g / 2]`` (base frame) on each foot (the
        legs' own weight and moments at the feet neglected). Makes the PD-tracked legs closer to the kinematic
        model the balancer assumes (less sag)."""
        from bruce.model.kinematics import LegKinematics

        if not hasattr(self, "_lk"):
            self._lk = [LegKinematics(self.robot, leg) for leg in "rl"]
        f = np.asarray(R_wb, float).T @ np.array([0.0, 0.0, 0.5 * GRAVITY * self.robot.mass_total])
        tau = np.zeros(10)
        for i in range(2):
            lk = self._lk[i]
            lk.update(np.asarray(q_joints, float)[5 * i:5 * i + 5])
            tau[5 * i:5 * i + 5] = -lk.Jv[1].T @ f
        return tau

    def seesaw_angle(self) -> float:
        """Estimated seesaw pitch [rad] (rotation about the world y axis)."""
        return float(np.arctan2(self.R_s[0, 2], self.R_s[2, 2]))
