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
from bruce.model.kinematics import N_POINTS, POINT_INDEX
from bruce.model.pin_model import NQ, NV, build_model
from bruce.model.structure import CONTACT_POINTS
from bruce.model.wholebody import WholeBodyKinematics, wholebody

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_ANKLE, _MID = POINT_INDEX["ankle"], POINT_INDEX["mid"]


# The outputs of the closed-form path live in one float64 buffer (``RobotDynamics.packed``; the attributes are views of
# it) and the whole-body kinematics' scratch in another, so the per-tick kernel takes 6 arguments instead of 31:
# numba unboxes every array argument on each call (~0.2-0.4 us each), more than the copies themselves cost.
_OUT_LAYOUT = (("q", (NQ,)), ("v", (NV,)), ("H", (NV, NV)), ("Cv_G", (NV,)), ("A_G", (6, NV)), ("A_G_dot_v", (6,)),
               ("p_com", (3,)), ("v_com", (3,)), ("p_wb", (3,)), ("R_wb", (3, 3)), ("p_c", (4, 3)),
               ("J_c", (4, 3, NV)), ("Jdv_c", (4, 3)), ("p_a", (2, 3)), ("J_a", (2, 3, NV)), ("Jdv_a", (2, 3)),
               ("p_m", (2, 3)), ("R_f", (2, 3, 3)), ("J_w_f", (2, 3, NV)), ("Jdw_f", (2, 3)))
_WB_LAYOUT = (("p", (2, N_POINTS, 3)), ("J", (2, N_POINTS, 3, NV)), ("Jdv", (2, N_POINTS, 3)), ("R", (2, 3, 3)),
              ("Jw", (2, 3, NV)), ("Jdw", (2, 3)))


def _offsets(layout):
    """``{name: (start, stop, shape)}`` of the arrays packed one after the other, and the total size."""
    off, n = {}, 0
    for name, shape in layout:
        size = int(np.prod(shape))
        off[name] = (n, n + size, shape)
        n += size
    return off, n


_OUT, _N_OUT = _offsets(_OUT_LAYOUT)
_WB, _N_WB = _offsets(_WB_LAYOUT)
# compile-time constants of the kernel (numba freezes module globals)
_Q0, _Q1 = _OUT["q"][:2]
_V0, _V1 = _OUT["v"][:2]
_H0, _H1 = _OUT["H"][:2]
_C0, _C1 = _OUT["Cv_G"][:2]
_AG0, _AG1 = _OUT["A_G"][:2]
_AGD0, _AGD1 = _OUT["A_G_dot_v"][:2]
_PCOM0, _PCOM1 = _OUT["p_com"][:2]
_VCOM0, _VCOM1 = _OUT["v_com"][:2]
_PWB0, _PWB1 = _OUT["p_wb"][:2]
_RWB0, _RWB1 = _OUT["R_wb"][:2]
_PC0, _PC1 = _OUT["p_c"][:2]
_JC0, _JC1 = _OUT["J_c"][:2]
_JDVC0, _JDVC1 = _OUT["Jdv_c"][:2]
_PA0, _PA1 = _OUT["p_a"][:2]
_JA0, _JA1 = _OUT["J_a"][:2]
_JDVA0, _JDVA1 = _OUT["Jdv_a"][:2]
_PM0, _PM1 = _OUT["p_m"][:2]
_RF0, _RF1 = _OUT["R_f"][:2]
_JWF0, _JWF1 = _OUT["J_w_f"][:2]
_JDWF0, _JDWF1 = _OUT["Jdw_f"][:2]
_WP0, _WP1 = _WB["p"][:2]
_WJ0, _WJ1 = _WB["J"][:2]
_WJDV0, _WJDV1 = _WB["Jdv"][:2]
_WR0, _WR1 = _WB["R"][:2]
_WJW0, _WJW1 = _WB["Jw"][:2]
_WJDW0, _WJDW1 = _WB["Jdw"][:2]
_NP = N_POINTS
_C_LEG = tuple(LEGS.index(leg) for _, leg in CONTACT_POINTS)
_C_PT = tuple(POINT_INDEX[p] for p, _ in CONTACT_POINTS)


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
    for i in range(len(c_leg)):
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


@njit(cache=True)
def closed_form_update(M, nle, Ag, com, kin, buf, wbuf):
    """:func:`_closed_form_terms` on the packed outputs ``buf`` (layout ``_OUT_LAYOUT``, inputs ``q``/``v`` at its
    start) and the kinematics scratch ``wbuf`` (``_WB_LAYOUT``): the views are cut here, the arithmetic is the
    kernel's own (same bits as the 31-argument call)."""
    _closed_form_terms(M, nle, Ag, com, buf[_Q0:_Q1], buf[_V0:_V1], kin, _C_LEG, _C_PT,
                       buf[_H0:_H1].reshape((NV, NV)), buf[_C0:_C1], buf[_AG0:_AG1].reshape((6, NV)),
                       buf[_PCOM0:_PCOM1], buf[_PWB0:_PWB1], buf[_RWB0:_RWB1].reshape((3, 3)),
                       wbuf[_WP0:_WP1].reshape((2, _NP, 3)), wbuf[_WJ0:_WJ1].reshape((2, _NP, 3, NV)),
                       wbuf[_WJDV0:_WJDV1].reshape((2, _NP, 3)), wbuf[_WR0:_WR1].reshape((2, 3, 3)),
                       wbuf[_WJW0:_WJW1].reshape((2, 3, NV)), wbuf[_WJDW0:_WJDW1].reshape((2, 3)),
                       buf[_PC0:_PC1].reshape((4, 3)), buf[_JC0:_JC1].reshape((4, 3, NV)),
                       buf[_JDVC0:_JDVC1].reshape((4, 3)), buf[_PA0:_PA1].reshape((2, 3)),
                       buf[_JA0:_JA1].reshape((2, 3, NV)), buf[_JDVA0:_JDVA1].reshape((2, 3)),
                       buf[_PM0:_PM1].reshape((2, 3)), buf[_RF0:_RF1].reshape((2, 3, 3)),
                       buf[_JWF0:_JWF1].reshape((2, 3, NV)), buf[_JDWF0:_JDWF1].reshape((2, 3)))


