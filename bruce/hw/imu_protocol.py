"""IMU / foot-contact board ("BRUCE_SENSE" Pico firmware) wire protocol (pure; reference section 7).

Board -> host data frame, 29 bytes::

    FF 1B | ax ay az (f32 LE, m/s^2) | wx wy wz (f32 LE, rad/s) | CONTACT | CHK | FE

``CHK = ~(sum(bytes[1..26])) & 0xFF``. CONTACT bit 0 right toe, 1 right heel, 2 left toe, 3 left heel, bits 4-6
zero, bit 7 always 1; ``0xFF`` marks a calibration frame carrying the biases instead of measurements.

Host -> board command, 5 bytes: ``FF 03 CMD CHK FE`` with ``CMD = (cooling & 0x0F) << 2 | (mode & 3)`` and
``CHK = ~(3 + CMD) & 0xFF``.

Axes are the IMU's raw axes (the robot treats the IMU frame as the base frame).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

FRAME_LEN = 29
START = 0xFF
END = 0xFE
LEN_BYTE = 27
CONTACT_CALIBRATION = 0xFF
LEGACY_HEADER = b"\xff\xff\x33"  # the superseded 54-byte firmware (reported, never parsed)
CONTACT_NAMES = ("toe_r", "heel_r", "toe_l", "heel_l")
COOLING_MAX = 10
_F6 = struct.Struct("<6f")


class ImuMode(IntEnum):
    IDLE = 0
    NOMINAL = 1
    RESET = 2
    CALIBRATION = 3


def frame_checksum(body: bytes | bytearray | memoryview) -> int:
    return (~sum(body)) & 0xFF


@dataclass(frozen=True)
class ImuFrame:
    """One decoded data frame. ``acc`` [m/s^2] and ``gyro`` [rad/s] in IMU axes; ``contact`` 4 booleans in the
    order of :data:`CONTACT_NAMES`; ``calibration`` True for a bias frame (then acc/gyro are the biases)."""

    acc: tuple[float, float, float]
    gyro: tuple[float, float, float]
    contact: tuple[bool, bool, bool, bool]
    calibration: bool = False

    @property
    def contact_byte(self) -> int:
        if self.calibration:
            return CONTACT_CALIBRATION
        return 0x80 | sum(1 << k for k, c in enumerate(self.contact) if c)


def encode_frame(acc, gyro, contact=(False, False, False, False), calibration: bool = False) -> bytes:
    """The 29-byte data frame (used by the emulator and tests)."""
    cb = CONTACT_CALIBRATION if calibration else 0x80 | sum(1 << k for k, c in enumerate(contact) if c)
    body = bytes((LEN_BYTE,)) + _F6.pack(*acc, *gyro) + bytes((cb,))
    return bytes((START,)) + body + bytes((frame_checksum(body), END))


def decode_contact(cb: int) -> tuple[bool, bool, bool, bool] | None:
    """Contact booleans of a contact byte, or None when bit 7 is clear or bits 4-6 are set (invalid)."""
    if not cb & 0x80 or cb & 0x70:
        return None
    return (bool(cb & 1), bool(cb & 2), bool(cb & 4), bool(cb & 8))


def decode_frame(buf: bytes | bytearray | memoryview) -> ImuFrame | None:
    """Decode exactly 29 bytes; None unless header, length, checksum, tail, contact byte and finiteness all hold."""
    if len(buf) != FRAME_LEN or buf[0] != START or buf[1] != LEN_BYTE or buf[28] != END:
        return None
    if frame_checksum(buf[1:27]) != buf[27]:
        return None
    vals = _F6.unpack_from(buf, 2)
    if not all(math.isfinite(v) for v in vals):
        return None
    cb = buf[26]
    if cb == CONTACT_CALIBRATION:
        return ImuFrame(vals[:3], vals[3:], (False,) * 4, True)
    contact = decode_contact(cb)
    if contact is None:
        return None
    return ImuFrame(vals[:3], vals[3:], contact, False)


def encode_command(mode: int, cooling: int = 0) -> bytes:
    """The 5-byte command frame. ``cooling`` outside 0..10 is sent as 0 (as the vendor host does)."""
    if not 0 <= int(mode) <= 3:
        raise ValueError(f"bad IMU board mode {mode}")
    c = int(cooling) if 0 <= int(cooling) <= COOLING_MAX else 0
    cmd = ((c & 0x0F) << 2) | (int(mode) & 0x03)
    return bytes((START, 0x03, cmd, (~(0x03 + cmd)) & 0xFF, END))


def decode_command(buf: bytes | bytearray) -> tuple[int, int] | None:
    """``(mode, cooling)`` of a 5-byte command frame, or None if invalid (used by the emulator)."""
    if len(buf) != 5 or buf[0] != START or buf[1] != 0x03 or buf[4] != END:
        return None
    if (~(0x03 + buf[2])) & 0xFF != buf[3]:
        return None
    return buf[2] & 0x03, (buf[2] >> 2) & 0x0F


class ImuParser:
    """Incremental, resynchronising parser of the board's byte stream (boot text, garbage, partial frames).

    A candidate starts at 0xFF followed by 27; it is accepted only if :func:`decode_frame` accepts all 29 bytes,
    otherwise exactly one byte is discarded and the scan resumes. Never raises on any input. Counters:
    ``garbage_bytes``, ``bad_frames`` (candidates with a correct start and length byte that failed),
    ``frames``, ``legacy_seen`` (the superseded firmware's header ``FF FF 33`` was seen).
    """

    __slots__ = ("_buf", "garbage_bytes", "bad_frames", "frames", "legacy_seen")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.bad_frames = 0
        self.frames = 0
        self.legacy_seen = False

    def reset(self) -> None:
        self.garbage_bytes += len(self._buf)
        self._buf.clear()

    def feed(self, data: bytes | bytearray) -> list[ImuFrame]:
        buf = self._buf
        buf += data
        out: list[ImuFrame] = []
        while True:
            i = buf.find(b"\xff\x1b")
            if i < 0:
                if LEGACY_HEADER in buf:
                    self.legacy_seen = True
                keep = 1 if buf and buf[-1] == START else 0
                self.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if i:
                if LEGACY_HEADER in buf[: i + 2]:
                    self.legacy_seen = True
                self.garbage_bytes += i
                del buf[:i]
            if len(buf) < FRAME_LEN:
                return out
            fr = decode_frame(buf[:FRAME_LEN])
            if fr is None:
                self.bad_frames += 1
                self.garbage_bytes += 1
                del buf[:1]
                continue
            out.append(fr)
            self.frames += 1
            del buf[:FRAME_LEN]
