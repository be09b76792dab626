"""MIT-protocol CAN motors emulated on a python-can bus (``virtual`` in tests: the kernel here has no vcan).

Each motor answers every standard-ID frame addressed to it with a 6-byte state reply to the host ID; ``enter``/
``exit`` motor mode switch its torque on and off, ``zero`` re-references its position, an 8-byte command sets its
PD + feed-forward law (``tau = kp (p - p_m) + kd (v - v_m) + t``), evaluated by the physics backend. What the
firmware variant (``[can] variant``, :data:`bruce.hw.mit_can.VARIANTS`) changes: the reply's third field (torque or
current), truncation or rounding, a command before enter dropped or stored until enter, extended-ID frames ignored
or answered. Faults: ``drop`` and ``delay``
(per reply), ``wrong_id`` (reply carries an unknown motor ID), ``missing``, ``dead``.
"""

from __future__ import annotations

import threading
import time

import can
import numpy as np

from bruce.hw import mit_can as mc
from bruce.hw.faults import Faults
from bruce.hw.physics import MotorDrive, PhysicsBackend, RigidRotors
from bruce.hw.settings import CanSettings


def per_motor(value, n: int) -> list[float]:
    """A scalar or a list of n values from the settings, as n floats."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f"expected {n} per-motor values, got {len(value)}")
        return [float(v) for v in value]
    return [float(value)] * n


def limits_from_settings(s: CanSettings) -> list[mc.MitLimits]:
    n = len(s.ids)
    cols = [per_motor(getattr(s, k), n) for k in ("p_max", "v_max", "kp_max", "kd_max", "t_max", "i_max")]
    tr = mc.VARIANTS[s.variant].truncate
    return [mc.MitLimits(*row, truncate=tr) for row in zip(*cols)]


def virtual_bus(channel: str) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)


class CanMotorEmulator:
    def __init__(self, settings: CanSettings, physics: PhysicsBackend | None = None, faults: Faults | None = None,
                 channel: str = "bruce-emu") -> None:
        self.s = settings
        self.ids = tuple(settings.ids)
        self.index = {i: k for k, i in enumerate(self.ids)}
        self.limits = limits_from_settings(settings)
        self.variant = mc.VARIANTS[settings.variant]
        self.kt = per_motor(settings.kt, len(self.ids))
        self.physics = physics if physics is not None else RigidRotors(len(self.ids))
        self.faults = faults if faults is not None else Faults()
        self.bus = virtual_bus(channel)
        self.enabled = np.zeros(len(self.ids), bool)
        self.offset = np.zeros(len(self.ids))
        self.drive = MotorDrive.off(len(self.ids))
        self._tmax = np.array([lim.t_max for lim in self.limits])
        self.frames = 0
        self.dropped_before_enter = 0
        self.ignored_extended = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._state = self.physics.exchange(time.monotonic_ns(), self._drive())

    def start(self) -> "CanMotorEmulator":
        self._thread = threading.Thread(target=self._run, name="CanMotorEmulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.bus.shutdown()

    def _drive(self) -> MotorDrive:
        d = MotorDrive(self.drive.tau_ff.copy(), self.drive.p_ref + self.offset, self.drive.v_ref.copy(),
                       self.drive.kp.copy(), self.drive.kd.copy(), np.where(self.enabled, self._tmax, 0.0))
        return d

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.02)
                if msg is None or self.faults.dead:
                    continue
                with self._lock:
                    self._handle(msg)
        except BaseException as e:  # noqa: BLE001
            if not self._stop.is_set():
                self.error = e

    def _handle(self, msg: can.Message) -> None:
        ident = msg.arbitration_id
        k = self.index.get(ident)
        if k is None or ident in self.faults.missing:
            return
        if msg.is_extended_id and not self.variant.extended_ids:
            self.ignored_extended += 1
            return
        self.frames += 1
        data = bytes(msg.data)
        lim = self.limits[k]
        if data == mc.ENTER_MOTOR_MODE:
            self.enabled[k] = True  # with a stored command ("current-reply"), it acts from now on
        elif data == mc.EXIT_MOTOR_MODE:
            self.enabled[k] = False
            if not self.variant.store_before_enter:  # the next enter starts from a zero command
                self.drive.kp[k] = self.drive.kd[k] = self.drive.tau_ff[k] = 0.0
        elif data == mc.SET_ZERO:
            self.offset[k] = self._state.p[k]
        elif len(data) == 8:
            if self.enabled[k] or self.variant.store_before_enter:
                p, v, kp, kd, t = mc.unpack_command(lim, data)
                d = self.drive
                d.p_ref[k], d.v_ref[k], d.kp[k], d.kd[k], d.tau_ff[k] = p, v, kp, kd, t
            else:
                self.dropped_before_enter += 1
        else:
            return
        self._state = st = self.physics.exchange(time.monotonic_ns(), self._drive())
        f = self.faults
        if f.hit("drop"):
            return
        rid = ident if not f.hit("wrong_id") else (ident + 100) & 0xFF
        third = st.tau[k] if self.variant.reply_field == "torque" else st.tau[k] / self.kt[k]
        reply = mc.pack_reply(lim, rid, st.p[k] - self.offset[k], st.v[k], third, self.variant.reply_field)
        if f.hit("delay"):
            time.sleep(f.delay_s)
        self.bus.send(can.Message(arbitration_id=self.s.host_id, data=reply, is_extended_id=False))
