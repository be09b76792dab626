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

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from bruce import GRAVITY
from bruce.config import RobotConfig, check_keys, load_toml, number
from bruce.control import estimator_kernels as K
from bruce.control.contact import stance_legs
from bruce.control.dcm.params import load_gait
from bruce.enums import Phase
from bruce.errors import ConfigError
from bruce.model.actuator import joint_from_actuator_pos, joint_from_actuator_vel
from bruce.model.kinematics import kin_params
from bruce.model.pin_model import NV, build_model


@dataclass(frozen=True)
class EstimatorParams:
    """Parameters of :class:`Estimator`: ``config/estimator.toml`` (the dissertation's section 4.3 values), plus two
    values that have their one source elsewhere: ``gravity`` (:data:`bruce.GRAVITY`) and ``lip_height`` (the
    ``com_height`` of the gait in ``config/gait.toml``, so that the estimated DCM uses the planner's omega).
    No field has a code default: :func:`load_estimator_params` builds it."""

    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    alpha_gyro: float
    alpha_accel: float
    gravity: float                 # m/s^2, bruce.GRAVITY (the loader's; not a table of estimator.toml)
    alpha_joint_velocity: float
    alpha_tilt: float
    tilt_gate: float
    alpha_position: float
    alpha_velocity: float
    debounce_ticks: int
    use_phase_hint: bool
    lip_height: float              # m, the CoM height of the gait the stack runs (gait.toml com_height)
    dt_max: float

    @staticmethod
    def from_dict(d: dict[str, Any], lip_height: float, where: str = "estimator.toml") -> "EstimatorParams":
        """``d``: the estimator table; ``lip_height`` [m]: the gait's CoM height (:func:`gait_lip_height`)."""
        check_estimator_table(d, where)
        try:
            imu, jt, ori, pos, con = d["imu"], d["joints"], d["orientation"], d["position"], d["contact"]
            p = EstimatorParams(
                gyro_bias=np.asarray(imu["gyro_bias"], float), accel_bias=np.asarray(imu["accel_bias"], float),
                alpha_gyro=float(imu["alpha_gyro"]), alpha_accel=float(imu["alpha_accel"]),
                gravity=GRAVITY, alpha_joint_velocity=float(jt["alpha_velocity"]),
                alpha_tilt=float(ori["alpha_tilt"]), tilt_gate=float(ori["tilt_gate"]), alpha_position=float(pos["alpha_position"]),
                alpha_velocity=float(pos["alpha_velocity"]),
                debounce_ticks=int(con["debounce_ticks"]), use_phase_hint=bool(con["use_phase_hint"]),
                lip_height=float(lip_height), dt_max=float(d["limits"]["dt_max"]))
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


ESTIMATOR_TABLES: dict[str, dict[str, tuple[float, float] | None]] = {
    "imu": {"gyro_bias": None, "accel_bias": None, "alpha_gyro": (0.0, 1.0), "alpha_accel": (0.0, 1.0)},
    "joints": {"alpha_velocity": (0.0, 1.0)},
    "orientation": {"alpha_tilt": (0.0, 1.0), "tilt_gate": (0.0, 10.0)},
    "position": {"alpha_position": (0.0, 1.0), "alpha_velocity": (0.0, 1.0)},
    "contact": {"debounce_ticks": (0, 1000), "use_phase_hint": None},
    "limits": {"dt_max": (1e-4, 1.0)},
    "sensor_health": {"imu_timeout_s": (1e-4, 10.0), "imu_damp_s": (1e-4, 60.0), "stuck_height_m": (1e-4, 1.0),
                      "stuck_time_s": (1e-4, 10.0)},
    "kalman": {k: (0.0, 1e6) for k in ("accel_noise", "gyro_noise", "accel_bias_walk", "gyro_bias_walk",
                                       "foot_slip", "kin_position_std", "kin_velocity_std", "gravity_std",
                                       "init_velocity_std", "init_tilt_std", "init_accel_bias_std",
                                       "init_gyro_bias_std")},
}
"""Every table and key of ``config/estimator.toml`` with its accepted range (None: checked by its reader: the
bias vectors, the flag). The ``[kalman]`` table is checked even when the complementary filter runs: a typo there
must not wait for the day someone switches ``kind``."""


