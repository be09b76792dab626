"""The IMU / foot-contact board emulated on a pseudo-terminal (hardware-protocols.md section 7).

Behaviour: boot text on the port, then IDLE (no frames); NOMINAL streams 29-byte frames at ``rate_hz`` from an
:data:`bruce.hw.physics.ImuSource` (bias subtracted); commands are read every ``nominal_cmd_period_s`` in NOMINAL
(1 s on the real board) and ~10 ms otherwise, the last valid one wins; RESET returns to IDLE; CALIBRATION runs the
bias handshake of section 7.6 (bias frame, averaging, new-bias frame, save) with the firmware's 15 s timeouts.
Faults (:class:`bruce.hw.faults.Faults`): ``corrupt`` (per byte), ``drop`` and ``garbage`` (per frame), ``dead``.
"""

from __future__ import annotations

import time

import numpy as np

from bruce import G0
from bruce.hw import imu_protocol as ip
from bruce.hw.faults import Faults
from bruce.hw.physics import ImuSource, static_imu
from bruce.hw.pty_device import PtyDevice

BOOT_TEXT = b"Pinging IMU ...\r\nPinging IMU Succeed.\r\n"
_CAL_WAIT_BIAS, _CAL_AVERAGING, _CAL_WAIT_SAVE = 1, 2, 3


class ImuBoardEmulator(PtyDevice):
    idle_s = 0.001

    def __init__(self, source: ImuSource | None = None, faults: Faults | None = None, rate_hz: float = 1000.0,
                 nominal_cmd_period_s: float = 1.0, calibration_samples: int = 200,
                 cal_timeout_s: float = 15.0, boot_text: bool = True) -> None:
        super().__init__()
        self.source = source if source is not None else static_imu()
        self.faults = faults if faults is not None else Faults()
        self.period_ns = int(1e9 / rate_hz)
        self.cmd_period_ns = int(nominal_cmd_period_s * 1e9)
        self.cal_samples = calibration_samples
        self.cal_timeout_ns = int(cal_timeout_s * 1e9)
        self.mode = ip.ImuMode.IDLE
        self.cooling = 0
        self.acc_bias = np.zeros(3)
        self.gyro_bias = np.zeros(3)
        self.saved_bias: tuple[np.ndarray, np.ndarray] | None = None
        self.frames_sent = 0
        self.commands = 0
        self._rx = bytearray()
        self._next_tx = 0
        self._next_cmd = 0
        self._cal_step = 0
        self._cal_deadline = 0
        self._cal_acc = np.zeros(3)
        self._cal_gyro = np.zeros(3)
        self._cal_n = 0
        self._boot = boot_text

    def on_bytes(self, data: bytes, t_ns: int) -> None:
        self._rx += data
        if len(self._rx) > 4096:
            del self._rx[:-4096]

    def _read_commands(self) -> int | None:
        """The last valid command frame in the RX buffer (then the buffer is discarded), as the firmware does."""
        buf, last = self._rx, None
        for i in range(len(buf) - 4):
            c = ip.decode_command(buf[i: i + 5])
            if c is not None:
                last = c
        self._rx.clear()
        if last is None:
            return None
        self.commands += 1
        self.cooling = last[1]
        return last[0]

    def _frame(self, acc, gyro, contact, calibration: bool = False) -> None:
        f = self.faults
        if f.dead or f.hit("drop"):
            return
        pkt = ip.encode_frame(tuple(float(x) for x in acc), tuple(float(x) for x in gyro),
                              tuple(bool(c) for c in contact), calibration)
        if f.hit("garbage"):
            pkt = f.garbage_bytes() + pkt
        self.send(f.corrupt_bytes(pkt))
        self.frames_sent += 1

    def on_idle(self, t_ns: int) -> None:
        if self._boot:
            self.send(BOOT_TEXT)
            self._boot = False
        if t_ns >= self._next_cmd:
            self._next_cmd = t_ns + (self.cmd_period_ns if self.mode == ip.ImuMode.NOMINAL else 10_000_000)
            cmd = self._read_commands()
            if cmd is not None:
                self._command(cmd, t_ns)
        if self.mode == ip.ImuMode.NOMINAL and t_ns >= self._next_tx:
            late = (t_ns - self._next_tx) // self.period_ns if self._next_tx else 0
            self._next_tx = (t_ns if late > 5 else self._next_tx or t_ns) + self.period_ns
            acc, gyro, contact = self.source(t_ns)
            self._frame(np.asarray(acc) - self.acc_bias, np.asarray(gyro) - self.gyro_bias, contact)
        elif self.mode == ip.ImuMode.CALIBRATION:
            self._calibrate_tick(t_ns)

    def emit_now(self) -> None:
        """Send one data frame of the current source state now, from the caller's thread (lockstep HIL: a fresh
        sample is in the port before the driver polls). Only in NOMINAL, like the streamed frames."""
        with self._lock:
            if self.mode == ip.ImuMode.NOMINAL:
                acc, gyro, contact = self.source(time.monotonic_ns())
                self._frame(np.asarray(acc) - self.acc_bias, np.asarray(gyro) - self.gyro_bias, contact)

    def _command(self, mode: int, t_ns: int) -> None:
        if self.mode == ip.ImuMode.CALIBRATION:
            if mode != ip.ImuMode.CALIBRATION:
                self.mode, self._cal_step = ip.ImuMode.IDLE, 0
                return
            if self._cal_step == _CAL_WAIT_BIAS:
                self._cal_step, self._cal_n = _CAL_AVERAGING, 0
                self._cal_acc[:] = 0.0
                self._cal_gyro[:] = 0.0
            elif self._cal_step == _CAL_WAIT_SAVE:
                self.saved_bias = (self.acc_bias.copy(), self.gyro_bias.copy())
                self.mode, self._cal_step = ip.ImuMode.IDLE, 0
            return
        if mode == ip.ImuMode.RESET:
            self.mode = ip.ImuMode.IDLE
        elif mode == ip.ImuMode.CALIBRATION:
            self.mode, self._cal_step = ip.ImuMode.CALIBRATION, _CAL_WAIT_BIAS
            self._cal_deadline = t_ns + self.cal_timeout_ns
            self._frame(self.acc_bias, self.gyro_bias, (False,) * 4, calibration=True)
        else:
            if mode == ip.ImuMode.NOMINAL and self.mode != ip.ImuMode.NOMINAL:
                self._next_tx = 0
            self.mode = ip.ImuMode(mode)

    def _calibrate_tick(self, t_ns: int) -> None:
        if self._cal_step == _CAL_AVERAGING:
            acc, gyro, _ = self.source(t_ns)
            self._cal_acc += acc
            self._cal_gyro += gyro
            self._cal_n += 1
            if self._cal_n >= self.cal_samples:
                self.acc_bias = self._cal_acc / self._cal_n - np.array([0.0, 0.0, G0])  # z up: g removed
                self.gyro_bias = self._cal_gyro / self._cal_n
                self._cal_step = _CAL_WAIT_SAVE
                self._cal_deadline = t_ns + self.cal_timeout_ns
                self._frame(self.acc_bias, self.gyro_bias, (False,) * 4, calibration=True)
        elif t_ns > self._cal_deadline:
            self.mode, self._cal_step = ip.ImuMode.IDLE, 0


def wait_until(cond, timeout_s: float) -> bool:
    """Poll ``cond()`` every millisecond until it is true or ``timeout_s`` passes (a helper for tests)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.001)
    return bool(cond())
