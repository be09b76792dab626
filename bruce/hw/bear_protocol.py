"""BEAR actuator wire protocol (pure: bytes in, bytes out; no I/O, no clocks).

Framing (reference: hardware-protocols.md sections 2-4), Dynamixel-1.0 style with 32-bit little-endian registers:

- instruction packet (host -> BEAR): ``FF FF ID LEN INST P0..Pn-1 CHK``, ``LEN = n + 2``;
- status packet (BEAR -> host):      ``FF FF ID LEN ERR D0..Dm-1 CHK``, ``LEN = m + 2``;
- ``CHK = ~(ID + LEN + INST/ERR + sum(P)) & 0xFF``;
- BULK_COMM (0x12, broadcast ID 0xFE): ``M, (R<<4 | W), r1..rR, w1..wW, then per motor: id [W x 4 bytes]``;
  each listed motor answers with a status packet of ``4R`` data bytes when ``R > 0``.

:class:`FrameParser` is an incremental, resynchronising frame splitter used by both the driver (status packets)
and the emulator (instruction packets): the two share the same framing.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from enum import IntEnum
from typing import Iterable, Mapping, NamedTuple, Sequence

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_UNICAST_ID = 0xFC
MAX_LEN = 0xFF


class Inst(IntEnum):
    """Instruction codes (reference section 3)."""

    PING = 0x01
    READ_STAT = 0x02
    WRITE_STAT = 0x03
    READ_CFG = 0x04
    WRITE_CFG = 0x05
    SAVE_CFG = 0x06
    SET_POSI = 0x08
    BULK_COMM = 0x12


@dataclass(frozen=True)
class Register:
    """One 4-byte register: ``kind`` is ``"f"`` (float32) or ``"u"`` (uint32); ``table`` is ``"cfg"`` or ``"stat"``."""

    name: str
    addr: int
    kind: str
    table: str


_CFG = [
    ("id", 0x00, "u"), ("mode", 0x01, "u"), ("baudrate", 0x02, "u"), ("homing_offset", 0x03, "f"),
    ("p_gain_id", 0x04, "f"), ("i_gain_id", 0x05, "f"), ("d_gain_id", 0x06, "f"),
    ("p_gain_iq", 0x07, "f"), ("i_gain_iq", 0x08, "f"), ("d_gain_iq", 0x09, "f"),
    ("p_gain_velocity", 0x0A, "f"), ("i_gain_velocity", 0x0B, "f"), ("d_gain_velocity", 0x0C, "f"),
    ("p_gain_position", 0x0D, "f"), ("i_gain_position", 0x0E, "f"), ("d_gain_position", 0x0F, "f"),
    ("p_gain_force", 0x10, "f"), ("i_gain_force", 0x11, "f"), ("d_gain_force", 0x12, "f"),
    ("limit_acc_max", 0x13, "f"), ("limit_i_max", 0x14, "f"), ("limit_velocity_max", 0x15, "f"),
    ("limit_position_min", 0x16, "f"), ("limit_position_max", 0x17, "f"),
    ("min_voltage", 0x18, "f"), ("max_voltage", 0x19, "f"), ("watchdog_timeout", 0x1A, "u"),
    ("temp_limit_low", 0x1B, "f"), ("temp_limit_high", 0x1C, "f"),
]
_STAT = [
    ("torque_enable", 0x00, "u"), ("homing_complete", 0x01, "u"), ("goal_id", 0x02, "f"), ("goal_iq", 0x03, "f"),
    ("goal_velocity", 0x04, "f"), ("goal_position", 0x05, "f"), ("present_id", 0x06, "f"),
    ("present_iq", 0x07, "f"), ("present_velocity", 0x08, "f"), ("present_position", 0x09, "f"),
    ("input_voltage", 0x0A, "f"), ("winding_temperature", 0x0B, "f"), ("powerstage_temperature", 0x0C, "f"),
    ("ic_temperature", 0x0D, "f"), ("error_status", 0x0E, "u"), ("warning_status", 0x0F, "u"),
]

CFG: dict[str, Register] = {n: Register(n, a, k, "cfg") for n, a, k in _CFG}
"""Configuration registers by name (READ_CFG / WRITE_CFG, persisted by SAVE_CFG)."""
STAT: dict[str, Register] = {n: Register(n, a, k, "stat") for n, a, k in _STAT}
"""Status registers by name (READ_STAT / WRITE_STAT, volatile)."""
CFG_BY_ADDR: dict[int, Register] = {r.addr: r for r in CFG.values()}
STAT_BY_ADDR: dict[int, Register] = {r.addr: r for r in STAT.values()}


class Mode(IntEnum):
    """Config register ``mode``."""

    TORQUE = 0
    VELOCITY = 1
    POSITION = 2
    FORCE = 3


class TorqueEnable(IntEnum):
    """Status register ``torque_enable`` values."""

    DISABLED = 0
    ENABLED = 1
    ERROR = 2
    DAMPING = 3  # E-STOP / safe damping


class ErrBit(IntEnum):
    """Bits of the ERR byte of every status packet. Bit 7 is always 1 (0x80 = no error)."""

    COMMUNICATION = 0x01  # warning
    OVERHEAT = 0x02  # warning
    ABSOLUTE_POSITION = 0x04
    ESTOP = 0x08  # watchdog timeout or E-STOP (external line or torque_enable = 3)
    JOINT_LIMIT = 0x10
    HARDWARE_FAULT = 0x20
    INITIALIZATION = 0x40


ERR_OK = 0x80
WARNING_MASK = 0x03
FAULT_MASK = 0x7C


def checksum(body: bytes | bytearray | memoryview) -> int:
    """One's complement of the 8-bit sum of ``body`` (ID through the last parameter byte)."""
    return (~sum(body)) & 0xFF


