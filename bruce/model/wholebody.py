"""Whole-body kinematics with the floating base (dissertation section 2.3.2, eqs. 2.120-2.145), numba.

Inputs: base orientation ``R_wb`` (3x3) and position ``p_wb`` [m] in world, generalised velocity ``v`` (16) in the
package's convention ``[v_b (3, base frame), w_bb (3, base frame), thetadot_r (5), thetadot_l (5)]`` (pinocchio's
free-flyer; the dissertation's eq. 2.120 orders the base part ``[w, v]`` instead, so its Jacobian blocks
``[-p^, I]`` appear here as ``[I, -p^]``), and DH angles ``theta`` (10, right leg first).

Outputs per leg (0 right, 1 left) and foot point (``toe, mid, heel, ankle``, :data:`bruce.model.kinematics.POINT_INDEX`):

- ``p`` (2,4,3): world positions ``p_wb + R_wb ^bp`` (2.121);
- ``J`` (2,4,3,16): world-frame linear velocity Jacobians, ``pdot = J v`` (2.125-2.126);
- ``Jdv`` (2,4,3): the drift ``Jdot v`` so that ``pdd = J vdot + Jdv`` (2.127-2.132), ``vdot`` being the time
  derivative of ``v`` as defined (base-frame components);
- ``R`` (2,3,3): foot orientations ``R_wb ^bR_f`` (2.133);
- ``Jw`` (2,3,16), ``Jdw`` (2,3): world-frame angular velocity Jacobians of the feet and their drift (2.134-2.143).
  The foot-frame versions of 2.144-2.145 are ``R[k].T @ Jw[k]`` (see :meth:`WholeBodyKinematics.Jw_foot`).

These are the same quantities :class:`bruce.model.dynamics.RobotDynamics` gets from pinocchio (for the contact
points and ankles), here in closed form for the estimator; ``tests/test_kinematics_wholebody.py`` checks them against
pinocchio.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bruce.config import RobotConfig
from bruce.model.kinematics import N_POINTS, kin_params, leg_fk_jac_dot

NV = 16


@njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def wholebody(R_wb, p_wb, v, theta, kin, p, J, Jdv, R, Jw, Jdw):
    """Fill the outputs described in the module docstring. Allocates only small per-leg scratch arrays."""
    pl = np.empty((N_POINTS, 3))
    Rl = np.empty((3, 3))
    Jvl = np.empty((N_POINTS, 3, 5))
    Jwl = np.empty((3, 5))
    dJvl = np.empty((N_POINTS, 3, 5))
    dJwl = np.empty((3, 5))
    wx, wy, wz = v[3], v[4], v[5]
    for k in range(2):
        th = theta[5 * k:5 * k + 5]
        td = v[6 + 5 * k:11 + 5 * k]
        leg_fk_jac_dot(th, td, kin, k, pl, Rl, Jvl, Jwl, dJvl, dJwl)
        c0 = 6 + 5 * k
        for i in range(N_POINTS):
            # body-frame relative velocity Jl thetadot and drift dJl thetadot
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            e0 = 0.0
            e1 = 0.0
            e2 = 0.0
            for j in range(5):
                r0 += Jvl[i, 0, j] * td[j]
                r1 += Jvl[i, 1, j] * td[j]
                r2 += Jvl[i, 2, j] * td[j]
                e0 += dJvl[i, 0, j] * td[j]
                e1 += dJvl[i, 1, j] * td[j]
                e2 += dJvl[i, 2, j] * td[j]
            px, py, pz = pl[i, 0], pl[i, 1], pl[i, 2]
            # u = v_b + w x p + Jl thetadot (base-frame point velocity)
            cx, cy, cz = _cross(wx, wy, wz, px, py, pz)
            u0, u1, u2 = v[0] + cx + r0, v[1] + cy + r1, v[2] + cz + r2
            # drift in base frame: w x u + w x (Jl thetadot) + dJl thetadot
            a0, a1, a2 = _cross(wx, wy, wz, u0, u1, u2)
            b0, b1, b2 = _cross(wx, wy, wz, r0, r1, r2)
            g = (a0 + b0 + e0, a1 + b1 + e1, a2 + b2 + e2)
            for r in range(3):
                p[k, i, r] = p_wb[r] + R_wb[r, 0] * px + R_wb[r, 1] * py + R_wb[r, 2] * pz
                Jdv[k, i, r] = R_wb[r, 0] * g[0] + R_wb[r, 1] * g[1] + R_wb[r, 2] * g[2]
                for c in range(NV):
                    J[k, i, r, c] = 0.0
                for c in range(3):
                    J[k, i, r, c] = R_wb[r, c]
                # (-R p^)[:, c] = R (e_c x p)
                J[k, i, r, 3] = R_wb[r, 2] * py - R_wb[r, 1] * pz
                J[k, i, r, 4] = R_wb[r, 0] * pz - R_wb[r, 2] * px
                J[k, i, r, 5] = R_wb[r, 1] * px - R_wb[r, 0] * py
                for j in range(5):
                    J[k, i, r, c0 + j] = R_wb[r, 0] * Jvl[i, 0, j] + R_wb[r, 1] * Jvl[i, 1, j] + R_wb[r, 2] * Jvl[i, 2, j]
        # orientation and angular terms
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for j in range(5):
            s0 += Jwl[0, j] * td[j]
            s1 += Jwl[1, j] * td[j]
            s2 += Jwl[2, j] * td[j]
            f0 += dJwl[0, j] * td[j]
            f1 += dJwl[1, j] * td[j]
            f2 += dJwl[2, j] * td[j]
        h0, h1, h2 = _cross(wx, wy, wz, s0, s1, s2)
        h = (h0 + f0, h1 + f1, h2 + f2)
        for r in range(3):
            for c in range(3):
                R[k, r, c] = R_wb[r, 0] * Rl[0, c] + R_wb[r, 1] * Rl[1, c] + R_wb[r, 2] * Rl[2, c]
            Jdw[k, r] = R_wb[r, 0] * h[0] + R_wb[r, 1] * h[1] + R_wb[r, 2] * h[2]
            for c in range(NV):
                Jw[k, r, c] = 0.0
            for c in range(3):
                Jw[k, r, 3 + c] = R_wb[r, c]
            for j in range(5):
                Jw[k, r, c0 + j] = R_wb[r, 0] * Jwl[0, j] + R_wb[r, 1] * Jwl[1, j] + R_wb[r, 2] * Jwl[2, j]


def rotation_from_quat_xyzw(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as (x, y, z, w) (pinocchio's order)."""
    x, y, z, w = qx, qy, qz, qw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class WholeBodyKinematics:
    """Preallocated outputs of :func:`wholebody` (attributes named as in the module docstring)."""

    def __init__(self, robot: RobotConfig):
        self.kin = kin_params(robot)
        self.p = np.zeros((2, N_POINTS, 3))
        self.J = np.zeros((2, N_POINTS, 3, NV))
        self.Jdv = np.zeros((2, N_POINTS, 3))
        self.R = np.zeros((2, 3, 3))
        self.Jw = np.zeros((2, 3, NV))
        self.Jdw = np.zeros((2, 3))

    def update(self, R_wb: np.ndarray, p_wb: np.ndarray, v: np.ndarray, theta: np.ndarray) -> None:
        """Recompute everything at base pose (``R_wb``, ``p_wb``), velocity ``v`` (16) and DH angles ``theta`` (10)."""
        # C-contiguous float64 inputs keep the one compiled specialisation (pinocchio's rotations are F-ordered)
        c = np.ascontiguousarray
        wholebody(c(R_wb, dtype=np.float64), c(p_wb, dtype=np.float64), c(v, dtype=np.float64),
                  c(theta, dtype=np.float64), self.kin, self.p, self.J, self.Jdv, self.R, self.Jw, self.Jdw)

    def update_q(self, q: np.ndarray, v: np.ndarray) -> None:
        """Same, from a pinocchio configuration ``q`` (17: position, quaternion x y z w, 10 angles)."""
        R = rotation_from_quat_xyzw(q[3], q[4], q[5], q[6])
        self.update(R, q[:3], v, q[7:])

    def Jw_foot(self, leg: int) -> np.ndarray:
        """Angular velocity Jacobian of foot ``leg`` in its own foot frame (eq. 2.144), a new 3x16 array."""
        return self.R[leg].T @ self.Jw[leg]

    def Jdw_foot(self, leg: int) -> np.ndarray:
        """Its drift in the foot frame (eq. 2.145), a new 3-vector."""
        return self.R[leg].T @ self.Jdw[leg]
