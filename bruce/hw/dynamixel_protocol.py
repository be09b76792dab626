"""Dynamixel protocol 2.0 (pure: bytes in, bytes out; no I/O, no clocks), as the arms' servos speak it.

Packet (instruction host -> servo, status servo -> host)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERR] | P0 .. Pn-1 | CRC_L CRC_H

- ``LEN`` = bytes after it: INST (+ ERR for a status, whose INST is 0x55) + parameters after stuffing + 2 (CRC);
- CRC-16 (polynomial 0x8005, initial 0, not reflected, no final xor) over every byte from the first FF up to the
  last parameter, *after* stuffing;
- byte stuffing: wherever ``FF FF FD`` would appear from INST on (the two bytes before INST count), one extra
  ``FD`` follows it, so the header pattern never occurs inside a packet; the receiver removes it.
- instructions: PING 0x01, READ 0x02 (addr u16, len u16), WRITE 0x03 (addr u16, data), REG_WRITE 0x04, ACTION
  0x05, FACTORY_RESET 0x06, REBOOT 0x08, SYNC_READ 0x82 (addr, len, IDs), SYNC_WRITE 0x83 (addr, len, then per ID:
  ID + len bytes), BULK_READ 0x92; ID 0xFE is broadcast;
- status ERR byte: bit 7 "alert" (the servo has a hardware error: read Hardware Error Status, address 70), bits
  0-6 a result code (1 result fail, 2 instruction, 3 CRC, 4 data range, 5 data length, 6 data limit, 7 access).

The control table is the X-series one (XM430 family: position 0..4095 per turn, velocity 0.229 rpm per unit,
current 2.69 mA per unit); values are little-endian, signed where the quantity is.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC
STATUS = 0x55
MAX_PACKET_LEN = 1024  # LEN above this is not a packet (the vendor library's receive limit)


class Inst(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    BULK_READ = 0x92


class Result(IntEnum):
    """The low 7 bits of a status packet's ERR byte."""

    OK = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7


ALERT = 0x80


