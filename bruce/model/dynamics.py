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
from numba import njit

from bruce import GRAVITY
from bruce.config import RobotConfig
from bruce.enums import LEGS
from bruce.model.pin_model import NQ, NV, build_model
from bruce.model.kinematics import POINT_INDEX
from bruce.model.structure import CONTACT_POINTS
from bruce.model.wholebody import WholeBodyKinematics, wholebody

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_ANKLE, _MID = POINT_INDEX["ankle"], POINT_INDEX["mid"]


@njit(cache=True)
def _closed_form_terms(M, nle, Ag, com, q, v, kin, c_leg, c_pt, H, Cv_G, A_G, p_com, p_wb, R_wb,
                       wp, wJ, wJdv, wR, wJw, wJdw, p_c, J_c, Jdv_c, p_a, J_a, Jdv_a, p_m, R_f, J_w_f, Jdw_f):
    """Copy pinocchio's H, C v + G, A_G and CoM (F-ordered views of its data) into the outputs, the base pose from
    ``q``, run the closed-form whole-body kinematics and scatter its points into the contact/ankle/foot outputs.
    One call instead of ~20 numpy slice assignments (each ~1 us from Python); every value is a plain copy or the
    same scalar expression as before (:func:`bruce.model.wholebody.rotation_from_quat_xyzw`), so bit-identical."""
    n = H.shape[0]
    for i in range(n):
        Cv_G[i] = nle[i]
        for j in range(n):
            H[i, j] = M[i, j]
    for i in range(6):
        for j in range(n):
            A_G[i, j] = Ag[i, j]
    x, y, z, w = q[3], q[4], q[5], q[6]
    R_wb[0, 0], R_wb[0, 1], R_wb[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R_wb[1, 0], R_wb[1, 1], R_wb[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R_wb[2, 0], R_wb[2, 1], R_wb[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    for r in range(3):
        p_com[r] = com[r]
        p_wb[r] = q[r]
    wholebody(R_wb, p_wb, v, q[7:], kin, wp, wJ, wJdv, wR, wJw, wJdw)
    for i in range(c_leg.size):
        leg, k = c_leg[i], c_pt[i]
        for r in range(3):
            p_c[i, r] = wp[leg, k, r]
            Jdv_c[i, r] = wJdv[leg, k, r]
            for j in range(n):
                J_c[i, r, j] = wJ[leg, k, r, j]
    for leg in range(2):
        for r in range(3):
            p_a[leg, r] = wp[leg, _ANKLE, r]
            Jdv_a[leg, r] = wJdv[leg, _ANKLE, r]
            p_m[leg, r] = wp[leg, _MID, r]
            Jdw_f[leg, r] = wJdw[leg, r]
            for c in range(3):
                R_f[leg, r, c] = wR[leg, r, c]
            for j in range(n):
                J_a[leg, r, j] = wJ[leg, _ANKLE, r, j]
                J_w_f[leg, r, j] = wJw[leg, r, j]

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
        self.gravity = GRAVITY
        self.contact_names = tuple(f"{p}_{leg}" for p, leg in CONTACT_POINTS)
        self._c_rows = [(LEGS.index(leg), POINT_INDEX[p]) for p, leg in CONTACT_POINTS]
        self._wb = WholeBodyKinematics(robot)
        self._fid_c = [self.model.getFrameId(n) for n in self.contact_names]
        self._fid_a = [self.model.getFrameId(f"ankle_{leg}") for leg in LEGS]
        self._fid_m = [self.model.getFrameId(f"mid_{leg}") for leg in LEGS]
        self._zero_v = np.zeros(NV)
        self._c_leg = np.array([leg for leg, _ in self._c_rows], dtype=np.int64)
        self._c_pt = np.array([k for _, k in self._c_rows], dtype=np.int64)
        # pinocchio's data arrays as numpy views (eigenpy returns references to the Eigen members; reading an
        # attribute costs ~0.5-1.5 us per access, so they are taken once; their storage does not move)
        d = self.data
        self._M, self._nle, self._Ag, self._dAg, self._com0 = d.M, d.nle, d.Ag, d.dAg, d.com[0]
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
        self._A_G_lin = self.A_G[:3]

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
        # the three passes write data.M (made symmetric by the binding), data.nle, data.Ag / dAg / com[0], read
        # below through the views cached in __init__ (the returned copies are dropped)
        pin.crba(m, d, self.q)
        pin.nonLinearEffects(m, d, self.q, self.v)
        pin.computeCentroidalMapTimeVariation(m, d, self.q, self.v)
        wb = self._wb
        _closed_form_terms(self._M, self._nle, self._Ag, self._com0, self.q, self.v, wb.kin, self._c_leg,
                           self._c_pt, self.H, self.Cv_G, self.A_G, self.p_com, self.p_wb, self.R_wb,
                           wb.p, wb.J, wb.Jdv, wb.R, wb.Jw, wb.Jdw, self.p_c, self.J_c, self.Jdv_c, self.p_a,
                           self.J_a, self.Jdv_a, self.p_m, self.R_f, self.J_w_f, self.Jdw_f)
        # BLAS products kept as numpy calls (a hand loop would sum in another order: not bit-identical)
        np.matmul(self._dAg, self.v, out=self.A_G_dot_v)
        np.matmul(self._A_G_lin, self.v, out=self.v_com)
        self.v_com /= self.mass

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
