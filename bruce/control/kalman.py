"""Kalman-filter base state estimator (issue 23): an error-state EKF beside the complementary filter.

Selected by ``kind = "kalman"`` in ``config/estimator.toml`` (default ``"complementary"``,
:mod:`bruce.control.estimator`); :class:`KalmanEstimator` has the same ``step`` signature and returns the same
:class:`bruce.control.estimator.EstimatorOutput`, so the rest of the stack is unchanged.

State (world frame ``w``, base frame ``b``), the filter of Bloesch et al. 2012 ("State estimation for legged robots:
consistent fusion of leg kinematics and IMU") cut to BRUCE's two feet::

    x = [p_wb (3), v_wb (3), R_wb, b_a (3), b_g (3), d_r (3), d_l (3)]    error state dx (21): R = Exp(dth) R_hat

``b_a`` [m/s^2] and ``b_g`` [rad/s] are the accelerometer and gyro biases (base frame) on top of the configured
calibration (``[imu] accel_bias``/``gyro_bias``); ``d_r``/``d_l`` are the mid-foot points of the feet in world.

Per tick:

1. Prediction from the previous IMU sample, bias-corrected and *unfiltered* (the complementary filter integrates the
   exponentially smoothed accelerometer, whose 20 ms lag integrates into velocity at every takeoff and landing):
   ``a = R (f - b_a) + g``, ``p += v dt + a dt^2/2``, ``v += a dt``, ``R = R Exp((w - b_g) dt)``; feet constant.
   Process noise from the IMU noise densities and bias random walks (``[kalman]``), and a foot-slip walk on the
   feet in contact. During flight (no stance foot) this is all that runs: contact-free prediction.
2. Touchdown (a leg enters stance): the foot state is re-initialised at ``p + R s`` (``s`` its base-frame mid point
   from the leg kinematics) with the covariance of that expression (the new foot is correlated with the base).
3. Per stance leg, a measurement update of the leg kinematics: position ``s = R^T (d - p)`` and the no-slip foot
   velocity ``0 = v + R (w x s + J dtheta)``; Joseph form, the covariance kept symmetric.
4. Gravity (tilt) update ``f = R^T [0, 0, g] + b_a`` with a large noise, only while ``| |f| - g | < tilt_gate g``
   (the complementary filter's gate): together with the leg kinematics it makes roll, pitch and their gyro biases
   observable. Yaw and the yaw gyro bias are not observable; their variances grow.

Outputs as the complementary filter's (same kernels for the packing, CoM and DCM): ``w_bb`` is the bias-corrected
gyro smoothed by ``alpha_gyro`` and ``dq_joints`` the joint velocities smoothed by ``alpha_velocity`` (the controllers'
inputs keep their filtering), ``a_wb`` the bias-corrected world acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from bruce.config import RobotConfig, load_toml
from bruce.control import estimator_kernels as K
from bruce.control.contact import stance_legs
from bruce.control.estimator import Estimator, EstimatorOutput, EstimatorParams, gait_lip_height
from bruce.enums import Phase
from bruce.errors import ConfigError
from bruce.model.kinematics import kin_params, leg_fk_jac
from bruce.model.pin_model import NQ, NV, build_model

ESTIMATOR_KINDS = ("complementary", "kalman")
N_STATE = 21
# error-state blocks
IP, IV, ITH, IBA, IBG = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
IFOOT = (slice(15, 18), slice(18, 21))
_MID = 1        # mid-foot row of the leg-kinematics points (bruce.model.kinematics.POINT_INDEX)


@dataclass(frozen=True)
class KalmanParams:
    """``[kalman]`` of ``config/estimator.toml``: noise densities, standard deviations and initial uncertainties."""

    accel_noise: float          # m/s^2/sqrt(Hz), accelerometer white noise in the prediction
    gyro_noise: float           # rad/s/sqrt(Hz)
    accel_bias_walk: float      # m/s^2/sqrt(s)
    gyro_bias_walk: float       # rad/s/sqrt(s)
    foot_slip: float            # m/sqrt(s), random walk of a foot in contact
    kin_position_std: float     # m, leg-kinematics foot position
    kin_velocity_std: float     # m/s, no-slip foot velocity
    gravity_std: float          # m/s^2, accelerometer as a gravity measurement
    init_velocity_std: float    # m/s
    init_tilt_std: float        # rad
    init_accel_bias_std: float  # m/s^2
    init_gyro_bias_std: float   # rad/s

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "KalmanParams":
        try:
            k = d["kalman"]
            p = KalmanParams(**{f: float(k[f]) for f in KalmanParams.__dataclass_fields__})
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"estimator.toml: bad or missing [kalman] entry: {e}") from None
        for f in KalmanParams.__dataclass_fields__:
            if not getattr(p, f) > 0.0:
                raise ConfigError(f"estimator.toml: [kalman] {f} must be > 0, got {getattr(p, f)}")
        return p


def estimator_kind(d: dict[str, Any] | None = None) -> str:
    """The ``kind`` key of ``config/estimator.toml`` (``complementary`` unless set)."""
    d = load_toml("estimator") if d is None else d
    kind = d.get("kind", "complementary")
    if kind not in ESTIMATOR_KINDS:
        raise ConfigError(f"estimator.toml: kind must be one of {', '.join(ESTIMATOR_KINDS)}, got {kind!r}")
    return str(kind)


def load_kalman_params(path: str | None = None, gait: str = "walk") -> tuple[EstimatorParams, KalmanParams]:
    """The shared estimator parameters and the ``[kalman]`` table of ``config/estimator.toml`` (or ``path``), for a
    stack that runs gait ``gait`` (its CoM height is the LIP height)."""
    d = load_toml(path or "estimator")
    return EstimatorParams.from_dict(d, gait_lip_height(gait)), KalmanParams.from_dict(d)


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _exp3(w: np.ndarray) -> np.ndarray:
    out = np.empty((3, 3))
    K.exp3(np.ascontiguousarray(w, dtype=float), out)
    return out


class KalmanEstimator:
    """Error-state EKF of the base (module docstring). ``step`` returns the same :class:`EstimatorOutput` object every
    tick (overwritten in place); ``P`` is the error-state covariance (21x21), ``b_a``/``b_g`` the estimated biases."""

    def __init__(self, robot: RobotConfig, params: EstimatorParams, kparams: KalmanParams):
        self.robot = robot
        self.params, self.kp = params, kparams
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.out = EstimatorOutput()
        self.out.omega = float(np.sqrt(params.gravity / params.lip_height))
        self._kin = kin_params(robot)
        self.P = np.zeros((N_STATE, N_STATE))
        self.b_a = np.zeros(3)
        self.b_g = np.zeros(3)
        self.feet = np.zeros((2, 3))
        self._started = False
        self._t_prev = 0.0
        self._f_prev = np.zeros(3)          # previous bias-calibrated specific force (prediction input)
        self._w_prev = np.zeros(3)
        self._w_filt = np.zeros(3)
        self._streak = np.zeros(4, dtype=np.int64)
        self._lp = np.zeros((2, 4, 3))
        self._lR = np.zeros((2, 3, 3))
        self._lJv = np.zeros((2, 4, 3, 5))
        self._lJw = np.zeros((2, 3, 5))
        self._stance = {int(ph): stance_legs(ph) for ph in Phase}
        self._qb = np.zeros(NQ)
        self._qb[6] = 1.0
        self._vb = np.zeros(NV)
        self._g = np.array([0.0, 0.0, -params.gravity])
        self._I = np.eye(N_STATE)
        K.warm_up()

    # ------------------------------------------------------------------ filter pieces
    def _update(self, r: np.ndarray, H: np.ndarray, Rn: np.ndarray) -> None:
        """Joseph-form update with residual ``r``, Jacobian ``H`` (m x 21), noise ``Rn`` (m x m); injects the error."""
        P = self.P
        PHt = P @ H.T
        S = H @ PHt + Rn
        Kg = np.linalg.solve(S, PHt.T).T
        dx = Kg @ r
        IKH = self._I - Kg @ H
        P = IKH @ P @ IKH.T + Kg @ Rn @ Kg.T
        self.P = 0.5 * (P + P.T)
        o = self.out
        o.p_wb += dx[IP]
        o.v_wb += dx[IV]
        o.R_wb[:] = _exp3(dx[ITH]) @ o.R_wb
        self.b_a += dx[IBA]
        self.b_g += dx[IBG]
        for leg in range(2):
            self.feet[leg] += dx[IFOOT[leg]]

    def _reset_foot(self, leg: int, s_b: np.ndarray) -> None:
        """Touchdown: ``d = p + R s`` and its covariance ``J P J^T + R S R^T`` (cross terms ``J P``)."""
        o, P = self.out, self.P
        Rs = o.R_wb @ s_b
        self.feet[leg] = o.p_wb + Rs
        fi = IFOOT[leg]
        J = np.zeros((3, N_STATE))
        J[:, IP] = np.eye(3)
        J[:, ITH] = -_skew(Rs)
        P[fi, :] = 0.0
        P[:, fi] = 0.0
        JP = J @ P
        P[fi, :] = JP
        P[:, fi] = JP.T
        P[fi, fi] = JP @ J.T + np.eye(3) * self.kp.kin_position_std ** 2
        self.P = 0.5 * (P + P.T)

    def _initialise(self, f: np.ndarray, st: np.ndarray) -> None:
        p, kp, o = self.params, self.kp, self.out
        nf = float(np.linalg.norm(f))
        if abs(nf - p.gravity) <= p.tilt_gate * p.gravity:
            K.tilt_rotation(np.eye(3), np.ascontiguousarray(f), 1.0, o.R_wb)
        else:
            o.R_wb[:] = np.eye(3)
        R = o.R_wb
        mids = [R @ self._lp[leg, _MID] for leg in range(2)]
        zs = [m[2] for leg, m in enumerate(mids) if st[leg]]
        zmin = min(float((R @ self._lp[leg, k])[2]) for leg in range(2) for k in (0, 2))
        o.p_wb[:] = [0.0, 0.0, -(sum(zs) / len(zs) if zs else zmin)]
        o.v_wb[:] = 0.0
        P = np.zeros((N_STATE, N_STATE))
        P[IP, IP] = np.eye(3) * 1e-8                  # the estimate defines the world origin
        P[IV, IV] = np.eye(3) * kp.init_velocity_std ** 2
        P[ITH, ITH] = np.diag([kp.init_tilt_std ** 2, kp.init_tilt_std ** 2, 1e-8])  # yaw 0 defines world x
        P[IBA, IBA] = np.eye(3) * kp.init_accel_bias_std ** 2
        P[IBG, IBG] = np.eye(3) * kp.init_gyro_bias_std ** 2
        for leg in range(2):
            P[IFOOT[leg], IFOOT[leg]] = np.eye(3)      # not in contact: unknown until touchdown
        self.P = P
        for leg in range(2):
            self.feet[leg] = o.p_wb + mids[leg]
            if st[leg]:
                self._reset_foot(leg, self._lp[leg, _MID])

    def _predict(self, dt: float, in_contact: np.ndarray) -> None:
        kp, o = self.kp, self.out
        R = o.R_wb.copy()
        fb = self._f_prev - self.b_a
        a = R @ fb + self._g
        o.p_wb += o.v_wb * dt + 0.5 * a * dt * dt
        o.v_wb += a * dt
        o.R_wb[:] = R @ _exp3((self._w_prev - self.b_g) * dt)
        F = np.eye(N_STATE)
        F[IP, IV] = np.eye(3) * dt
        F[IV, ITH] = -_skew(R @ fb) * dt
        F[IV, IBA] = -R * dt
        F[ITH, IBG] = -R * dt
        Q = np.zeros(N_STATE)
        Q[IV] = kp.accel_noise ** 2 * dt
        Q[ITH] = kp.gyro_noise ** 2 * dt
        Q[IBA] = kp.accel_bias_walk ** 2 * dt
        Q[IBG] = kp.gyro_bias_walk ** 2 * dt
        for leg in range(2):
            # a foot out of contact is not measured: its state is re-initialised at touchdown
            Q[IFOOT[leg]] = kp.foot_slip ** 2 * dt if in_contact[leg] else 0.0
        P = F @ self.P @ F.T
        P[np.diag_indices(N_STATE)] += Q
        self.P = 0.5 * (P + P.T)

    # ------------------------------------------------------------------ tick
    def step(self, t: float, imu_acc: np.ndarray, imu_gyro: np.ndarray, q_joints: np.ndarray,
             dq_joints: np.ndarray, contacts: np.ndarray, phase_hint: int | None = None) -> EstimatorOutput:
        """One tick, arguments as :meth:`bruce.control.estimator.Estimator.step`."""
        p, kp, o = self.params, self.kp, self.out
        acc = np.asarray(imu_acc, float)
        gyr = np.asarray(imu_gyro, float)
        qj = np.asarray(q_joints, float)
        dqj = np.asarray(dq_joints, float)
        if not (np.isfinite(acc).all() and np.isfinite(gyr).all() and np.isfinite(qj).all()
                and np.isfinite(dqj).all() and math.isfinite(t)):
            o.bad_input += 1
            return o
        raw = np.asarray(contacts, bool)
        if p.use_phase_hint and phase_hint is not None:
            legs = self._stance.get(phase_hint)
            allow = np.asarray(stance_legs(phase_hint) if legs is None else legs, bool)
        else:
            allow = np.ones(2, bool)
        f = acc - p.accel_bias
        w = gyr - p.gyro_bias
        # contact debouncing (as the complementary filter)
        con = o.contacts
        for j in range(4):
            if not self._started:
                con[j] = raw[j]
                self._streak[j] = 0
            elif raw[j] != con[j]:
                self._streak[j] += 1
                if self._streak[j] >= max(1, p.debounce_ticks):
                    con[j] = raw[j]
                    self._streak[j] = 0
            else:
                self._streak[j] = 0
        st = np.array([(con[0] or con[1]) and allow[0], (con[2] or con[3]) and allow[1]])
        qj_c = np.ascontiguousarray(qj)
        for leg in range(2):
            leg_fk_jac(qj_c[5 * leg:5 * leg + 5], self._kin, leg, self._lp[leg], self._lR[leg], self._lJv[leg],
                       self._lJw[leg])
        if not self._started:
            self._w_filt[:] = w
            o.dq_joints[:] = dqj
            self._initialise(f, st)
            o.stance[:] = st
            dt = 0.0
            self._started = True
        else:
            dt = t - self._t_prev
            if dt > p.dt_max:
                o.dt_clamped += 1
                dt = p.dt_max
            dt = max(dt, 0.0)
            self._w_filt += p.alpha_gyro * ((w - self.b_g) - self._w_filt)
            o.dq_joints[:] += p.alpha_joint_velocity * (dqj - o.dq_joints)
            if dt > 0.0:
                self._predict(dt, o.stance)
            for leg in range(2):
                if st[leg] and not o.stance[leg]:
                    self._reset_foot(leg, self._lp[leg, _MID])
            o.stance[:] = st
            wc = w - self.b_g
            for leg in range(2):
                if st[leg]:
                    self._leg_update(leg, wc, o.dq_joints[5 * leg:5 * leg + 5])
            nf = float(np.linalg.norm(f))
            if abs(nf - p.gravity) <= p.tilt_gate * p.gravity:
                self._gravity_update(f)
        self._t_prev = float(t)
        self._f_prev[:] = f
        self._w_prev[:] = w
        o.t, o.dt = float(t), float(dt)
        o.ticks += 1
        self._outputs(f, qj)
        return o

    def _leg_update(self, leg: int, w: np.ndarray, dq: np.ndarray) -> None:
        o, kp = self.out, self.kp
        R = o.R_wb
        s = self._lp[leg, _MID]
        u = np.cross(w, s) + self._lJv[leg, _MID] @ dq      # base-frame mid-foot velocity relative to the base
        d = self.feet[leg]
        H = np.zeros((6, N_STATE))
        H[0:3, IP] = -R.T
        H[0:3, IFOOT[leg]] = R.T
        H[0:3, ITH] = R.T @ _skew(d - o.p_wb)
        H[3:6, IV] = np.eye(3)
        Ru = R @ u
        H[3:6, ITH] = -_skew(Ru)
        r = np.empty(6)
        r[0:3] = s - R.T @ (d - o.p_wb)
        r[3:6] = -(o.v_wb + Ru)
        Rn = np.diag([kp.kin_position_std ** 2] * 3 + [kp.kin_velocity_std ** 2] * 3)
        self._update(r, H, Rn)

    def _gravity_update(self, f: np.ndarray) -> None:
        o = self.out
        e = -self._g
        H = np.zeros((3, N_STATE))
        H[:, ITH] = o.R_wb.T @ _skew(e)
        H[:, IBA] = np.eye(3)
        r = f - (o.R_wb.T @ e + self.b_a)
        self._update(r, H, np.eye(3) * self.kp.gravity_std ** 2)

    def _outputs(self, f: np.ndarray, qj: np.ndarray) -> None:
        o = self.out
        R = o.R_wb
        o.w_bb[:] = self._w_filt
        o.a_wb[:] = R @ (f - self.b_a) + self._g
        lp = self._lp
        bvel = np.einsum("lkij,lj->lki", self._lJv, o.dq_joints.reshape(2, 5)) + np.cross(o.w_bb, lp)
        for leg in range(2):
            for c, k in ((0, 0), (1, 2)):
                o.p_wc[2 * leg + c] = o.p_wb + R @ lp[leg, k]
                o.v_wc[2 * leg + c] = o.v_wb + R @ bvel[leg, k]
            o.p_wa[leg] = o.p_wb + R @ lp[leg, 3]
            o.v_wa[leg] = o.v_wb + R @ bvel[leg, 3]
            o.p_wm[leg] = o.p_wb + R @ lp[leg, _MID]
            o.v_wm[leg] = o.v_wb + R @ bvel[leg, _MID]
            o.R_wf[leg] = R @ self._lR[leg]
            o.anchors[leg] = self.feet[leg]
        qt = o.quat_wb
        K.quat_unnormalised(R, qt)
        q_c = np.ascontiguousarray(qj)
        K.pack_model_state(o.p_wb, o.w_bb, q_c, o.dq_joints, qt, math.sqrt(qt @ qt), o.q, o.v, o.q_joints,
                           self._qb, self._vb)
        o.v[:3] = o.v_wb @ R
        pin.centerOfMass(self.model, self.data, self._qb, self._vb, False)
        K.com_outputs(o.p_wb, o.v_wb, R @ self.data.com[0], R @ self.data.vcom[0], o.omega, o.p_com, o.v_com,
                      o.dcm)


def make_estimator(robot: RobotConfig, gait: str = "walk", path: str | None = None) -> Estimator | KalmanEstimator:
    """The estimator ``config/estimator.toml`` (or ``path``) selects (``kind``):
    :class:`bruce.control.estimator.Estimator` or :class:`KalmanEstimator`, for a stack that runs gait ``gait``."""
    d = load_toml(path or "estimator")
    p = EstimatorParams.from_dict(d, gait_lip_height(gait))
    if estimator_kind(d) == "kalman":
        return KalmanEstimator(robot, p, KalmanParams.from_dict(d))
    return Estimator(robot, p)


__all__ = ["ESTIMATOR_KINDS", "KalmanEstimator", "KalmanParams", "estimator_kind", "load_kalman_params",
           "make_estimator"]
