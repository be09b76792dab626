"""The CAN actuator backend: MIT-protocol motors on any python-can bus, interchangeable with the BEAR backend.

Per cycle: one 8-byte command per motor (torque mode: ``kp = kd = 0, t = tau``; force mode: the motor's own PD
with ``force_kp``/``force_kd`` from config around ``p``/``v``, plus ``t``), then replies are collected until every
motor answered or ``timeout_s`` passed. Damping: ``kp = 0, kd = force_kd, t = 0`` (the motor keeps damping if the
host dies, since it holds the last command; the protocol has no watchdog register). Counters as for BEAR.
The firmware variant (``[can] variant``) decides how the reply's third field becomes a torque (torque as sent, or
current times ``kt``) and how floats are packed (truncation or rounding); the driver enters motor mode only after
a zero command, so neither variant has a stale command to execute at enter.
"""

from __future__ import annotations

import time
from collections import Counter

import can
import numpy as np

from bruce.hw import mit_can as mc
from bruce.hw.backend import ActuatorCommand, ActuatorMeasurement, HardwareError, MotorCounters
from bruce.hw.can_emulator import limits_from_settings, per_motor
from bruce.hw.settings import CanSettings


def open_can_bus(s: CanSettings) -> can.BusABC:
    kw = {"bitrate": s.bitrate} if s.interface != "virtual" else {"receive_own_messages": False}
    try:
        return can.Bus(interface=s.interface, channel=s.channel, **kw)
    except (can.CanError, OSError, ValueError) as e:
        from bruce.errors import UserError

        raise UserError(f"cannot open CAN {s.interface}:{s.channel}: {e}") from None


class CanBackend:
    def __init__(self, bus: can.BusABC, settings: CanSettings, names: tuple[str, ...] | None = None,
                 mode: str = "torque") -> None:
        self.bus = bus
        self.s = settings
        self.ids = tuple(settings.ids)
        self.n = len(self.ids)
        self.names = names or tuple(f"can{i}" for i in self.ids)
        self.index = {i: k for k, i in enumerate(self.ids)}
        self.limits = limits_from_settings(settings)
        self.field = mc.VARIANTS[settings.variant].reply_field
        self.kt = np.array(per_motor(settings.kt, self.n))
        self.force_kp = np.array(per_motor(settings.force_kp, self.n))
        self.force_kd = np.array(per_motor(settings.force_kd, self.n))
        self.force = mode == "force"
        self.counters: Counter = Counter()
        self.motors = {i: MotorCounters() for i in self.ids}
        self._p = np.zeros(self.n)
        self._v = np.zeros(self.n)
        self._tau = np.zeros(self.n)
        self.enabled = False
        self.damped = False

    def _send(self, ident: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=ident, data=data, is_extended_id=False), timeout=self.s.timeout_s)
        except can.CanError:
            self.counters["send_errors"] += 1

    def _collect(self, expected: set[int], deadline_ns: int) -> set[int]:
        got: set[int] = set()
        while got != expected:
            left = (deadline_ns - time.monotonic_ns()) / 1e9
            if left <= 0:
                break
            msg = self.bus.recv(timeout=left)
            if msg is None:
                break
            r = mc.unpack_reply(self.limits[0], msg.data, self.field) if len(msg.data) >= 6 else None
            if r is None or msg.arbitration_id != self.s.host_id or msg.is_extended_id:
                self.counters["foreign_frames"] += 1
                continue
            ident = r[0]
            if ident not in expected:
                self.counters["wrong_id"] += 1
                continue
            if ident in got:
                self.counters["duplicate"] += 1
                continue
            k = self.index[ident]
            _, p, v, x = mc.unpack_reply(self.limits[k], msg.data, self.field)
            self._p[k], self._v[k], self._tau[k] = p, v, (x if self.field == "torque" else self.kt[k] * x)
            got.add(ident)
        return got

    def _exchange(self, frames: dict[int, bytes]) -> set[int]:
        while self.bus.recv(timeout=0) is not None:  # stale replies
            self.counters["stale_frames"] += 1
        for ident, data in frames.items():
            self._send(ident, data)
        got = self._collect(set(frames), time.monotonic_ns() + int(self.s.timeout_s * 1e9))
        for ident in frames:
            m = self.motors[ident]
            if ident in got:
                m.ok += 1
                m.consecutive_misses = 0
            else:
                m.timeouts += 1
                m.consecutive_misses += 1
        self.counters["cycles"] += 1
        return got

    def start(self) -> dict[str, object]:
        got: set[int] = set()
        for _ in range(3):
            got |= self._exchange({i: mc.EXIT_MOTOR_MODE for i in self.ids if i not in got})
            if len(got) == self.n:
                break
        missing = [i for i in self.ids if i not in got]
        if missing:
            raise HardwareError(f"CAN motors {missing} do not answer on {self.s.interface}:{self.s.channel}")
        return {"ids": list(self.ids), "mode": "force" if self.force else "torque", "watchdog": "none (protocol)"}

    def enable(self) -> None:
        # a zero command first: a firmware that stores commands until enter must not act on an old one
        self._exchange({i: mc.pack_command(self.limits[k], self._p[k], 0.0, 0.0, 0.0, 0.0)
                        for k, i in enumerate(self.ids)})
        got = self._exchange({i: mc.ENTER_MOTOR_MODE for i in self.ids})
        if len(got) != self.n:
            raise HardwareError(f"CAN motors {sorted(set(self.ids) - got)} did not confirm motor mode")
        self.enabled, self.damped = True, False

    def _frame(self, k: int, cmd: ActuatorCommand) -> bytes:
        lim = self.limits[k]
        if self.damped or not self.enabled:
            return mc.pack_command(lim, self._p[k], 0.0, 0.0, self.force_kd[k] if self.damped else 0.0, 0.0)
        t = float(np.clip(cmd.tau[k], -lim.t_max, lim.t_max))
        if t != cmd.tau[k]:
            self.motors[self.ids[k]].clamped += 1
        if self.force:
            return mc.pack_command(lim, cmd.p[k], cmd.v[k], self.force_kp[k], self.force_kd[k], t)
        return mc.pack_command(lim, 0.0, 0.0, 0.0, 0.0, t)

    def cycle(self, cmd: ActuatorCommand) -> ActuatorMeasurement:
        got = self._exchange({i: self._frame(k, cmd) for k, i in enumerate(self.ids)})
        fresh = np.array([i in got for i in self.ids])
        silent = [self.names[k] for k, i in enumerate(self.ids)
                  if self.motors[i].consecutive_misses >= self.s.max_consecutive_misses]
        return ActuatorMeasurement(self._p.copy(), self._v.copy(), self._tau.copy(), fresh,
                                   np.where(fresh, 0x80, 0), time.monotonic_ns(), estop=False,
                                   faulted=bool(silent), fault_reason=f"silent: {silent}" if silent else "")

    def damp(self) -> None:
        self.damped = True
        self._exchange({i: self._frame(k, ActuatorCommand.zeros(self.n)) for k, i in enumerate(self.ids)})

    def disable(self) -> None:
        self.enabled = False
        self._exchange({i: mc.EXIT_MOTOR_MODE for i in self.ids})

    def health(self) -> dict[str, object]:
        return {"bus": dict(self.counters), "motors": {str(i): m.as_dict() for i, m in self.motors.items()},
                "damped": self.damped}

    def close(self) -> None:
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001
            pass