def frame(ident: int, code: int, params: bytes = b"") -> bytes:
    """A complete packet ``FF FF ID LEN code params CHK``; ``code`` is INST (host) or ERR (status)."""
    n = len(params) + 2
    if n > MAX_LEN:
        raise ValueError(f"packet too long: LEN {n} > 255")
    if not 0 <= ident <= 0xFE:
        raise ValueError(f"bad id {ident}")
    body = bytes((ident, n, code)) + params
    return HEADER + body + bytes((checksum(body),))


def pack_value(reg: Register, value: float | int) -> bytes:
    """4 little-endian bytes of ``value`` typed by ``reg`` (uint32 values are rounded and range-checked)."""
    if reg.kind == "u":
        v = int(round(value))
        if not 0 <= v <= 0xFFFFFFFF:
            raise ValueError(f"{reg.name}: {value} out of uint32 range")
        return struct.pack("<I", v)
    return struct.pack("<f", float(value))


def unpack_value(reg: Register, data: bytes | memoryview) -> float | int:
    """Decode 4 little-endian bytes typed by ``reg``."""
    return struct.unpack("<I" if reg.kind == "u" else "<f", data)[0]


def encode_ping(ident: int) -> bytes:
    return frame(ident, Inst.PING)


def encode_save_cfg(ident: int) -> bytes:
    return frame(ident, Inst.SAVE_CFG)


def encode_read(ident: int, regs: Sequence[Register]) -> bytes:
    """READ_STAT or READ_CFG of several registers of one table (selected by the registers)."""
    table = _one_table(regs)
    inst = Inst.READ_CFG if table == "cfg" else Inst.READ_STAT
    return frame(ident, inst, bytes(r.addr for r in regs))


def encode_write(ident: int, values: Sequence[tuple[Register, float | int]]) -> bytes:
    """WRITE_STAT or WRITE_CFG of several ``(register, value)`` pairs of one table."""
    table = _one_table([r for r, _ in values])
    inst = Inst.WRITE_CFG if table == "cfg" else Inst.WRITE_STAT
    return frame(ident, inst, b"".join(bytes((r.addr,)) + pack_value(r, v) for r, v in values))


def _one_table(regs: Sequence[Register]) -> str:
    if not regs:
        raise ValueError("no registers")
    tables = {r.table for r in regs}
    if len(tables) != 1:
        raise ValueError("registers of one packet must belong to one table")
    return tables.pop()


def bulk_len(m: int, r: int, w: int) -> int:
    """LEN byte of a BULK_COMM packet of ``m`` motors, ``r`` read and ``w`` write registers."""
    return 4 + r + w + m * (1 + 4 * w)


