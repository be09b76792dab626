"""Sensor and actuator realism for the simulated BRUCE (``[realism]`` of config/sim.toml; off unless ``enabled``).

What the real robot's signals have that MuJoCo's do not, each switchable on its own:

IMU (ISM330DHCX, dissertation 4.3.1; registers in /work/shared/reference/hardware-protocols.md 7.5)
    White noise from the datasheet's noise densities (``accel_density`` [ug/sqrt(Hz)], ``gyro_density``
    [mdps/sqrt(Hz)]) over the output bandwidth ``imu_bandwidth_hz`` (ODR 1.66 kHz: about ODR / 2), divided by
    ``sqrt(imu_average)`` (the Pico firmware's 5-sample moving average); quantization to the LSB of the configured
    ranges (+-4 g: 1.197e-3 m/s^2, +-500 dps: 3.054e-4 rad/s); and a bias that starts at zero (the firmware's
    calibration at boot) and drifts as a random walk (``accel_bias_walk`` [m/s^2/sqrt(s)], ``gyro_bias_walk``
    [rad/s/sqrt(s)]; the datasheet gives no in-run stability figure: a stated assumption, docs/locomotion.md).
Encoders
    Joint positions quantized to ``2 pi / 2**encoder_bits`` and velocities as the BEAR computes them: the difference
    of two consecutive quantized positions over ``encoder_period`` (its 2 kHz sampling; dissertation 4.3.1: "pretty
    noisy"). Assumption: the quantization applies in joint space (BRUCE's BEARs drive the joints through linkages;
    the motor-side resolution maps to a comparable joint resolution).
Command latency
    ``latency_cycles`` driver ticks between a command's arrival and its application (one bus cycle on the robot).
Per-motor torque limits (``motor_limits``)
    The BEARs limit their own current, not the joints' torques: the hip roll and pitch are driven together through a
    differential and the knee and ankle through a linkage (:mod:`bruce.model.actuator`), so a joint torque within
    ``torque_max`` can need more than a motor gives, and two joints can together ask one motor for too much. Each
    physics step the applied joint torques are mapped to motor torques (``kappa = V^T tau``), clipped per motor to
    ``min(torque_max, torque_constant * iq_clamp)`` (the BEAR's peak torque and the host's current clamp,
    ``robot.toml [actuators]``: what :class:`bruce.hw.bear_driver.BearBackend` sends) and mapped back. The per-joint
    clamp of the command interpretation stays (the hardware driver has it too).
Perturbed plant (``perturbed_plant``)
    The simulated robot is not the controllers' model: the MuJoCo model is generated from
    :func:`bruce.sysid.perturb.perturb_robot` of ``plant_seed`` (masses x U(1 +- ``plant_mass_frac``), COMs moved
    ``plant_com_shift`` [m], principal second moments x log-U(``plant_inertia_range``)) and its leg joints get
    :func:`bruce.sysid.perturb.perturb_joints` of the same seed (armature x U(1 +- ``plant_armature_frac``), viscous
    damping [N m s/rad] and dry friction [N m] uniform in ``plant_damping_range`` / ``plant_friction_range``; the
    nominal model has neither). The controllers keep the nominal ``robot.toml``.

Frames: the IMU frame is the base frame; joint quantities are DH joint space. The random numbers come from their own
generator (``seed``), so a run with realism is deterministic and the ideal run is unchanged.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np
from numba import njit

from bruce import G0
from bruce.config import RobotConfig, load_toml
from bruce.errors import ConfigError, UserError
from bruce.model.actuator import actuator_from_joint_torque, joint_from_actuator_torque
from bruce.sysid.perturb import perturb_joints, perturb_robot

T = TypeVar("T")


@dataclass(frozen=True)
class RealismParams:
    enabled: bool = False
    imu: bool = True
    encoders: bool = True
    latency: bool = True
    motor_limits: bool = True
    perturbed_plant: bool = True
    accel_density: float = 0.0      # ug/sqrt(Hz)
    gyro_density: float = 0.0       # mdps/sqrt(Hz)
    imu_bandwidth_hz: float = 1.0
    imu_average: int = 1
    accel_lsb: float = 0.0          # m/s^2
    gyro_lsb: float = 0.0           # rad/s
    accel_bias_walk: float = 0.0    # m/s^2/sqrt(s)
    gyro_bias_walk: float = 0.0     # rad/s/sqrt(s)
    encoder_bits: int = 14
    encoder_period: float = 0.0005  # s
    latency_cycles: int = 1
    seed: int = 0
    plant_seed: int = 0
    plant_mass_frac: float = 0.0
    plant_com_shift: float = 0.0                       # m
    plant_inertia_range: tuple[float, float] = (1.0, 1.0)
    plant_armature_frac: float = 0.0
    plant_damping_range: tuple[float, float] = (0.0, 0.0)    # N m s/rad
    plant_friction_range: tuple[float, float] = (0.0, 0.0)   # N m

    @property
    def accel_std(self) -> float:
        """Per-sample accelerometer noise [m/s^2]."""
        return self.accel_density * 1e-6 * G0 * np.sqrt(self.imu_bandwidth_hz / self.imu_average)

    @property
    def gyro_std(self) -> float:
        """Per-sample gyro noise [rad/s]."""
        return np.deg2rad(self.gyro_density * 1e-3) * np.sqrt(self.imu_bandwidth_hz / self.imu_average)

    @property
    def encoder_step(self) -> float:
        """Joint angle per encoder count [rad]."""
        return 2.0 * np.pi / 2 ** self.encoder_bits


def parse_realism(d: dict[str, Any], **overrides: Any) -> RealismParams:
    """A :class:`RealismParams` from a ``[realism]`` table (every field required; ``overrides`` replace fields)."""
    known = set(RealismParams.__dataclass_fields__)
    bad = sorted(set(d) - known)
    missing = sorted(known - set(d))
    if bad or missing:
        raise ConfigError(f"sim.toml [realism]: unknown keys {bad}, missing keys {missing}")
    d = {**d, **overrides}
    try:
        for k in ("plant_inertia_range", "plant_damping_range", "plant_friction_range"):
            lo, hi = (float(x) for x in d[k])
            if not 0 <= lo <= hi or (k == "plant_inertia_range" and lo <= 0):
                raise ValueError(f"{k} must be [lo, hi] with 0 <= lo <= hi (inertia: lo > 0), got {d[k]}")
            d[k] = (lo, hi)
        p = RealismParams(**d)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"sim.toml [realism]: {e}") from None
    if not 0 <= p.plant_mass_frac < 1 or not 0 <= p.plant_armature_frac < 1 or p.plant_com_shift < 0:
        raise ConfigError("sim.toml [realism]: plant_mass_frac and plant_armature_frac in [0, 1), "
                          "plant_com_shift >= 0")
    if p.imu_bandwidth_hz <= 0 or p.imu_average < 1 or p.encoder_bits < 1 or p.encoder_period <= 0 \
            or p.latency_cycles < 0 or min(p.accel_density, p.gyro_density, p.accel_lsb, p.gyro_lsb,
                                           p.accel_bias_walk, p.gyro_bias_walk) < 0:
        raise ConfigError("sim.toml [realism]: densities, LSBs and walks >= 0, bandwidth > 0, average >= 1, "
                          "encoder bits >= 1, encoder period > 0, latency cycles >= 0")
    return p


def load_realism(path: str | None = None, switch: str | None = None, **overrides: Any) -> RealismParams:
    """``[realism]`` of config/sim.toml (or ``path``); ``switch`` ``"on"`` / ``"off"`` overrides ``enabled``
    (``bruce sim --realism``, carried to the driver process in the scenario's ``extra["realism"]``)."""
    d = load_toml(path or "sim")
    if "realism" not in d:
        raise ConfigError("sim.toml: missing [realism] table")
    if switch is not None:
        overrides = {**overrides, "enabled": realism_switch(switch)}
    return parse_realism(dict(d["realism"]), **overrides)


SWITCH = {"on": True, "off": False}


def realism_switch(text: str) -> bool:
    """``on`` / ``off`` -> ``enabled`` (anything else: a :class:`UserError`)."""
    if text not in SWITCH:
        raise UserError(f"--realism: expected on or off, got {text!r}")
    return SWITCH[text]


def motor_torque_max(robot: RobotConfig) -> float:
    """Per-motor torque limit [N m]: the BEAR's peak torque and the host's current clamp (Kt * iq_clamp)."""
    a = robot.actuators
    return min(a.torque_max, a.torque_constant * a.iq_clamp)


@njit(cache=True)
def clip_motor_torques(tau, limit, kappa):
    """Clip the DH joint torques ``tau`` (10, right leg first) in place so that every motor torque
    ``kappa = V^T tau`` lies in ``+-limit`` [N m]; ``kappa`` (10) is scratch and ends as the clipped motor torques.
    Unchanged (bit for bit) when no motor is over its limit."""
    actuator_from_joint_torque(tau, kappa)
    over = False
    for i in range(10):
        if kappa[i] > limit:
            kappa[i] = limit
            over = True
        elif kappa[i] < -limit:
            kappa[i] = -limit
            over = True
    if over:
        joint_from_actuator_torque(kappa, tau)
    return over


def plant(robot: RobotConfig, p: RealismParams) -> tuple[RobotConfig, dict[str, np.ndarray] | None]:
    """The simulated robot's config and leg-joint truth (``armature``, ``damping``, ``frictionloss``; 10 each,
    package order) for ``p``: the nominal ``robot`` and ``None`` unless the perturbed plant is on."""
    if not (p.enabled and p.perturbed_plant):
        return robot, None
    true = perturb_robot(robot, p.plant_seed, p.plant_mass_frac, p.plant_com_shift, p.plant_inertia_range)
    joints = perturb_joints(robot, p.plant_seed, p.plant_armature_frac, p.plant_damping_range,
                            p.plant_friction_range)
    return true, joints


def _quantize(x: np.ndarray, lsb: float) -> np.ndarray:
    return np.round(x / lsb) * lsb if lsb > 0 else x


class Delay(Generic[T]):
    """A FIFO of ``n`` items: :meth:`push` returns what was pushed ``n`` calls earlier (the first item until then)."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._q: deque[T] = deque()

    def push(self, item: T) -> T:
        if self.n == 0:
            return item
        self._q.append(item)
        return self._q.popleft() if len(self._q) > self.n else self._q[0]


class Realism:
    """The realism models of one simulated robot (stateful: bias walks, encoder history, command queue)."""

    def __init__(self, params: RealismParams) -> None:
        self.p = params
        self.rng = np.random.default_rng(params.seed)
        self.b_acc = np.zeros(3)
        self.b_gyr = np.zeros(3)
        self.commands: Delay = Delay(params.latency_cycles if params.enabled and params.latency else 0)

    @property
    def on(self) -> bool:
        return self.p.enabled

    @property
    def motor_limits(self) -> bool:
        """Whether the driver clips the applied torques per motor (:func:`clip_motor_torques`)."""
        return self.p.enabled and self.p.motor_limits

    def imu(self, acc: np.ndarray, gyr: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The IMU sample ``dt`` [s] after the previous one, from the true specific force [m/s^2] and rate [rad/s]
        (base frame): biased, noisy, quantized."""
        p = self.p
        if not (p.enabled and p.imu):
            return acc, gyr
        s = np.sqrt(max(dt, 0.0))
        self.b_acc += p.accel_bias_walk * s * self.rng.standard_normal(3)
        self.b_gyr += p.gyro_bias_walk * s * self.rng.standard_normal(3)
        a = acc + self.b_acc + p.accel_std * self.rng.standard_normal(3)
        g = gyr + self.b_gyr + p.gyro_std * self.rng.standard_normal(3)
        return _quantize(a, p.accel_lsb), _quantize(g, p.gyro_lsb)

    def encoders(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] quantized and velocities [rad/s] from the quantized positions one encoder period
        apart (the earlier one extrapolated back from the true velocity: the driver does not sample at 2 kHz)."""
        p = self.p
        if not (p.enabled and p.encoders):
            return q, dq
        qq = _quantize(q, p.encoder_step)
        q0 = _quantize(q - dq * p.encoder_period, p.encoder_step)
        return qq, (qq - q0) / p.encoder_period
