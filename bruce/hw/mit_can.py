"""The "MIT mini-cheetah" CAN motor protocol (pure; widely used by open motor controllers).

Frames (8-byte classic CAN, standard IDs):

- special commands to the motor's ID: ``FF FF FF FF FF FF FF FC`` enter motor mode, ``... FD`` exit motor mode,
  ``... FE`` set the current position as zero;
- command to the motor's ID, 8 bytes, big-endian bit fields: position 16 bits, velocity 12, kp 12, kd 12,
  feed-forward torque 12::

      b0 = p[15:8]  b1 = p[7:0]  b2 = v[11:4]  b3 = v[3:0]<<4 | kp[11:8]  b4 = kp[7:0]
      b5 = kd[11:4] b6 = kd[3:0]<<4 | t[11:8]  b7 = t[7:0]

- reply to the host's ID, 6 bytes (more are allowed and ignored): motor id, position 16 bits, velocity 12,
  third field 12: ``b0 = id, b1 b2 = p, b3 = v[11:4], b4 = v[3:0]<<4 | x[11:8], b5 = x[7:0]``.

Each field maps linearly ``[min, max] -> [0, 2^bits - 1]`` with per-motor limits (:class:`MitLimits`); values are
clamped to the range before packing. Units: rad, rad/s, N*m/rad, N*m*s/rad, N*m, A (motor output side).

Firmware variants (:data:`VARIANTS`, chosen in config/hardware.toml ``[can] variant``) differ in what the bytes
mean, not in the layout:

- ``"mini-cheetah"``, the original mini-cheetah motor firmware and its host code: the reply's third field is the
  output torque (+-``t_max``, 18 N*m), velocity full scale +-65 rad/s, float -> integer by truncation; a command
  that arrives before enter-motor-mode is dropped (never executed later), extended-ID frames are not for it;
- ``"current-reply"``, the motor family the first driver followed: the third field is the q-axis current
  (+-``i_max``, 40 A), velocity +-45 rad/s, rounding to nearest; a command sent before enter-motor-mode is stored and
  executed at enter (a 3 N*m feed-forward then spins the motor up at once), extended-ID frames are answered.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ENTER_MOTOR_MODE = bytes((0xFF,) * 7 + (0xFC,))
EXIT_MOTOR_MODE = bytes((0xFF,) * 7 + (0xFD,))
SET_ZERO = bytes((0xFF,) * 7 + (0xFE,))
SPECIAL = {ENTER_MOTOR_MODE: "enter", EXIT_MOTOR_MODE: "exit", SET_ZERO: "zero"}


@dataclass(frozen=True)
class MitVariant:
    """What one firmware family makes of the MIT frames (see the module docstring)."""

    name: str
    reply_field: Literal["torque", "current"]
    truncate: bool  # float -> integer: truncation (True) or rounding to nearest
    store_before_enter: bool  # a command before enter-motor-mode: stored and executed at enter (True) or dropped
    extended_ids: bool  # extended-ID frames to the motor's number are answered


VARIANTS: dict[str, MitVariant] = {
    "mini-cheetah": MitVariant("mini-cheetah", "torque", truncate=True, store_before_enter=False,
                               extended_ids=False),
    "current-reply": MitVariant("current-reply", "current", truncate=False, store_before_enter=True,
                                extended_ids=True),
}


@dataclass(frozen=True)
class MitLimits:
    """Scaling ranges of one motor's fields (symmetric for p, v, t, i; kp, kd from 0) and its firmware's
    float -> integer rule (``truncate``)."""

    p_max: float
    v_max: float
    kp_max: float
    kd_max: float
    t_max: float
    i_max: float
    truncate: bool


def float_to_uint(x: float, lo: float, hi: float, bits: int, truncate: bool = False) -> int:
    """Clamp ``x`` to ``[lo, hi]`` and map it to ``0 .. 2^bits - 1`` (truncated, or rounded to nearest)."""
    x = min(max(float(x), lo), hi) if x == x else lo  # NaN -> lo (never sent as garbage)
    top = (1 << bits) - 1
    u = (x - lo) * top / (hi - lo)
    return int(u) if truncate else int(round(u))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return lo + u * (hi - lo) / ((1 << bits) - 1)


def resolution(lo: float, hi: float, bits: int) -> float:
    """Quantisation step of a field [its unit]."""
    return (hi - lo) / ((1 << bits) - 1)


def pack_command(lim: MitLimits, p: float, v: float, kp: float, kd: float, t: float) -> bytes:
    """The 8-byte command (values clamped to the motor's limits)."""
    tr = lim.truncate
    pi = float_to_uint(p, -lim.p_max, lim.p_max, 16, tr)
    vi = float_to_uint(v, -lim.v_max, lim.v_max, 12, tr)
    kpi = float_to_uint(kp, 0.0, lim.kp_max, 12, tr)
    kdi = float_to_uint(kd, 0.0, lim.kd_max, 12, tr)
    ti = float_to_uint(t, -lim.t_max, lim.t_max, 12, tr)
    return bytes((pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (kpi >> 8), kpi & 0xFF,
                  kdi >> 4, ((kdi & 0xF) << 4) | (ti >> 8), ti & 0xFF))


def unpack_command(lim: MitLimits, d: bytes) -> tuple[float, float, float, float, float]:
    """``(p, v, kp, kd, t)`` of an 8-byte command (the emulator's side)."""
    if len(d) != 8:
        raise ValueError("MIT command must be 8 bytes")
    pi = (d[0] << 8) | d[1]
    vi = (d[2] << 4) | (d[3] >> 4)
    kpi = ((d[3] & 0xF) << 8) | d[4]
    kdi = (d[5] << 4) | (d[6] >> 4)
    ti = ((d[6] & 0xF) << 8) | d[7]
    return (uint_to_float(pi, -lim.p_max, lim.p_max, 16), uint_to_float(vi, -lim.v_max, lim.v_max, 12),
            uint_to_float(kpi, 0.0, lim.kp_max, 12), uint_to_float(kdi, 0.0, lim.kd_max, 12),
            uint_to_float(ti, -lim.t_max, lim.t_max, 12))


def _third_max(lim: MitLimits, field: str) -> float:
    if field not in ("torque", "current"):
        raise ValueError(f"reply field must be 'torque' or 'current', got {field!r}")
    return lim.t_max if field == "torque" else lim.i_max


def pack_reply(lim: MitLimits, motor_id: int, p: float, v: float, x: float, field: str) -> bytes:
    """The 6-byte reply (the emulator's side); ``x`` is the torque [N*m] or current [A] as ``field`` says."""
    xm, tr = _third_max(lim, field), lim.truncate
    pi = float_to_uint(p, -lim.p_max, lim.p_max, 16, tr)
    vi = float_to_uint(v, -lim.v_max, lim.v_max, 12, tr)
    ii = float_to_uint(x, -xm, xm, 12, tr)
    return bytes((motor_id & 0xFF, pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (ii >> 8), ii & 0xFF))


def unpack_reply(lim: MitLimits, d: bytes | bytearray, field: str) -> tuple[int, float, float, float] | None:
    """``(motor_id, p, v, x)`` of a reply (``x`` torque or current as ``field`` says), or None when shorter than
    6 bytes."""
    xm = _third_max(lim, field)
    if len(d) < 6:
        return None
    pi = (d[1] << 8) | d[2]
    vi = (d[3] << 4) | (d[4] >> 4)
    ii = ((d[4] & 0xF) << 8) | d[5]
    return (d[0], uint_to_float(pi, -lim.p_max, lim.p_max, 16), uint_to_float(vi, -lim.v_max, lim.v_max, 12),
            uint_to_float(ii, -xm, xm, 12))