def encode_bulk(ids: Sequence[int], read: Sequence[Register], write: Sequence[Register],
                values: Sequence[Sequence[float | int]] = ()) -> bytes:
    """BULK_COMM to ``ids``: read status registers ``read`` from each, write ``values[k]`` (one row per motor, in
    the order of ``write``) to motor ``ids[k]``."""
    m, r, w = len(ids), len(read), len(write)
    if not 0 <= r <= 15 or not 0 <= w <= 15:
        raise ValueError("bulk: at most 15 read and 15 write registers")
    if any(x.table != "stat" for x in (*read, *write)):
        raise ValueError("bulk: status registers only")
    if w and len(values) != m:
        raise ValueError("bulk: one row of write values per motor")
    out = bytearray((m, (r << 4) | w))
    out += bytes(x.addr for x in read) + bytes(x.addr for x in write)
    kinds = "".join(x.kind for x in write)
    st = _struct_for("B" + kinds)
    for k, ident in enumerate(ids):
        if w:
            row = values[k]
            if len(row) != w:
                raise ValueError("bulk: wrong number of write values")
            if "u" in kinds:
                row = [int(round(v)) if x.kind == "u" else float(v) for x, v in zip(write, row)]
            try:
                out += st.pack(ident, *row)
            except struct.error as e:
                raise ValueError(f"bulk: value out of range for motor {ident}: {e}") from None
        else:
            out.append(ident)
    return frame(BROADCAST_ID, Inst.BULK_COMM, bytes(out))


class BulkEncoder:
    """A precompiled BULK_COMM for a fixed ID list and register sets: :meth:`encode` packs only the values
    (row-major, ``len(ids) * len(write)`` numbers). Same bytes as :func:`encode_bulk`, a few times faster."""

    def __init__(self, ids: Sequence[int], read: Sequence[Register], write: Sequence[Register]) -> None:
        self.ids = tuple(ids)
        self.m, self.w = len(self.ids), len(write)
        head = encode_bulk(self.ids, read, write, [[0] * self.w] * self.m if self.w else ())
        self._prefix = head[: 7 + len(read) + len(write)]  # FF FF FE LEN 12 M RW regs
        self._body = struct.Struct("<" + ("B" + "".join(x.kind for x in write).replace("u", "I")) * self.m)
        self._ints = [x.kind == "u" for x in write]

    def encode(self, values: Sequence[float | int]) -> bytes:
        w = self.w
        if len(values) != self.m * w:
            raise ValueError("bulk: wrong number of write values")
        args: list[float | int] = []
        ints = self._ints
        for k, ident in enumerate(self.ids):
            args.append(ident)
            row = values[k * w: (k + 1) * w]
            if True in ints:
                row = [int(round(v)) if ints[j] else v for j, v in enumerate(row)]
            args.extend(row)
        try:
            body = self._body.pack(*args)
        except struct.error as e:
            raise ValueError(f"bulk: value out of range: {e}") from None
        pkt = self._prefix + body
        return pkt + bytes(((~sum(memoryview(pkt)[2:])) & 0xFF,))


def reply_size(n_regs: int) -> int:
    """Total bytes of a status packet carrying ``n_regs`` registers (``4R + 6``)."""
    return 4 * n_regs + 6


def encode_status(ident: int, err: int, data: bytes = b"") -> bytes:
    """A status packet (what a BEAR sends); used by the emulator and the tests."""
    return frame(ident, err, data)


def encode_status_values(ident: int, err: int, regs: Sequence[Register], vals: Sequence[float | int]) -> bytes:
    return encode_status(ident, err, b"".join(pack_value(r, v) for r, v in zip(regs, vals)))


class Frame(NamedTuple):
    """One checksum-valid packet: ``code`` is INST (instruction packet) or ERR (status packet)."""

    ident: int
    code: int
    payload: bytes

    def encode(self) -> bytes:
        return frame(self.ident, self.code, self.payload)


