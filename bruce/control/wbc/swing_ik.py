"""Swing-leg inverse kinematics for the IK compensation of dissertation eq. 4.43.

The whole-body controller asks, for a swing leg, for the joint angles that put the ankle centre at a desired
position and the foot at a desired pitch and yaw (roll is not reachable with 5-DoF legs), all in the BASE frame, and
for the joint velocities that realise a desired ankle velocity and foot angular velocity relative to the base.

:class:`SwingLegIK` is the interface; :class:`PinocchioSwingIK` implements it with damped Newton steps on the
pinocchio model (5 x 5 task Jacobian: ankle linear rows + the foot frame's pitch and yaw rows), warm-started from
the given angles. A closed-form leg IK (``bruce.model.ik``) can replace it behind the same interface.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin

from bruce.config import LEGS, RobotConfig
from bruce.model.pin_model import NQ, build_model


class SwingLegIK(Protocol):
    def solve(self, leg: int, p_ab: np.ndarray, R_bf: np.ndarray, theta0: np.ndarray,
              out: np.ndarray) -> bool:
        """Joint angles (5, DH) of leg ``leg`` (0 right, 1 left) into ``out`` with ankle centre ``p_ab`` (base
        frame) and foot orientation ``R_bf`` (base frame; pitch and yaw matched, roll free), starting from
        ``theta0``. Returns False (``out`` = best effort, finite) when not converged."""

    def velocity(self, leg: int, theta: np.ndarray, v_ab: np.ndarray, w_bf: np.ndarray, out: np.ndarray) -> bool:
        """Joint velocities (5) realising ankle velocity ``v_ab`` and foot angular velocity ``w_bf`` (both relative
        to the base, base axes; the foot-roll component of ``w_bf`` is ignored)."""


class PinocchioSwingIK:
    """Damped Newton IK on the pinocchio model with the base fixed at the origin (see the module docstring)."""

    def __init__(self, robot: RobotConfig, iterations: int = 3, damping: float = 1e-6, tol: float = 1e-6):
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.iterations = iterations
        self.damping = damping
        self.tol = tol
        self._fid = [self.model.getFrameId(f"ankle_{leg}") for leg in LEGS]
        self._lo = np.asarray(robot.joints.lower, float)
        self._hi = np.asarray(robot.joints.upper, float)
        self._q = np.zeros(NQ)
        self._q[6] = 1.0
        self._q[7:12] = robot.joints.stand
        self._q[12:17] = robot.joints.stand
        self._J = np.zeros((5, 5))
        self._e = np.zeros(5)

    def _jacobian(self, leg: int, theta: np.ndarray) -> np.ndarray:
        """Task Jacobian (5x5) and the current ankle pose; returns the foot rotation in the base frame."""
        m, d = self.model, self.data
        a = 7 + 5 * leg
        self._q[a:a + 5] = theta
        pin.computeJointJacobians(m, d, self._q)
        pin.updateFramePlacements(m, d)
        fid = self._fid[leg]
        J = pin.getFrameJacobian(m, d, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, 6 + 5 * leg:11 + 5 * leg]
        R = d.oMf[fid].rotation
        self._J[:3] = J[:3]
        self._J[3:] = (R.T @ J[3:])[1:3]
        return R

    def _step(self, rhs: np.ndarray) -> np.ndarray:
        J = self._J
        return J.T @ np.linalg.solve(J @ J.T + self.damping * np.eye(5), rhs)

    def solve(self, leg: int, p_ab: np.ndarray, R_bf: np.ndarray, theta0: np.ndarray, out: np.ndarray) -> bool:
        th = np.clip(np.asarray(theta0, float), self._lo, self._hi)
        ok = False
        for _ in range(self.iterations):
            R = self._jacobian(leg, th)
            p = self.data.oMf[self._fid[leg]].translation
            self._e[:3] = p_ab - p
            self._e[3:] = pin.log3(R.T @ R_bf)[1:3]
            if np.max(np.abs(self._e)) < self.tol:
                ok = True
                break
            th = np.clip(th + self._step(self._e), self._lo, self._hi)
        if not ok:
            R = self._jacobian(leg, th)
            self._e[:3] = p_ab - self.data.oMf[self._fid[leg]].translation
            self._e[3:] = pin.log3(R.T @ R_bf)[1:3]
            ok = bool(np.max(np.abs(self._e)) < 1e-3)
        if not np.all(np.isfinite(th)):
            th = np.clip(np.asarray(theta0, float), self._lo, self._hi)
            ok = False
        out[:] = th
        return ok

    def velocity(self, leg: int, theta: np.ndarray, v_ab: np.ndarray, w_bf: np.ndarray, out: np.ndarray) -> bool:
        R = self._jacobian(leg, np.asarray(theta, float))
        rhs = np.empty(5)
        rhs[:3] = v_ab
        rhs[3:] = (R.T @ w_bf)[1:3]
        dth = self._step(rhs)
        if not np.all(np.isfinite(dth)):
            out[:] = 0.0
            return False
        out[:] = dth
        return True


class ClosedFormSwingIK:
    """The analytic leg IK of :mod:`bruce.model.ik` (ankle point, foot x direction) and the closed-form Jacobians of
    :mod:`bruce.model.kinematics` for the velocities. Solutions are clipped to the joint limits; an unreachable or
    degenerate target returns False."""

    def __init__(self, robot: RobotConfig, damping: float = 1e-6):
        from bruce.model.ik import OK, LegIK
        from bruce.model.kinematics import POINT_INDEX, LegKinematics

        self._ok = OK
        self._ik = [LegIK(robot, leg, check_limits=False) for leg in LEGS]
        self._kin = [LegKinematics(robot, leg) for leg in LEGS]
        self._ankle = POINT_INDEX["ankle"]
        self._lo = np.asarray(robot.joints.lower, float)
        self._hi = np.asarray(robot.joints.upper, float)
        self.damping = damping
        self._J = np.zeros((5, 5))
        self._p = np.zeros(3)
        self._x = np.zeros(3)

    def solve(self, leg: int, p_ab: np.ndarray, R_bf: np.ndarray, theta0: np.ndarray, out: np.ndarray) -> bool:
        self._p[:] = p_ab
        self._x[:] = R_bf[:, 0]
        ik = self._ik[leg]
        st = ik.solve_status(self._p, self._x, self._ankle)
        if st != self._ok or not np.all(np.isfinite(ik.theta)):
            out[:] = np.clip(theta0, self._lo, self._hi)
            return False
        np.clip(ik.theta, self._lo, self._hi, out=out)
        return True

    def velocity(self, leg: int, theta: np.ndarray, v_ab: np.ndarray, w_bf: np.ndarray, out: np.ndarray) -> bool:
        k = self._kin[leg]
        k.update(np.ascontiguousarray(theta, dtype=np.float64))
        J = self._J
        J[:3] = k.Jv[self._ankle]
        J[3:] = (k.R.T @ k.Jw)[1:3]
        rhs = np.empty(5)
        rhs[:3] = v_ab
        rhs[3:] = (k.R.T @ w_bf)[1:3]
        dth = J.T @ np.linalg.solve(J @ J.T + self.damping * np.eye(5), rhs)
        if not np.all(np.isfinite(dth)):
            out[:] = 0.0
            return False
        out[:] = dth
        return True