def check_estimator_table(d: Any, where: str = "estimator.toml") -> None:
    """Unknown tables/keys and out-of-range numbers of ``config/estimator.toml``: ConfigError naming the file and
    the key, one line (#19)."""
    check_keys(d, ("kind", *ESTIMATOR_TABLES), where)
    for table, keys in ESTIMATOR_TABLES.items():
        if table not in d:
            continue
        t = check_keys(d[table], tuple(keys), f"{where} [{table}]")
        for k, rng in keys.items():
            if rng is not None and k in t:
                number(t, k, f"{where} [{table}]", lo=rng[0], hi=rng[1], integer=isinstance(rng[0], int),
                       lo_open=table == "kalman")
    bias = [np.asarray(d["imu"].get(k, [0.0] * 3)) for k in ("gyro_bias", "accel_bias")] if "imu" in d else []
    for b in bias:
        if b.dtype.kind not in "if" or not np.all(np.isfinite(b)):
            raise ConfigError(f"{where} [imu]: biases must be 3 finite numbers, got {b.tolist()!r}")
    if "contact" in d and not isinstance(d["contact"].get("use_phase_hint", True), bool):
        raise ConfigError(f"{where} [contact].use_phase_hint: must be true or false")


def gait_lip_height(gait: str = "walk") -> float:
    """The LIP height of gait ``gait`` (``walk``, ``bruce.hop1``, ...): its ``com_height`` in ``config/gait.toml``
    [m], the parameter's one source (the planner's omega = sqrt(g / com_height) uses the same number)."""
    return load_gait(f"bruce.{gait.removeprefix('bruce.')}").com_height


