"""Driver of the IMU / foot-contact board: non-blocking polling with receive timestamps and staleness.

:meth:`ImuBoard.poll` never waits: it drains what the port holds, parses it (resynchronising after boot text or
garbage), keeps the newest valid frame with the monotonic time it was received, and re-sends NOMINAL (with the
cooling speed) every ``keepalive_s``. A sample older than ``stale_s`` is reported stale; an old sample is never
handed out as a new one (:attr:`ImuSample.seq` only grows with new frames).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bruce import G0
from bruce.hw import imu_protocol as ip
from bruce.hw.backend import HardwareError
from bruce.hw.link import LinkError, SerialLink
from bruce.hw.settings import ImuSettings


@dataclass
class ImuSample:
    """Newest IMU reading. ``acc`` [m/s^2] and ``gyro`` [rad/s] in IMU (= base) axes; ``contact`` (toe_r, heel_r,
    toe_l, heel_l); ``t_ns`` when it was received; ``seq`` counts frames received; ``stale`` is set by poll."""

    acc: np.ndarray
    gyro: np.ndarray
    contact: np.ndarray
    t_ns: int
    seq: int
    stale: bool = True


ACC_LIMIT = 4 * G0 * 1.25  # m/s^2: the ISM330DHCX runs at +-4 g [HP 7.5]; 25 % slack
GYRO_LIMIT = 500 * 3.14159265 / 180 * 1.25  # rad/s: +-500 dps [HP 7.5]; 25 % slack


def plausible(fr: ip.ImuFrame) -> bool:
    """A data frame within the sensor's configured ranges. The 8-bit additive checksum misses cancelling errors
    (two flips of the same bit in opposite directions); such a frame usually leaves the physical range."""
    return all(abs(a) <= ACC_LIMIT for a in fr.acc) and all(abs(w) <= GYRO_LIMIT for w in fr.gyro)


class ImuBoard:
    def __init__(self, link: SerialLink, settings: ImuSettings) -> None:
        self.link = link
        self.s = settings
        self.parser = ip.ImuParser()
        self.sample = ImuSample(np.zeros(3), np.zeros(3), np.zeros(4, bool), 0, 0, True)
        self.bias_frames: list[ip.ImuFrame] = []
        self._next_keepalive = 0
        self.link_errors = 0
        self.stale_polls = 0
        self.implausible = 0

    def send_mode(self, mode: int) -> None:
        self.link.write(ip.encode_command(mode, self.s.cooling))

    def poll(self, now_ns: int | None = None) -> ImuSample:
        """Drain the port (bounded: at most 64 reads), update and return the newest sample."""
        now = time.monotonic_ns() if now_ns is None else now_ns
        try:
            for _ in range(64):
                data = self.link.read_until(0)
                if not data:
                    break
                t_rx = time.monotonic_ns()
                for fr in self.parser.feed(data):
                    if fr.calibration:
                        self.bias_frames.append(fr)
                        continue
                    if not plausible(fr):
                        self.implausible += 1
                        continue
                    s = self.sample
                    s.acc = np.array(fr.acc)
                    s.gyro = np.array(fr.gyro)
                    s.contact = np.array(fr.contact, dtype=bool)
                    s.t_ns = t_rx
                    s.seq += 1
            if now >= self._next_keepalive:
                self._next_keepalive = now + int(self.s.keepalive_s * 1e9)
                self.send_mode(ip.ImuMode.NOMINAL)
        except LinkError:
            self.link_errors += 1
        self.sample.stale = self.sample.seq == 0 or (time.monotonic_ns() - self.sample.t_ns) > self.s.stale_s * 1e9
        if self.sample.stale:
            self.stale_polls += 1
        if self.parser.legacy_seen:
            raise HardwareError(f"{self.link.port}: legacy BRUCE_SENSE firmware (54-byte frames); flash BRUCE-OP's")
        return self.sample

    def start(self) -> dict[str, object]:
        """Send NOMINAL and wait for valid frames; check the accelerometer noise (RESET and retry once)."""
        s = self.s
        for attempt in range(2):
            self.link.flush_input()
            self.send_mode(ip.ImuMode.NOMINAL)
            self._next_keepalive = time.monotonic_ns() + int(s.keepalive_s * 1e9)
            seq0 = self.sample.seq
            acc = []
            t_end = time.monotonic() + s.start_timeout_s
            while time.monotonic() < t_end and len(acc) < s.check_frames:
                before = self.sample.seq
                smp = self.poll()
                if smp.seq > before:
                    acc.append(smp.acc[0])
                time.sleep(0.0005)
            if self.sample.seq == seq0:
                raise HardwareError(f"IMU board on {self.link.port}: no valid frame within {s.start_timeout_s} s")
            std = float(np.std(acc)) if len(acc) > 1 else 0.0
            if std <= s.check_max_std:
                return {"frames": self.sample.seq - seq0, "accel_x_std": std, "garbage_bytes":
                        self.parser.garbage_bytes, "bad_frames": self.parser.bad_frames}
            self.send_mode(ip.ImuMode.RESET)
            time.sleep(0.5)
        raise HardwareError(f"IMU board on {self.link.port}: accelerometer noise {std:.3f} m/s^2 after RESET")

    def _wait_bias_frame(self, timeout_s: float) -> ip.ImuFrame:
        n0 = len(self.bias_frames)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            self.poll()
            if len(self.bias_frames) > n0:
                return self.bias_frames[-1]
            time.sleep(0.002)
        raise HardwareError(f"IMU board on {self.link.port}: no calibration frame within {timeout_s} s")

    def calibrate(self, confirm=lambda old, new: True) -> dict[str, object]:
        """The bias handshake (reference 7.6). ``confirm(old, new)`` decides whether to save the new biases.
        The IMU must lie flat, z up, and still."""
        t = self.s.calibration_timeout_s
        self._next_keepalive = 1 << 62  # no NOMINAL keepalive during the handshake
        self.send_mode(ip.ImuMode.IDLE)
        time.sleep(0.05)
        self.link.flush_input()
        self.send_mode(ip.ImuMode.CALIBRATION)
        old = self._wait_bias_frame(t)
        self.send_mode(ip.ImuMode.CALIBRATION)
        new = self._wait_bias_frame(t)
        out = {"old": {"acc": list(old.acc), "gyro": list(old.gyro)},
               "new": {"acc": list(new.acc), "gyro": list(new.gyro)}, "saved": False}
        if confirm(out["old"], out["new"]):
            self.send_mode(ip.ImuMode.CALIBRATION)
            out["saved"] = True
            time.sleep(0.05)
        self.send_mode(ip.ImuMode.IDLE)
        self._next_keepalive = 0
        return out

    def health(self) -> dict[str, object]:
        return {"frames": self.parser.frames, "garbage_bytes": self.parser.garbage_bytes,
                "bad_frames": self.parser.bad_frames, "stale_polls": self.stale_polls,
                "link_errors": self.link_errors, "implausible": self.implausible, "age_s": (time.monotonic_ns() - self.sample.t_ns) / 1e9
                if self.sample.seq else None}

    def stop(self) -> None:
        try:
            self.send_mode(ip.ImuMode.IDLE)
        except LinkError:
            pass

    def close(self) -> None:
        self.link.close()
