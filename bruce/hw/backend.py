"""The actuator backend interface shared by the BEAR (serial) and MIT (CAN) backends.

Everything here is in actuator ("motor") space, one entry per motor in the backend's configured order (for BRUCE:
the 10 leg actuators, right leg first, i.e. BEAR IDs 1..10): position [rad], velocity [rad/s], torque [N*m] at the
actuator output. Mapping to DH joint space is the driver's business (:mod:`bruce.hw.joint_map`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


class HardwareError(RuntimeError):
    """A device is missing, misconfigured or faulted; the message names the device and what is wrong."""


@dataclass
class ActuatorCommand:
    """One cycle's command. ``tau`` is the feed-forward torque [N*m]; ``p``/``v`` the position [rad] / velocity
    [rad/s] goals used only when the backend runs its actuators' own PD ("force" mode, gains from config)."""

    tau: np.ndarray
    p: np.ndarray
    v: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "ActuatorCommand":
        return cls(np.zeros(n), np.zeros(n), np.zeros(n))


@dataclass
class ActuatorMeasurement:
    """One cycle's readings. ``fresh[k]`` is False when motor k did not answer this cycle (then its values are the
    last good ones, never fabricated); ``err`` holds each motor's last status/error byte (0 = never heard);
    ``t_ns`` is the monotonic time the cycle completed."""

    p: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    fresh: np.ndarray
    err: np.ndarray
    t_ns: int = 0
    estop: bool = False
    faulted: bool = False
    fault_reason: str = ""


@dataclass
class MotorCounters:
    """Per-motor health: replies accepted, cycles without a reply (``timeouts``), retries spent on it,
    consecutive misses, and counts of each error bit seen."""

    ok: int = 0
    timeouts: int = 0
    retries: int = 0
    consecutive_misses: int = 0
    err_bits: dict[str, int] = field(default_factory=dict)
    clamped: int = 0

    def as_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "timeouts": self.timeouts, "retries": self.retries,
                "consecutive_misses": self.consecutive_misses, "err_bits": dict(self.err_bits),
                "clamped": self.clamped}


class ActuatorBackend(Protocol):
    """What the hardware driver needs from a bus of actuators (BEAR chain or CAN bus)."""

    n: int
    names: tuple[str, ...]

    def start(self) -> dict[str, object]:
        """Find every motor, write and verify its configuration, program its watchdog (motors stay disabled).
        Raises :class:`HardwareError` naming what is missing or wrong. Returns a report."""

    def enable(self) -> None:
        """Zero the goals (hold the present pose), then enable every motor; verified. Raises HardwareError."""

    def cycle(self, cmd: ActuatorCommand) -> ActuatorMeasurement:
        """One bounded bus cycle: send ``cmd``, read every motor. Never blocks longer than its deadline."""

    def damp(self) -> None:
        """Put every reachable motor into its own (hardware) damping, latched. Bounded time, never raises."""

    def disable(self) -> None:
        """Disable every reachable motor (zero torque). Bounded time, never raises."""

    def health(self) -> dict[str, object]:
        """Counters (bus-level and per motor) as plain JSON-able data."""

    def close(self) -> None:
        ...
