"""Physics backends for the emulators: what moves the emulated motors and what the emulated IMU senses.

An emulated actuator turns its registers into a :class:`MotorDrive` (the torque law its firmware would run:
``tau = clip(tau_ff + kp (p_ref - p) + kd (v_ref - v), +-tau_max)`` in motor space, N*m), and asks the physics
backend for the motor state at the current time. A backend integrates its own dynamics between calls:

- :class:`RigidRotors` (default): independent rotors with inertia and viscous friction;
- a MuJoCo-backed backend (hardware-in-the-loop; written by the runtime) maps the drive to joint torques, steps the
  simulator and returns motor positions/velocities/torques; it must evaluate ``MotorDrive.torque(p, v)`` at every
  physics step, like the firmware's fast inner loop.

The IMU board emulator takes an :class:`ImuSource` callable ``(t_ns) -> (acc[3], gyro[3], contacts[4])``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from bruce import G0


@dataclass
class MotorDrive:
    """Per-motor torque law (motor space, arrays of length n)."""

    tau_ff: np.ndarray
    p_ref: np.ndarray
    v_ref: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def off(cls, n: int) -> "MotorDrive":
        z = np.zeros(n)
        return cls(z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy())

    def torque(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        tau = self.tau_ff + self.kp * (self.p_ref - p) + self.kd * (self.v_ref - v)
        return np.clip(tau, -self.tau_max, self.tau_max)


@dataclass
class MotorState:
    p: np.ndarray
    v: np.ndarray
    tau: np.ndarray


class PhysicsBackend(Protocol):
    def exchange(self, t_ns: int, drive: MotorDrive) -> MotorState:
        """Advance to ``t_ns`` under the drive in force until now, latch ``drive`` for what follows, return the
        state at ``t_ns``."""


class RigidRotors:
    """n independent rotors: ``J a = tau - b v``, semi-implicit Euler in substeps of ``dt`` [s]; the time advanced
    per call is capped at ``max_gap_s`` (an emulator stalled by the OS does not integrate a huge step)."""

    def __init__(self, n: int, p0: np.ndarray | None = None, inertia: float = 0.01, friction: float = 0.05,
                 dt: float = 2.5e-4, max_gap_s: float = 0.05) -> None:
        self.n = n
        self.p = np.zeros(n) if p0 is None else np.array(p0, dtype=float)
        self.v = np.zeros(n)
        self.tau = np.zeros(n)
        self.inertia = inertia
        self.friction = friction
        self.dt = dt
        self.max_gap_s = max_gap_s
        self._drive = MotorDrive.off(n)
        self._t_ns: int | None = None
        self.frozen = False  # True: positions never move (value-exact tests)

    def exchange(self, t_ns: int, drive: MotorDrive) -> MotorState:
        if self._t_ns is not None and not self.frozen:
            gap = min((t_ns - self._t_ns) * 1e-9, self.max_gap_s)
            steps = int(gap / self.dt)
            d = self._drive
            for _ in range(steps):
                self.tau = d.torque(self.p, self.v)
                self.v += self.dt * (self.tau - self.friction * self.v) / self.inertia
                self.p += self.dt * self.v
        elif self.frozen:
            self.tau = drive.torque(self.p, self.v)
        self._t_ns = t_ns
        self._drive = drive
        return MotorState(self.p.copy(), self.v.copy(), self.tau.copy())


ImuSource = Callable[[int], tuple[np.ndarray, np.ndarray, np.ndarray]]


def static_imu(gravity: float = G0, contacts: tuple[bool, ...] = (True, True, True, True)) -> ImuSource:
    """An IMU at rest, z up (specific force +g on z), with the given foot switches."""
    acc = np.array([0.0, 0.0, gravity])
    c = np.array(contacts, dtype=bool)

    def src(_t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return acc, np.zeros(3), c

    return src
