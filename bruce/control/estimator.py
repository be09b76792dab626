"""State estimator: complementary filters of dissertation section 4.3 (pure component, no I/O).

Per tick (:meth:`Estimator.step`):

1. Sensor pre-processing (4.1-4.5): bias removal and exponential filters of the gyro, the accelerometer and the
   joint velocities. Joint angles/velocities arrive in DH joint space (the driver or :mod:`bruce.model.actuator`
   converts encoder readings, eqs. 2.114-2.117).
2. Orientation (4.6-4.15): ``R_k = dR_k R_{k-1} Exp(w_{k-1} dt)`` with the tilt correction ``dR_k`` that turns the
   measured specific force a fraction ``alpha_tilt`` of the way toward world up. Yaw is not observable and drifts
   only with the gyro's integration error.
3. Base position and velocity (4.16-4.22): IMU prediction ``p + v dt + a dt^2/2`` blended with leg odometry of the
   stance feet: each stance foot's mid point ``p_m`` is anchored in world while the foot is in contact and re-anchored
   from the current estimate at touchdown; ``p_bar = p_m - R bp_m``, ``v_bar = -R (w x bp_m + bv_m)``, averaged over
   the stance legs.
4. Outputs (:class:`EstimatorOutput`): base pose and twist, the model configuration ``q``/``v`` (pinocchio
   convention), CoM position/velocity, DCM, foot points, foot velocities and orientations, contact state.

Conventions: the accelerometer reads the specific force in the base frame (at rest ``+g`` along world up, the
convention of MuJoCo's and the ISM330DHCX's accelerometers); world gravity is ``[0, 0, -g]``. ``dt`` is the
difference of the given time stamps [s], never a constant. Stance legs come from the foot switches (toe OR heel,
debounced), optionally gated by the planner's phase (a leg the phase calls swing is not used for odometry).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from bruce.config import LEGS, RobotConfig, load_toml
from bruce.control.contact import Debouncer, stance_legs
from bruce.control.rotations import exp3, quat_xyzw, tilt_correction
from bruce.errors import ConfigError
from bruce.model.pin_model import NQ, NV, build_model
from bruce.model.structure import CONTACT_POINTS


@dataclass(frozen=True)
class EstimatorParams:
    """Parameters of :class:`Estimator` (``config/estimator.toml``; defaults of dissertation section 4.3)."""

    gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    alpha_gyro: float = 0.1
    alpha_accel: float = 0.1
    gravity: float = 9.81
    alpha_joint_velocity: float = 0.1
    alpha_tilt: float = 0.001
    tilt_gate: float = 0.5
    alpha_position: float = 0.1
    alpha_velocity: float = 0.1
    debounce_ticks: int = 2
    use_phase_hint: bool = True
    lip_height: float = 0.365
    dt_max: float = 0.02

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "EstimatorParams":
        try:
            imu, jt, ori, pos, con = d["imu"], d["joints"], d["orientation"], d["position"], d["contact"]
            p = EstimatorParams(
                gyro_bias=np.asarray(imu["gyro_bias"], float), accel_bias=np.asarray(imu["accel_bias"], float),
                alpha_gyro=float(imu["alpha_gyro"]), alpha_accel=float(imu["alpha_accel"]),
                gravity=float(imu["gravity"]), alpha_joint_velocity=float(jt["alpha_velocity"]),
                alpha_tilt=float(ori["alpha_tilt"]), tilt_gate=float(ori["tilt_gate"]), alpha_position=float(pos["alpha_position"]),
                alpha_velocity=float(pos["alpha_velocity"]),
                debounce_ticks=int(con["debounce_ticks"]), use_phase_hint=bool(con["use_phase_hint"]),
                lip_height=float(d["dcm"]["lip_height"]), dt_max=float(d["limits"]["dt_max"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"estimator.toml: bad or missing entry: {e}") from None
        p.validate()
        return p

    def validate(self) -> None:
        for name in ("alpha_gyro", "alpha_accel", "alpha_joint_velocity", "alpha_tilt", "alpha_position",
                     "alpha_velocity"):
            a = getattr(self, name)
            if not 0.0 <= a <= 1.0:
                raise ConfigError(f"estimator: {name} must be in [0, 1], got {a}")
        if self.gyro_bias.shape != (3,) or self.accel_bias.shape != (3,):
            raise ConfigError("estimator: biases must have 3 components")
        if self.tilt_gate < 0:
            raise ConfigError("estimator: tilt_gate must be >= 0")
        if self.lip_height <= 0 or self.gravity <= 0 or self.dt_max <= 0:
            raise ConfigError("estimator: lip_height, gravity and dt_max must be > 0")


def load_estimator_params(path: str | None = None) -> EstimatorParams:
    """Parse ``config/estimator.toml`` (or ``path``)."""
    return EstimatorParams.from_dict(load_toml(path or "estimator"))


@dataclass
class EstimatorOutput:
    """The ``state`` record (DESIGN.md). All arrays are preallocated and overwritten by the next tick.

    Frames: ``w`` world, ``b`` base. Foot point arrays are ordered like
    :data:`bruce.model.structure.CONTACT_POINTS` (toe_r, heel_r, toe_l, heel_l); per-leg arrays right then left.
    """

    t: float = 0.0
    p_wb: np.ndarray = field(default_factory=lambda: np.zeros(3))         # base position [m]
    R_wb: np.ndarray = field(default_factory=lambda: np.eye(3))           # base orientation
    quat_wb: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # (x, y, z, w)
    v_wb: np.ndarray = field(default_factory=lambda: np.zeros(3))         # base velocity in world [m/s]
    w_bb: np.ndarray = field(default_factory=lambda: np.zeros(3))         # base angular velocity, base frame
    a_wb: np.ndarray = field(default_factory=lambda: np.zeros(3))         # base acceleration in world (gravity removed)
    q: np.ndarray = field(default_factory=lambda: np.r_[np.zeros(6), 1.0, np.zeros(10)])  # model config (17)
    v: np.ndarray = field(default_factory=lambda: np.zeros(NV))           # model velocity (16, base-frame twist)
    q_joints: np.ndarray = field(default_factory=lambda: np.zeros(10))    # DH joint angles [rad]
    dq_joints: np.ndarray = field(default_factory=lambda: np.zeros(10))   # filtered joint velocities [rad/s]
    p_com: np.ndarray = field(default_factory=lambda: np.zeros(3))        # CoM in world [m]
    v_com: np.ndarray = field(default_factory=lambda: np.zeros(3))        # CoM velocity in world [m/s]
    dcm: np.ndarray = field(default_factory=lambda: np.zeros(3))          # xi = c + cdot/omega (world) [m]
    omega: float = 0.0                                                   # LIP natural frequency [1/s]
    p_wc: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))    # toe/heel points in world
    v_wc: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))    # their velocities in world
    p_wa: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))    # ankle centres in world
    v_wa: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    p_wm: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))    # mid-foot points in world
    v_wm: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    R_wf: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3), (2, 1, 1)))  # foot frames in world
    contacts: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))  # debounced switches
    stance: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))    # legs used for odometry
    anchors: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))  # anchored mid-foot points in world
    dt: float = 0.0                                                      # last integration step [s]
    ticks: int = 0
    dt_clamped: int = 0                                                  # ticks whose dt exceeded dt_max
    bad_input: int = 0                                                   # ticks with non-finite inputs (held)


class Estimator:
    """Complementary-filter state estimator (see the module docstring). ``step`` returns the same
    :class:`EstimatorOutput` object every tick (overwritten in place)."""

    def __init__(self, robot: RobotConfig, params: EstimatorParams | None = None):
        self.robot = robot
        self.params = params or load_estimator_params()
        self.model = build_model(robot)
        self.data = self.model.createData()
        self._fid_c = [self.model.getFrameId(f"{p}_{leg}") for p, leg in CONTACT_POINTS]
        self._fid_a = [self.model.getFrameId(f"ankle_{leg}") for leg in LEGS]
        self._fid_m = [self.model.getFrameId(f"mid_{leg}") for leg in LEGS]
        self._debounce = Debouncer(4, self.params.debounce_ticks)
        self.out = EstimatorOutput()
        self.out.omega = float(np.sqrt(self.params.gravity / self.params.lip_height))
        self._g = np.array([0.0, 0.0, -self.params.gravity])
        # base-frame kinematics buffers: q with identity base, v with zero base linear velocity
        self._qb = np.zeros(NQ)
        self._qb[6] = 1.0
        self._vb = np.zeros(NV)
        self._w = np.zeros(3)          # filtered gyro (current)
        self._f = np.zeros(3)          # filtered specific force (current)
        self._dq = np.zeros(10)
        self._bp_m = np.zeros((2, 3))  # mid-foot points in base frame
        self._bv_m = np.zeros((2, 3))  # their velocities relative to the base, incl. w x p, base frame
        self._p_b = np.zeros((4, 3))
        self._v_b = np.zeros((4, 3))
        self._pa_b = np.zeros((2, 3))
        self._va_b = np.zeros((2, 3))
        self._Rf_b = np.zeros((2, 3, 3))
        self._started = False
        self._t_prev = 0.0
        self._was_stance = np.zeros(2, dtype=bool)

    # ------------------------------------------------------------------ helpers
    def _gravity_like(self, f: np.ndarray) -> bool:
        """True when the specific force's magnitude is within ``tilt_gate * g`` of ``g`` (small external
        acceleration: the assumption of the tilt correction, eq. 4.7)."""
        g = self.params.gravity
        return abs(float(np.sqrt(f @ f)) - g) <= self.params.tilt_gate * g

    def _leg_kinematics(self, theta: np.ndarray, dtheta: np.ndarray, w: np.ndarray) -> None:
        """Foot points, velocities (w x p + J dtheta) and orientations in the base frame."""
        m, d = self.model, self.data
        self._qb[7:] = theta
        self._vb[3:6] = w
        self._vb[6:] = dtheta
        pin.forwardKinematics(m, d, self._qb, self._vb)
        pin.updateFramePlacements(m, d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, fid in enumerate(self._fid_c):
            self._p_b[i] = d.oMf[fid].translation
            self._v_b[i] = pin.getFrameVelocity(m, d, fid, lwa).linear
        for i in range(2):
            fa, fm = self._fid_a[i], self._fid_m[i]
            self._pa_b[i] = d.oMf[fa].translation
            self._Rf_b[i] = d.oMf[fa].rotation
            self._va_b[i] = pin.getFrameVelocity(m, d, fa, lwa).linear
            self._bp_m[i] = d.oMf[fm].translation
            self._bv_m[i] = pin.getFrameVelocity(m, d, fm, lwa).linear
        pin.centerOfMass(m, d, pin.KinematicLevel.VELOCITY, False)

    def _initialise(self, t: float, acc: np.ndarray, gyr: np.ndarray, q_j: np.ndarray, dq_j: np.ndarray,
                    stance: np.ndarray) -> None:
        o, p = self.out, self.params
        self._w[:] = gyr - p.gyro_bias
        self._f[:] = acc - p.accel_bias
        self._dq[:] = dq_j
        # tilt from gravity with zero yaw, if the accelerometer reads about g (not e.g. free fall before landing)
        o.R_wb[:] = tilt_correction(np.eye(3), self._f, 1.0) if self._gravity_like(self._f) else np.eye(3)
        self._leg_kinematics(q_j, self._dq, self._w)
        # world origin under the base; height from the stance feet's mid points (on the ground, z = 0), or with no
        # contact yet from the lowest sole point (the robot starts on, or just above, the ground)
        if stance.any():
            z = np.mean([(o.R_wb @ self._bp_m[i])[2] for i in range(2) if stance[i]])
        else:
            z = float(np.min((self._p_b @ o.R_wb.T)[:, 2]))
        o.p_wb[:] = [0.0, 0.0, -z]
        o.v_wb[:] = 0.0
        o.a_wb[:] = 0.0
        for i in range(2):
            o.anchors[i] = o.p_wb + o.R_wb @ self._bp_m[i]
        self._was_stance[:] = stance
        self._t_prev = t
        self._started = True

    # ------------------------------------------------------------------ the tick
    def step(self, t: float, imu_acc: np.ndarray, imu_gyro: np.ndarray, q_joints: np.ndarray,
             dq_joints: np.ndarray, contacts: np.ndarray, phase_hint: int | None = None) -> EstimatorOutput:
        """One estimator tick at time ``t`` [s]: IMU specific force [m/s^2] and rate [rad/s] (base frame), DH joint
        angles [rad] and velocities [rad/s] (10, right leg first), foot switches (4 bools: toe_r, heel_r, toe_l,
        heel_l), optional planner phase (:class:`bruce.control.contact.Phase`)."""
        p, o = self.params, self.out
        acc = np.asarray(imu_acc, float)
        gyr = np.asarray(imu_gyro, float)
        q_j = np.asarray(q_joints, float)
        dq_j = np.asarray(dq_joints, float)
        if not (np.all(np.isfinite(acc)) and np.all(np.isfinite(gyr)) and np.all(np.isfinite(q_j))
                and np.all(np.isfinite(dq_j)) and np.isfinite(t)):
            o.bad_input += 1          # hold the previous estimate
            return o
        con = self._debounce.update(np.asarray(contacts, dtype=bool))
        o.contacts[:] = con
        stance = np.array([con[0] or con[1], con[2] or con[3]])
        if p.use_phase_hint and phase_hint is not None:
            sr, sl = stance_legs(phase_hint)
            stance &= (sr, sl)
        if not self._started:
            self._initialise(t, acc, gyr, q_j, dq_j, stance)
            dt = 0.0
        else:
            dt = t - self._t_prev
            if dt > p.dt_max:
                o.dt_clamped += 1
                dt = p.dt_max
            dt = max(dt, 0.0)
            self._t_prev = t
        o.dt = dt
        # --- 4.1-4.5: bias and exponential filters. Predictions use the previous tick's filtered values.
        w_prev = self._w.copy()
        f_prev = self._f.copy()
        R_prev = o.R_wb.copy()
        self._w += p.alpha_gyro * ((gyr - p.gyro_bias) - self._w)
        self._f += p.alpha_accel * ((acc - p.accel_bias) - self._f)
        self._dq += p.alpha_joint_velocity * (dq_j - self._dq)
        # --- 4.6-4.15: orientation
        if dt > 0.0:
            R = R_prev @ exp3(w_prev * dt)
            if self._gravity_like(self._f):
                R = tilt_correction(R, self._f, p.alpha_tilt) @ R
            # re-orthonormalise (drift of the products)
            u, _, vt = np.linalg.svd(R)
            o.R_wb[:] = u @ vt
        R = o.R_wb
        # --- 4.16-4.18: IMU prediction with the previous acceleration
        a_prev = R_prev @ f_prev + self._g
        p_pred = o.p_wb + o.v_wb * dt + 0.5 * a_prev * dt * dt
        v_pred = o.v_wb + a_prev * dt
        o.a_wb[:] = R @ self._f + self._g
        # --- leg kinematics in the base frame
        self._leg_kinematics(q_j, self._dq, self._w)
        # --- contact anchoring and 4.19-4.22
        n = 0
        p_bar = np.zeros(3)
        v_bar = np.zeros(3)
        for i in range(2):
            if stance[i]:
                if not self._was_stance[i]:
                    o.anchors[i] = p_pred + R @ self._bp_m[i]     # touchdown: re-anchor from the estimate
                p_bar += o.anchors[i] - R @ self._bp_m[i]
                v_bar -= R @ self._bv_m[i]
                n += 1
        self._was_stance[:] = stance
        o.stance[:] = stance
        if n > 0:
            o.p_wb[:] = p.alpha_position * (p_bar / n) + (1.0 - p.alpha_position) * p_pred
            o.v_wb[:] = p.alpha_velocity * (v_bar / n) + (1.0 - p.alpha_velocity) * v_pred
        else:
            o.p_wb[:] = p_pred
            o.v_wb[:] = v_pred
        # --- outputs
        o.t = float(t)
        o.ticks += 1
        o.w_bb[:] = self._w
        quat_xyzw(R, o.quat_wb)
        o.q_joints[:] = q_j
        o.dq_joints[:] = self._dq
        o.q[:3] = o.p_wb
        o.q[3:7] = o.quat_wb
        o.q[7:] = q_j
        o.v[:3] = R.T @ o.v_wb
        o.v[3:6] = self._w
        o.v[6:] = self._dq
        d = self.data
        o.p_com[:] = o.p_wb + R @ d.com[0]
        o.v_com[:] = o.v_wb + R @ d.vcom[0]
        o.dcm[:] = o.p_com + o.v_com / o.omega
        o.p_wc[:] = o.p_wb + self._p_b @ R.T
        o.v_wc[:] = o.v_wb + self._v_b @ R.T
        o.p_wa[:] = o.p_wb + self._pa_b @ R.T
        o.v_wa[:] = o.v_wb + self._va_b @ R.T
        o.p_wm[:] = o.p_wb + self._bp_m @ R.T
        o.v_wm[:] = o.v_wb + self._bv_m @ R.T
        o.R_wf[:] = R @ self._Rf_b
        return o