class FrameParser:
    """Incremental splitter of a byte stream into checksum-valid frames, resynchronising on garbage.

    Rules: a frame starts at ``FF FF``; the ID byte must not be 0xFF (``FF FF FF`` slides by one); LEN must be
    ``>= 2``; the whole ``LEN + 4`` bytes must be present; the checksum must match. Any failure discards exactly
    one byte and rescans, so a valid frame hidden behind garbage is still found. Never raises on any input.
    Counters: ``garbage_bytes`` (bytes discarded), ``checksum_errors``, ``frames``.
    """

    __slots__ = ("_buf", "garbage_bytes", "checksum_errors", "frames")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.checksum_errors = 0
        self.frames = 0

    def reset(self) -> int:
        """Drop buffered bytes (counted as garbage); returns how many were dropped."""
        n = len(self._buf)
        self.garbage_bytes += n
        self._buf.clear()
        return n

    @property
    def pending(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        """Append ``data`` and return every complete valid frame, in stream order."""
        buf = self._buf
        buf += data
        out: list[Frame] = []
        n = len(buf)
        pos = 0
        garbage = 0
        find = buf.find
        while True:
            i = find(HEADER, pos)
            if i < 0:
                # keep a trailing 0xFF: it may be the first header byte of the next chunk
                keep = 1 if n > pos and buf[n - 1] == 0xFF else 0
                garbage += n - pos - keep
                pos = n - keep
                break
            garbage += i - pos
            pos = i
            if n - pos < 4:
                break
            ident, ln = buf[pos + 2], buf[pos + 3]
            if ident == 0xFF or ln < 2:
                garbage += 1
                pos += 1
                continue
            end = pos + ln + 3  # index of CHK
            if end >= n:
                break
            if (~sum(buf[pos + 2: end])) & 0xFF != buf[end]:
                self.checksum_errors += 1
                garbage += 1
                pos += 1
                continue
            out.append(Frame(ident, buf[pos + 4], bytes(buf[pos + 5: end])))
            pos = end + 1
        if pos:
            del buf[:pos]
        self.garbage_bytes += garbage
        self.frames += len(out)
        return out


@dataclass(frozen=True)
class ErrorState:
    """Decoded ERR byte. ``valid`` is False when bit 7 is clear (such a reply is rejected)."""

    raw: int

    @property
    def valid(self) -> bool:
        return bool(self.raw & 0x80)

    @property
    def ok(self) -> bool:
        return self.raw == ERR_OK

    @property
    def faults(self) -> int:
        return self.raw & FAULT_MASK

    @property
    def warnings(self) -> int:
        return self.raw & WARNING_MASK

    @property
    def estop(self) -> bool:
        return bool(self.raw & ErrBit.ESTOP)

    def names(self) -> list[str]:
        """Names of the set bits (lower case), e.g. ``["estop", "joint_limit"]``."""
        if not self.valid:
            return ["invalid"]
        return [b.name.lower() for b in ErrBit if self.raw & b]


def decode_err(err: int) -> ErrorState:
    return ErrorState(err & 0xFF)


@lru_cache(maxsize=256)
def _struct_for(kinds: str) -> struct.Struct:
    return struct.Struct("<" + kinds.replace("u", "I"))


@lru_cache(maxsize=256)
def _regs_struct(regs: tuple[Register, ...]) -> struct.Struct:
    return _struct_for("".join(r.kind for r in regs))


def regs_struct(regs: Sequence[Register]) -> struct.Struct:
    """The little-endian ``struct.Struct`` decoding a payload of ``regs`` (cached)."""
    return _regs_struct(tuple(regs))


def decode_values(regs: Sequence[Register], payload: bytes) -> list[float | int] | None:
    """Register values of a status payload, or None when its length is not ``4 * len(regs)``."""
    if len(payload) != 4 * len(regs):
        return None
    return list(_regs_struct(tuple(regs)).unpack(payload))


REPLY_OK = "ok"


def classify_status(fr: Frame, n_regs: int, expected: Iterable[int], seen: Iterable[int]) -> str:
    """Judge a checksum-valid status packet against what a transaction expects.

    Returns ``"ok"``, or the reason for rejecting it: ``"bad_length"`` (data is not ``4 * n_regs`` bytes),
    ``"wrong_id"`` (not one of ``expected``), ``"duplicate"`` (already in ``seen``), ``"invalid_err"`` (ERR bit 7
    clear). Semantic checks after the checksum are what make a chance checksum match harmless.
    """
    if len(fr.payload) != 4 * n_regs:
        return "bad_length"
    if fr.ident not in expected:
        return "wrong_id"
    if fr.ident in seen:
        return "duplicate"
    if not fr.code & 0x80:
        return "invalid_err"
    return REPLY_OK


def wire_time_s(n_bytes: int, baud: int = 8_000_000) -> float:
    """Time on the wire of ``n_bytes`` bytes at 8N1."""
    return n_bytes * 10.0 / baud


def regs_by_names(table: Mapping[str, Register], names: Iterable[str]) -> list[Register]:
    return [table[n] for n in names]