def load_estimator_params(path: str | None = None, gait: str = "walk") -> EstimatorParams:
    """Parse ``config/estimator.toml`` (or ``path``) for a stack that runs gait ``gait``."""
    return EstimatorParams.from_dict(load_toml(path or "estimator"), gait_lip_height(gait))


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
    :class:`EstimatorOutput` object every tick (overwritten in place). The per-tick arithmetic runs in one numba
    kernel (:func:`bruce.control.estimator_kernels.cf_step`); the CoM comes from pinocchio."""

    def __init__(self, robot: RobotConfig, params: EstimatorParams):
        self.robot = robot
        self.params = p = params
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.out = EstimatorOutput()
        self.out.omega = float(np.sqrt(p.gravity / p.lip_height))
        self._kin = kin_params(robot)
        prm = np.zeros(K.N_PARAMS)
        prm[K.P_ALPHA_GYRO], prm[K.P_ALPHA_ACCEL], prm[K.P_ALPHA_DQ] = p.alpha_gyro, p.alpha_accel, \
            p.alpha_joint_velocity
        prm[K.P_ALPHA_TILT], prm[K.P_TILT_GATE] = p.alpha_tilt, p.tilt_gate
        prm[K.P_ALPHA_P], prm[K.P_ALPHA_V], prm[K.P_G], prm[K.P_DT_MAX] = p.alpha_position, p.alpha_velocity, \
            p.gravity, p.dt_max
        prm[K.P_DEBOUNCE] = max(1, p.debounce_ticks)
        prm[K.P_GYRO_BIAS:K.P_GYRO_BIAS + 3] = p.gyro_bias
        prm[K.P_ACCEL_BIAS:K.P_ACCEL_BIAS + 3] = p.accel_bias
        self._prm = prm
        self._streak = np.zeros(4, dtype=np.int64)
        # every float array of the tick (input copies, filter state, scratch, the output record's arrays) is a view
        # of one buffer and every bool array of another: the kernels take the two buffers (K.WS_LAYOUT)
        self._ws = np.zeros(K.N_WS)
        self._bws = np.zeros(K.N_BWS, dtype=np.bool_)
        v = K.ws_views(self._ws, self._bws)
        o = self.out
        for name in ("R_wb", "p_wb", "v_wb", "a_wb", "w_bb", "dq_joints", "anchors", "p_wc", "v_wc", "p_wa", "v_wa",
                     "p_wm", "v_wm", "R_wf", "quat_wb", "q", "v", "q_joints", "p_com", "v_com", "dcm", "contacts",
                     "stance"):
            v[name][...] = getattr(o, name)      # the record's initial values (identity rotations, unit quaternion)
            setattr(o, name, v[name])
        self._misc = v["misc"]
        self._raw, self._allow = v["raw"], v["allow"]
        self._allow[:] = True
        self._acc, self._gyr, self._qj, self._dqj = v["acc"], v["gyr"], v["qj"], v["dqj"]
        # base-frame CoM: q with identity base, v with the base angular velocity only
        self._qb, self._vb = v["qb"], v["vb"]
        self._qb[6] = 1.0
        self._Rc, self._Rv, self._vb3 = v["Rc"], v["Rv"], v["vb3"]
        self._th = np.zeros(10)
        self._thd = np.zeros(10)
        self._stance = {int(ph): np.array(stance_legs(ph), dtype=np.bool_) for ph in Phase}
        # pinocchio's CoM results as numpy views (eigenpy references; each attribute read costs ~1 us)
        self._com0, self._vcom0 = self.data.com[0], self.data.vcom[0]
        K.warm_up()

    def step_actuator(self, t: float, imu_acc: np.ndarray, imu_gyro: np.ndarray, phi: np.ndarray,
                      phidot: np.ndarray, contacts: np.ndarray, phase_hint: int | None = None) -> EstimatorOutput:
        """:meth:`step` from BEAR motor angles ``phi`` [rad] and velocities ``phidot`` [rad/s] (10, actuator space):
        converted to DH joint space by eqs. 2.114-2.117 (:mod:`bruce.model.actuator`). The map is linear, so
        filtering the joint velocities (in :meth:`step`) equals filtering the motor velocities (4.5) and mapping."""
        self._th[:] = 0.0
        joint_from_actuator_pos(np.ascontiguousarray(phi, dtype=float), self._th)
        joint_from_actuator_vel(np.ascontiguousarray(phidot, dtype=float), self._thd)
        return self.step(t, imu_acc, imu_gyro, self._th, self._thd, contacts, phase_hint)

    def step(self, t: float, imu_acc: np.ndarray, imu_gyro: np.ndarray, q_joints: np.ndarray,
             dq_joints: np.ndarray, contacts: np.ndarray, phase_hint: int | None = None) -> EstimatorOutput:
        """One estimator tick at time ``t`` [s]: IMU specific force [m/s^2] and rate [rad/s] (base frame), DH joint
        angles [rad] and velocities [rad/s] (10, right leg first), foot switches (4 bools: toe_r, heel_r, toe_l,
        heel_l), optional planner phase (:class:`bruce.control.contact.Phase`)."""
        p, o = self.params, self.out
        self._acc[:] = imu_acc
        self._gyr[:] = imu_gyro
        self._qj[:] = q_joints
        self._dqj[:] = dq_joints
        self._raw[:] = contacts
        if p.use_phase_hint and phase_hint is not None:
            legs = self._stance.get(phase_hint)     # bool arrays (a tuple's assignment costs ~0.5 us more)
            self._allow[:] = stance_legs(phase_hint) if legs is None else legs
        else:
            self._allow[:] = True
        # cf_step, then (if the input was accepted) the unnormalised quaternion of the new orientation
        ok = K.cf_tick(float(t), self._ws, self._bws, self._streak, self._prm, self._kin)
        m = self._misc.tolist()                         # one conversion for the four scalars
        o.bad_input = int(m[K.M_BAD_INPUT])
        if not ok:
            return o
        o.t = float(t)
        o.dt = m[K.M_DT]
        o.ticks = int(m[K.M_TICKS])
        o.dt_clamped = int(m[K.M_DT_CLAMPED])
        R = o.R_wb
        qt = o.quat_wb
        ws = self._ws
        # quat_xyzw(R, qt) in two kernels around its BLAS dot (ndarray.dot: the same ddot as ``@``, ~1.5 us less)
        K.pack_model_state_ws(ws, math.sqrt(qt.dot(qt)))
        np.dot(o.v_wb, R, out=self._vb3)                # numpy (BLAS) products kept: same bits as before (np.dot
        # is the dgemv of np.matmul: equal on 2e5 random cases of these shapes)
        # CoM: base-frame position and velocity (incl. w x c) from pinocchio, then to world
        pin.centerOfMass(self.model, self.data, self._qb, self._vb, False)
        np.dot(R, self._com0, out=self._Rc)
        np.dot(R, self._vcom0, out=self._Rv)
        K.com_outputs_ws(ws, o.omega)                   # also o.v[:3] = v_wb R
        return o
