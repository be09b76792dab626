"""Model terms of the floating-base dynamics for the whole-body controller and the estimator.

:class:`RobotDynamics` wraps the pinocchio model of :mod:`bruce.model.pin_model` with preallocated output arrays.
One :meth:`RobotDynamics.update` call computes everything the controller needs for one tick (point terms from
pinocchio frames by default, or from the closed-form whole-body kinematics with ``points="closed_form"``):

- ``H`` (16x16) joint-space inertia matrix, ``Cv_G`` (16) = C(q, v) v + G(q) (pinocchio's ``nle``);
- ``A_G`` (6x16) centroidal momentum matrix and ``A_G_dot_v`` (6) = A_G_dot v, rows ``[linear (3); angular (3)]``
  (pinocchio's order: linear momentum, then angular momentum about the CoM, both in world axes);
- ``p_com``, ``v_com`` (3) CoM position / velocity in world;
- ``p_c`` (4x3), ``J_c`` (4x3x16), ``Jdv_c`` (4x3): the contact points ``toe_r, heel_r, toe_l, heel_l``
  (:data:`bruce.model.structure.CONTACT_POINTS` order): world position, world-frame linear-velocity Jacobian and
  the drift ``J_dot v`` (classical acceleration at zero joint acceleration), so ``pdd = J qdd + Jdv``;
- ``p_a`` (2x3), ``J_a`` (2x3x16), ``Jdv_a`` (2x3): ankle joint centres (right, left), same meaning;
- ``R_f`` (2x3x3), ``J_w_f`` (2x3x16), ``Jdw_f`` (2x3): foot-frame orientations in world, world-frame angular
  velocity Jacobians and their drift (``wd = J_w qdd + Jdw``), right then left.

Velocity convention: ``v = [v_b (3, base frame), w_bb (3, base frame), thetadot (10)]`` (package docstring); every
Jacobian here maps THIS v. Configuration ``q = [p_wb, quat_wb (x, y, z, w), theta (10)]``.

Attribute arrays are owned by the object and overwritten by the next :meth:`update`; copy them to keep values.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.config import LEGS, RobotConfig
from bruce.model.pin_model import NQ, NV, build_model
from bruce.model.kinematics import POINT_INDEX
from bruce.model.structure import CONTACT_POINTS
from bruce.model.wholebody import WholeBodyKinematics, rotation_from_quat_xyzw

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

class RobotDynamics:
    """Preallocated pinocchio wrapper; see the module docstring for the outputs and their frames."""

    nq = NQ
    nv = NV

    def __init__(self, robot: RobotConfig, points: str = "pinocchio"):
        """``points`` selects the source of the point/foot terms: ``"pinocchio"`` (frame Jacobians and classical
        accelerations; the independent reference, ~36 us per update) or ``"closed_form"`` (the numba whole-body
        kinematics of :mod:`bruce.model.wholebody`, ~24 us; what the whole-body controller uses). H, C v + G,
        A_G, A_G_dot v and the CoM always come from pinocchio. Both are checked against MuJoCo in
        ``tests/test_dynamics.py``."""
        if points not in ("pinocchio", "closed_form"):
            raise ValueError(f"points must be 'pinocchio' or 'closed_form', got {points!r}")
        self.points = points
        self.robot = robot
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.mass = float(pin.computeTotalMass(self.model))
        self.gravity = 9.81
        self.contact_names = tuple(f"{p}_{leg}" for p, leg in CONTACT_POINTS)
        self._c_rows = [(LEGS.index(leg), POINT_INDEX[p]) for p, leg in CONTACT_POINTS]
        self._wb = WholeBodyKinematics(robot)
        self._fid_c = [self.model.getFrameId(n) for n in self.contact_names]
        self._fid_a = [self.model.getFrameId(f"ankle_{leg}") for leg in LEGS]
        self._fid_m = [self.model.getFrameId(f"mid_{leg}") for leg in LEGS]
        self._zero_v = np.zeros(NV)
        self.q = np.zeros(NQ)
        self.q[6] = 1.0
        self.v = np.zeros(NV)
        self.H = np.zeros((NV, NV))
        self.Cv_G = np.zeros(NV)
        self.A_G = np.zeros((6, NV))
        self.A_G_dot_v = np.zeros(6)
        self.p_com = np.zeros(3)
        self.v_com = np.zeros(3)
        self.p_wb = np.zeros(3)
        self.R_wb = np.eye(3)
        self.p_c = np.zeros((4, 3))
        self.J_c = np.zeros((4, 3, NV))
        self.Jdv_c = np.zeros((4, 3))
        self.p_a = np.zeros((2, 3))
        self.J_a = np.zeros((2, 3, NV))
        self.Jdv_a = np.zeros((2, 3))
        self.p_m = np.zeros((2, 3))
        self.R_f = np.zeros((2, 3, 3))
        self.J_w_f = np.zeros((2, 3, NV))
        self.Jdw_f = np.zeros((2, 3))

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Compute all model terms at configuration ``q`` (17) and velocity ``v`` (16) (pinocchio convention)."""
        if self.points == "closed_form":
            self._update_closed_form(q, v)
        else:
            self._update_pinocchio(q, v)

    def _update_pinocchio(self, q: np.ndarray, v: np.ndarray) -> None:
        m, d = self.model, self.data
        self.q[:] = q
        self.v[:] = v
        # computeAllTerms: M (symmetric in pinocchio 4), nle, joint Jacobians, com/vcom, Ag (ccrba), and the
        # kinematics with zero acceleration, so classical frame accelerations are the J_dot v drifts.
        pin.computeAllTerms(m, d, self.q, self.v)
        self.H[:] = d.M
        self.Cv_G[:] = d.nle
        self.A_G[:] = d.Ag
        self.p_com[:] = d.com[0]
        self.v_com[:] = d.vcom[0]
        self.p_wb[:] = d.oMi[1].translation
        self.R_wb[:] = d.oMi[1].rotation
        pin.updateFramePlacements(m, d)
        for i, fid in enumerate(self._fid_c):
            self.p_c[i] = d.oMf[fid].translation
            self.J_c[i] = pin.getFrameJacobian(m, d, fid, _LWA)[:3]
            self.Jdv_c[i] = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).linear
        for i, fid in enumerate(self._fid_a):
            self.p_a[i] = d.oMf[fid].translation
            self.R_f[i] = d.oMf[fid].rotation
            J = pin.getFrameJacobian(m, d, fid, _LWA)
            self.J_a[i] = J[:3]
            self.J_w_f[i] = J[3:]
            acc = pin.getFrameClassicalAcceleration(m, d, fid, _LWA)
            self.Jdv_a[i] = acc.linear
            self.Jdw_f[i] = acc.angular
            self.p_m[i] = d.oMf[self._fid_m[i]].translation
        # A_G_dot v = dh_G/dt at zero acceleration (last: it overwrites the kinematics' accelerations).
        pin.computeCentroidalMomentumTimeVariation(m, d, self.q, self.v, self._zero_v)
        self.A_G_dot_v[:3] = d.dhg.linear
        self.A_G_dot_v[3:] = d.dhg.angular

    def _update_closed_form(self, q: np.ndarray, v: np.ndarray) -> None:
        """pinocchio for H (crba), C v + G (nonLinearEffects), A_G, A_G_dot and the CoM (dccrba); the closed-form
        whole-body kinematics (:mod:`bruce.model.wholebody`, numba) for the point and foot terms. pinocchio's frame
        placements (``data.oMf``) are NOT updated on this path."""
        m, d = self.model, self.data
        self.q[:] = q
        self.v[:] = v
        self.H[:] = pin.crba(m, d, self.q)               # symmetric copy in pinocchio 4
        self.Cv_G[:] = pin.nonLinearEffects(m, d, self.q, self.v)
        pin.computeCentroidalMapTimeVariation(m, d, self.q, self.v)
        self.A_G[:] = d.Ag
        np.matmul(d.dAg, self.v, out=self.A_G_dot_v)
        self.p_com[:] = d.com[0]
        np.matmul(self.A_G[:3], self.v, out=self.v_com)
        self.v_com /= self.mass
        self.p_wb[:] = self.q[:3]
        self.R_wb[:] = rotation_from_quat_xyzw(self.q[3], self.q[4], self.q[5], self.q[6])
        wb = self._wb
        wb.update(self.R_wb, self.p_wb, self.v, self.q[7:])
        for i, (leg, k) in enumerate(self._c_rows):
            self.p_c[i] = wb.p[leg, k]
            self.J_c[i] = wb.J[leg, k]
            self.Jdv_c[i] = wb.Jdv[leg, k]
        a, mid = POINT_INDEX["ankle"], POINT_INDEX["mid"]
        self.p_a[:] = wb.p[:, a]
        self.J_a[:] = wb.J[:, a]
        self.Jdv_a[:] = wb.Jdv[:, a]
        self.p_m[:] = wb.p[:, mid]
        self.R_f[:] = wb.R
        self.J_w_f[:] = wb.Jw
        self.Jdw_f[:] = wb.Jdw

    @property
    def weight(self) -> float:
        """Total weight m g [N]."""
        return self.mass * self.gravity


def q_from_mujoco(qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio ``q`` (17) from a MuJoCo ``qpos`` (17): quaternion (w, x, y, z) -> (x, y, z, w)."""
    q = np.empty(NQ) if out is None else out
    q[:3] = qpos[:3]
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    q[7:] = qpos[7:]
    return q


def v_from_mujoco(qpos: np.ndarray, qvel: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio ``v`` (16) from MuJoCo ``qpos``/``qvel``: base linear velocity world -> base frame."""
    v = np.empty(NV) if out is None else out
    w, x, y, z = qpos[3:7]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    v[:3] = R.T @ qvel[:3]
    v[3:] = qvel[3:]
    return v
