"""Swing-leg inverse kinematics for the IK compensation of dissertation eq. 4.43.

The whole-body controller asks, for a swing leg, for the joint angles that put the ankle centre at a desired
position and the foot at a desired pitch and yaw (roll is not reachable with 5-DoF legs), all in the BASE frame, and
for the joint velocities that realise a desired ankle velocity and foot angular velocity relative to the base.

:class:`SwingLegIK` is the interface; :class:`PinocchioSwingIK` implements it with damped Newton steps on the
pinocchio model (5 x 5 task Jacobian: ankle linear rows + the foot frame's pitch and yaw rows), warm-started from
the given angles. A closed-form leg IK (``bruce.model.ik``) can replace it behind the same interface.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import pinocchio as pin
from numba import njit

from bruce.config import RobotConfig
from bruce.enums import LEGS
from bruce.model.ik import OK, LegIK, leg_ik
from bruce.model.ik import OK as _IK_OK
from bruce.model.kinematics import POINT_INDEX, kin_params, leg_fk_jac
from bruce.model.limits import limit_params
from bruce.model.pin_model import NQ, build_model

_ANKLE = POINT_INDEX["ankle"]


class SwingLegIK(Protocol):
    def solve(self, leg: int, p_ab: np.ndarray, R_bf: np.ndarray, theta0: np.ndarray,
              out: np.ndarray) -> bool:
        """Joint angles (5, DH) of leg ``leg`` (0 right, 1 left) into ``out`` with ankle centre ``p_ab`` (base
        frame) and foot orientation ``R_bf`` (base frame; pitch and yaw matched, roll free), starting from
        ``theta0``. Returns False (``out`` = best effort, finite) when not converged."""
        ...

    def velocity(self, leg: int, theta: np.ndarray, v_ab: np.ndarray, w_bf: np.ndarray, out: np.ndarray) -> bool:
        """Joint velocities (5) realising ankle velocity ``v_ab`` and foot angular velocity ``w_bf`` (both relative
        to the base, base axes; the foot-roll component of ``w_bf`` is ignored)."""
        ...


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
        self._kinp = kin_params(robot)
        self._limp = limit_params(robot)
        # what the whole-body controller's one-kernel joint references take of this IK
        # (bruce.control.wbc.kernels.joint_references): kinematic and limit parameters, joint box, damping
        self.kernel_args = (self._kinp, self._limp, self._lo, self._hi, self.damping)

    def references(self, leg: int, R_wb: np.ndarray, p_wb: np.ndarray, v_wb: np.ndarray, w_bb: np.ndarray,
                   p_ref: np.ndarray, v_ref: np.ndarray, yaw: float, yaw_rate: float, pitch: float,
                   theta: np.ndarray, dtheta: np.ndarray) -> bool:
        """World references -> joint references of swing leg ``leg`` in one numba call
        (:func:`swing_references`); same result as :meth:`solve` + :meth:`velocity` on the base-frame targets."""
        c = np.ascontiguousarray
        return bool(swing_references(leg, c(R_wb, dtype=float), c(p_wb, dtype=float), c(v_wb, dtype=float),
                                     c(w_bb, dtype=float), c(p_ref, dtype=float), c(v_ref, dtype=float),
                                     float(yaw), float(yaw_rate), float(pitch), self._kinp, self._limp, self._lo,
                                     self._hi, self.damping, theta, dtheta))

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


@njit(cache=True)
def swing_references(leg, R_wb, p_wb, v_wb, w_bb, p_ref, v_ref, yaw, yaw_rate, pitch, kin, lim, lo, hi,
                     damping, theta, dtheta):
    """The whole IK compensation of one swing leg in one kernel (:class:`ClosedFormSwingIK` semantics): targets
    from world references (ankle ``p_ref``/``v_ref``, foot ``yaw``/``yaw_rate``/``pitch``) and the base state,
    analytic IK of the ankle point, joint velocities from the 5x5 task Jacobian. Writes ``theta``/``dtheta`` (5)
    and returns True, or False (outputs untouched) if the target is unreachable or degenerate."""
    p_ab = np.empty(3)
    d = np.empty(3)
    for i in range(3):
        d[i] = p_ref[i] - p_wb[i]
    for i in range(3):
        p_ab[i] = R_wb[0, i] * d[0] + R_wb[1, i] * d[1] + R_wb[2, i] * d[2]
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    xw = np.array([cy * cp, sy * cp, -sp])                 # first column of Rz(yaw) Ry(pitch)
    x_dir = np.empty(3)
    for i in range(3):
        x_dir[i] = R_wb[0, i] * xw[0] + R_wb[1, i] * xw[1] + R_wb[2, i] * xw[2]
    th = np.empty(5)
    if leg_ik(p_ab, x_dir, kin, lim, leg, _ANKLE, False, th) != _IK_OK:
        return False
    for i in range(5):
        if not math.isfinite(th[i]):
            return False
        th[i] = min(max(th[i], lo[i]), hi[i])
    # velocities relative to the base, base axes
    for i in range(3):
        d[i] = v_ref[i] - v_wb[i]
    v_ab = np.empty(3)
    for i in range(3):
        v_ab[i] = R_wb[0, i] * d[0] + R_wb[1, i] * d[1] + R_wb[2, i] * d[2]
    v_ab[0] -= w_bb[1] * p_ab[2] - w_bb[2] * p_ab[1]
    v_ab[1] -= w_bb[2] * p_ab[0] - w_bb[0] * p_ab[2]
    v_ab[2] -= w_bb[0] * p_ab[1] - w_bb[1] * p_ab[0]
    w_bf = np.empty(3)
    for i in range(3):
        w_bf[i] = R_wb[2, i] * yaw_rate - w_bb[i]
    p = np.empty((4, 3))
    R = np.empty((3, 3))
    Jv = np.empty((4, 3, 5))
    Jw = np.empty((3, 5))
    leg_fk_jac(th, kin, leg, p, R, Jv, Jw)
    J = np.empty((5, 5))
    rhs = np.empty(5)
    for j in range(5):
        for i in range(3):
            J[i, j] = Jv[_ANKLE, i, j]
        for r in range(2):
            J[3 + r, j] = R[0, 1 + r] * Jw[0, j] + R[1, 1 + r] * Jw[1, j] + R[2, 1 + r] * Jw[2, j]
    for i in range(3):
        rhs[i] = v_ab[i]
    for r in range(2):
        rhs[3 + r] = R[0, 1 + r] * w_bf[0] + R[1, 1 + r] * w_bf[1] + R[2, 1 + r] * w_bf[2]
    M = J @ J.T
    for i in range(5):
        M[i, i] += damping
    dth = J.T @ np.linalg.solve(M, rhs)
    for i in range(5):
        if not math.isfinite(dth[i]):
            return False
    theta[:] = th
    dtheta[:] = dth
    return True
