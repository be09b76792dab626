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

Frames: the IMU frame is the base frame; joint quantities are DH joint space. The random numbers come from their own
generator (``seed``), so a run with realism is deterministic and the ideal run is unchanged.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from bruce import G0
from bruce.config import load_toml
from bruce.errors import ConfigError

T = TypeVar("T")


@dataclass(frozen=True)
class RealismParams:
    enabled: bool = False
    imu: bool = True
    encoders: bool = True
    latency: bool = True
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
    try:
        p = RealismParams(**{**d, **overrides})
    except TypeError as e:
        raise ConfigError(f"sim.toml [realism]: {e}") from None
    if p.imu_bandwidth_hz <= 0 or p.imu_average < 1 or p.encoder_bits < 1 or p.encoder_period <= 0 \
            or p.latency_cycles < 0 or min(p.accel_density, p.gyro_density, p.accel_lsb, p.gyro_lsb,
                                           p.accel_bias_walk, p.gyro_bias_walk) < 0:
        raise ConfigError("sim.toml [realism]: densities, LSBs and walks >= 0, bandwidth > 0, average >= 1, "
                          "encoder bits >= 1, encoder period > 0, latency cycles >= 0")
    return p


def load_realism(path: str | None = None, **overrides: Any) -> RealismParams:
    """``[realism]`` of config/sim.toml (or ``path``)."""
    d = load_toml(path or "sim")
    if "realism" not in d:
        raise ConfigError("sim.toml: missing [realism] table")
    return parse_realism(dict(d["realism"]), **overrides)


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
