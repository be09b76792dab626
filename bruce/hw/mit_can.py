"""The "MIT mini-cheetah" CAN motor protocol (pure; widely used by open motor controllers).

Frames (8-byte classic CAN, standard IDs):

- special commands to the motor's ID: ``FF FF FF FF FF FF FF FC`` enter motor mode, ``... FD`` exit motor mode,
  ``... FE`` set the current position as zero;
- command to the motor's ID, 8 bytes, big-endian bit fields: position 16 bits, velocity 12, kp 12, kd 12,
  feed-forward torque 12::

      b0 = p[15:8]  b1 = p[7:0]  b2 = v[11:4]  b3 = v[3:0]<<4 | kp[11:8]  b4 = kp[7:0]
      b5 = kd[11:4] b6 = kd[3:0]<<4 | t[11:8]  b7 = t[7:0]

- reply to the host's ID, 6 bytes (more are allowed and ignored): motor id, position 16 bits, velocity 12,
  current 12: ``b0 = id, b1 b2 = p, b3 = v[11:4], b4 = v[3:0]<<4 | i[11:8], b5 = i[7:0]``.

Each field maps linearly ``[min, max] -> [0, 2^bits - 1]`` with per-motor limits (:class:`MitLimits`); values are
clamped to the range before packing. Units: rad, rad/s, N*m/rad, N*m*s/rad, N*m, A (motor output side).
"""

from __future__ import annotations

from dataclasses import dataclass

ENTER_MOTOR_MODE = bytes((0xFF,) * 7 + (0xFC,))
EXIT_MOTOR_MODE = bytes((0xFF,) * 7 + (0xFD,))
SET_ZERO = bytes((0xFF,) * 7 + (0xFE,))
SPECIAL = {ENTER_MOTOR_MODE: "enter", EXIT_MOTOR_MODE: "exit", SET_ZERO: "zero"}


@dataclass(frozen=True)
class MitLimits:
    """Scaling ranges of one motor's fields (symmetric for p, v, t, i; kp, kd from 0)."""

    p_max: float = 12.5
    v_max: float = 45.0
    kp_max: float = 500.0
    kd_max: float = 5.0
    t_max: float = 18.0
    i_max: float = 40.0


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Clamp ``x`` to ``[lo, hi]`` and map it to ``0 .. 2^bits - 1`` (rounded to nearest)."""
    x = min(max(float(x), lo), hi) if x == x else lo  # NaN -> lo (never sent as garbage)
    top = (1 << bits) - 1
    return int(round((x - lo) * top / (hi - lo)))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return lo + u * (hi - lo) / ((1 << bits) - 1)


def resolution(lo: float, hi: float, bits: int) -> float:
    """Quantisation step of a field [its unit]."""
    return (hi - lo) / ((1 << bits) - 1)


def pack_command(lim: MitLimits, p: float, v: float, kp: float, kd: float, t: float) -> bytes:
    """The 8-byte command (values clamped to the motor's limits)."""
    pi = float_to_uint(p, -lim.p_max, lim.p_max, 16)
    vi = float_to_uint(v, -lim.v_max, lim.v_max, 12)
    kpi = float_to_uint(kp, 0.0, lim.kp_max, 12)
    kdi = float_to_uint(kd, 0.0, lim.kd_max, 12)
    ti = float_to_uint(t, -lim.t_max, lim.t_max, 12)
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


def pack_reply(lim: MitLimits, motor_id: int, p: float, v: float, i: float) -> bytes:
    """The 6-byte reply (the emulator's side)."""
    pi = float_to_uint(p, -lim.p_max, lim.p_max, 16)
    vi = float_to_uint(v, -lim.v_max, lim.v_max, 12)
    ii = float_to_uint(i, -lim.i_max, lim.i_max, 12)
    return bytes((motor_id & 0xFF, pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (ii >> 8), ii & 0xFF))


def unpack_reply(lim: MitLimits, d: bytes | bytearray) -> tuple[int, float, float, float] | None:
    """``(motor_id, p, v, i)`` of a reply, or None when shorter than 6 bytes."""
    if len(d) < 6:
        return None
    pi = (d[1] << 8) | d[2]
    vi = (d[3] << 4) | (d[4] >> 4)
    ii = ((d[4] & 0xF) << 8) | d[5]
    return (d[0], uint_to_float(pi, -lim.p_max, lim.p_max, 16), uint_to_float(vi, -lim.v_max, lim.v_max, 12),
            uint_to_float(ii, -lim.i_max, lim.i_max, 12))