@njit(cache=True)
def output_views(buf):
    """The closed-form outputs as views of the packed buffer, in ``_OUT_LAYOUT`` order: ``(q, v, H, Cv_G, A_G,
    A_G_dot_v, p_com, v_com, p_wb, R_wb, p_c, J_c, Jdv_c, p_a, J_a, Jdv_a, p_m, R_f, J_w_f, Jdw_f)`` (for the
    controller's kernels, which take ``RobotDynamics.packed`` instead of 20 arrays)."""
    return (buf[_Q0:_Q1], buf[_V0:_V1], buf[_H0:_H1].reshape((NV, NV)), buf[_C0:_C1],
            buf[_AG0:_AG1].reshape((6, NV)), buf[_AGD0:_AGD1], buf[_PCOM0:_PCOM1], buf[_VCOM0:_VCOM1],
            buf[_PWB0:_PWB1], buf[_RWB0:_RWB1].reshape((3, 3)), buf[_PC0:_PC1].reshape((4, 3)),
            buf[_JC0:_JC1].reshape((4, 3, NV)), buf[_JDVC0:_JDVC1].reshape((4, 3)), buf[_PA0:_PA1].reshape((2, 3)),
            buf[_JA0:_JA1].reshape((2, 3, NV)), buf[_JDVA0:_JDVA1].reshape((2, 3)), buf[_PM0:_PM1].reshape((2, 3)),
            buf[_RF0:_RF1].reshape((2, 3, 3)), buf[_JWF0:_JWF1].reshape((2, 3, NV)),
            buf[_JDWF0:_JDWF1].reshape((2, 3)))


class RobotDynamics:
    """Preallocated pinocchio wrapper; see the module docstring for the outputs and their frames."""

    nq = NQ
    nv = NV
    # the outputs (and the q/v inputs): views of ``packed`` made in ``__init__`` from ``_OUT_LAYOUT`` (frames and units:
    # the module docstring); declared here because ``setattr`` hides them from the type checker
    q: np.ndarray
    v: np.ndarray
    H: np.ndarray
    Cv_G: np.ndarray
    A_G: np.ndarray
    A_G_dot_v: np.ndarray
    p_com: np.ndarray
    v_com: np.ndarray
    p_wb: np.ndarray
    R_wb: np.ndarray
    p_c: np.ndarray
    J_c: np.ndarray
    Jdv_c: np.ndarray
    p_a: np.ndarray
    J_a: np.ndarray
    Jdv_a: np.ndarray
    p_m: np.ndarray
    R_f: np.ndarray
    J_w_f: np.ndarray
    Jdw_f: np.ndarray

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
        self._wb = WholeBodyKinematics(robot)
        self._fid_c = [self.model.getFrameId(n) for n in self.contact_names]
        self._fid_a = [self.model.getFrameId(f"ankle_{leg}") for leg in LEGS]
        self._fid_m = [self.model.getFrameId(f"mid_{leg}") for leg in LEGS]
        self._zero_v = np.zeros(NV)
        # pinocchio's data arrays as numpy views (eigenpy returns references to the Eigen members; reading an
        # attribute costs ~0.5-1.5 us per access, so they are taken once; their storage does not move)
        d = self.data
        self._M, self._nle, self._Ag, self._dAg, self._com0 = d.M, d.nle, d.Ag, d.dAg, d.com[0]
        # every output (and the q/v inputs) is a view of one buffer, ``packed`` (``_OUT_LAYOUT`` order): the
        # closed-form kernel's one output argument, and what the controller's kernels take
        self.packed = np.zeros(_N_OUT)
        self._wbuf = np.zeros(_N_WB)
        for name, (a, b, shape) in _OUT.items():
            setattr(self, name, self.packed[a:b].reshape(shape))
        self.q[6] = 1.0
        self.R_wb[:] = np.eye(3)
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
        m, d, q_, v_ = self.model, self.data, self.q, self.v
        q_[:] = q
        v_[:] = v
        # the three passes write data.M (made symmetric by the binding), data.nle, data.Ag / dAg / com[0], read
        # below through the views cached in __init__ (the returned copies are dropped)
        pin.crba(m, d, q_)
        pin.nonLinearEffects(m, d, q_, v_)
        pin.computeCentroidalMapTimeVariation(m, d, q_, v_)
        closed_form_update(self._M, self._nle, self._Ag, self._com0, self._wb.kin, self.packed, self._wbuf)
        # BLAS products kept (a hand loop would sum in another order: not bit-identical); np.dot calls the same
        # dgemv as np.matmul (equal on 2e5 random cases of these shapes and layouts) at ~1 us less per call
        np.dot(self._dAg, v_, out=self.A_G_dot_v)
        vc = self.v_com
        np.dot(self._A_G_lin, v_, out=vc)
        vc /= self.mass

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