class HwError(IntFlag):
    """Hardware Error Status (address 70) bits."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


def hw_error_names(bits: int) -> list[str]:
    return [b.name.lower() for b in HwError if bits & b]


@dataclass(frozen=True)
class Item:
    """One control-table entry: address, size in bytes, signed, EEPROM (writable only with torque off),
    read-only."""

    addr: int
    size: int
    signed: bool = False
    eeprom: bool = False
    read_only: bool = False


TABLE: dict[str, Item] = {
    "model_number": Item(0, 2, eeprom=True, read_only=True),
    "firmware_version": Item(6, 1, eeprom=True, read_only=True),
    "id": Item(7, 1, eeprom=True),
    "baud_rate": Item(8, 1, eeprom=True),
    "return_delay_time": Item(9, 1, eeprom=True),  # units of 2 us
    "drive_mode": Item(10, 1, eeprom=True),
    "operating_mode": Item(11, 1, eeprom=True),  # 3 = position
    "homing_offset": Item(20, 4, signed=True, eeprom=True),
    "temperature_limit": Item(31, 1, eeprom=True),  # deg C
    "max_voltage_limit": Item(32, 2, eeprom=True),
    "min_voltage_limit": Item(34, 2, eeprom=True),
    "current_limit": Item(38, 2, eeprom=True),
    "velocity_limit": Item(44, 4, eeprom=True),
    "max_position_limit": Item(48, 4, eeprom=True),
    "min_position_limit": Item(52, 4, eeprom=True),
    "shutdown": Item(63, 1, eeprom=True),  # which HwError bits switch the torque off
    "torque_enable": Item(64, 1),
    "led": Item(65, 1),
    "status_return_level": Item(68, 1),
    "hardware_error_status": Item(70, 1, read_only=True),
    "position_d_gain": Item(80, 2),
    "position_i_gain": Item(82, 2),
    "position_p_gain": Item(84, 2),
    "goal_current": Item(102, 2, signed=True),
    "goal_velocity": Item(104, 4, signed=True),
    "profile_acceleration": Item(108, 4),
    "profile_velocity": Item(112, 4),
    "goal_position": Item(116, 4, signed=True),
    "moving": Item(122, 1, read_only=True),
    "present_current": Item(126, 2, signed=True, read_only=True),
    "present_velocity": Item(128, 4, signed=True, read_only=True),
    "present_position": Item(132, 4, signed=True, read_only=True),
    "present_input_voltage": Item(144, 2, read_only=True),
    "present_temperature": Item(146, 1, read_only=True),
}
STATE_BLOCK = (126, 10)  # present current (2), velocity (4), position (4): one contiguous sync read
TABLE_SIZE = 662  # the X-series table ends at 661 (indirect data)


def _crc_table() -> list[int]:
    out = []
    for byte in range(256):
        c = byte << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return out


_CRC = _crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, MSB first, init 0) of ``data``."""
    t = _CRC
    for b in data:
        crc = ((crc << 8) ^ t[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(prefix2: bytes, body: bytes) -> bytes:
    """``body`` (INST onwards) with an FD added after every FF FF FD; ``prefix2`` are the two bytes before it."""
    out = bytearray()
    a, b = prefix2[0], prefix2[1]
    for x in body:
        out.append(x)
        if x == 0xFD and a == 0xFF and b == 0xFF:
            out.append(0xFD)
        a, b = b, x
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Inverse of :func:`stuff` (the LEN bytes before a body never end in FF FF, so they need no prefix):
    ``FF FF FD FD`` -> ``FF FF FD``."""
    out = bytearray()
    k, n = 0, len(body)
    while k < n:
        x = body[k]
        out.append(x)
        if x == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF and k + 1 < n and body[k + 1] == 0xFD:
            k += 1  # drop the stuffed FD
        k += 1
    return bytes(out)


def _packet(ident: int, body: bytes) -> bytes:
    if not 0 <= ident <= BROADCAST_ID:
        raise ValueError(f"bad id {ident}")
    # LEN counts the stuffed body; the stuffing rule looks at the two bytes before INST, which are LEN's: a LEN
    # ending in FF FF would be > 0xFEFF, far above any real packet, so stuffing never depends on LEN itself
    stuffed = stuff(b"\x00\x00", body)
    n = len(stuffed) + 2
    if n > MAX_PACKET_LEN:
        raise ValueError(f"packet too long: LEN {n}")
    pkt = HEADER + bytes((ident, n & 0xFF, n >> 8)) + stuffed
    c = crc16(pkt)
    return pkt + bytes((c & 0xFF, c >> 8))


def encode_instruction(ident: int, inst: int, params: bytes = b"") -> bytes:
    return _packet(ident, bytes((inst,)) + params)


def encode_status(ident: int, err: int, params: bytes = b"") -> bytes:
    return _packet(ident, bytes((STATUS, err & 0xFF)) + params)


def u16(x: int) -> bytes:
    return bytes((x & 0xFF, (x >> 8) & 0xFF))


def encode_read(ident: int, addr: int, length: int) -> bytes:
    return encode_instruction(ident, Inst.READ, u16(addr) + u16(length))


def encode_write(ident: int, addr: int, data: bytes) -> bytes:
    return encode_instruction(ident, Inst.WRITE, u16(addr) + data)


def encode_sync_read(ids: list[int], addr: int, length: int) -> bytes:
    return encode_instruction(BROADCAST_ID, Inst.SYNC_READ, u16(addr) + u16(length) + bytes(ids))


def encode_sync_write(addr: int, length: int, rows: dict[int, bytes]) -> bytes:
    body = u16(addr) + u16(length)
    for i, d in rows.items():
        if len(d) != length:
            raise ValueError("sync write: every row must be `length` bytes")
        body += bytes((i,)) + d
    return encode_instruction(BROADCAST_ID, Inst.SYNC_WRITE, body)


def to_bytes(item: Item, value: int) -> bytes:
    return int(value).to_bytes(item.size, "little", signed=item.signed)


def from_bytes(item: Item, data: bytes | bytearray) -> int:
    return int.from_bytes(bytes(data[: item.size]), "little", signed=item.signed)


class Packet(NamedTuple):
    """One CRC-valid packet, unstuffed: ``inst`` is the instruction (0x55 for a status), ``params`` what follows
    it (for a status: ERR then data)."""

    ident: int
    inst: int
    params: bytes


class BadCrc(NamedTuple):
    """A complete packet whose CRC does not match (the servo it addresses answers with result code 3)."""

    ident: int


class PacketParser:
    """Incremental splitter of a byte stream into packets, resynchronising on garbage (drops one byte and rescans
    after any header that does not lead to a CRC-valid packet). Never raises. ``feed`` returns
    :class:`Packet` and :class:`BadCrc` items in stream order."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.crc_errors = 0
        self.packets = 0

    def feed(self, data: bytes) -> list[Packet | BadCrc]:
        buf = self._buf
        buf += data
        out: list[Packet | BadCrc] = []
        pos = 0
        n = len(buf)
        while True:
            i = buf.find(HEADER, pos)
            if i < 0:
                keep = min(3, n - pos)
                while keep and not HEADER.startswith(bytes(buf[n - keep:])):
                    keep -= 1
                self.garbage_bytes += n - pos - keep
                pos = n - keep
                break
            self.garbage_bytes += i - pos
            pos = i
            if n - pos < 7:
                break
            ln = buf[pos + 5] | (buf[pos + 6] << 8)
            if ln < 3 or ln > MAX_PACKET_LEN or buf[pos + 4] == 0xFF:
                self.garbage_bytes += 1
                pos += 1
                continue
            end = pos + 7 + ln
            if end > n:
                break
            c = buf[end - 2] | (buf[end - 1] << 8)
            if crc16(memoryview(buf)[pos:end - 2]) != c:
                self.crc_errors += 1
                out.append(BadCrc(buf[pos + 4]))
                self.garbage_bytes += 1
                pos += 1
                continue
            body = unstuff(bytes(buf[pos + 7:end - 2]))
            out.append(Packet(buf[pos + 4], body[0], body[1:]))
            self.packets += 1
            pos = end
        if pos:
            del buf[:pos]
        return out


def result_name(err: int) -> str:
    code = err & 0x7F
    try:
        return Result(code).name.lower()
    except ValueError:
        return f"unknown_{code}"
