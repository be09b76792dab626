"""Byte layout of a blackboard segment: a fixed header, a self-describing dtype text, then the payload.

All integers little-endian. Offsets (bytes)::

      0  u64  magic  b"BRUCESHM"
      8  u32  layout version (LAYOUT_VERSION)
     12  u32  payload offset (multiple of 64)
     16  u32  payload size (bytes, = dtype.itemsize)
     20  u32  schema version (0 for an ad-hoc dtype)
     24  u8[16] schema hash (blake2b of the dtype description, see :func:`dtype_hash`)
     40  char[32] schema name (NUL padded; "" for an ad-hoc dtype)
     72  u32  dtype text offset (= HEADER_SIZE), 76 u32 dtype text length (JSON of numpy's dtype descr)
     80  i64  created, wall clock ns (time.time_ns) -- for display only
     88  i32  writer pid (0: no writer attached), 92 u32 flags (FLAG_*)
     96  u64  writer start time (clock ticks since boot, /proc/<pid>/stat field 22): pid-reuse guard
    104  u32  history: slots of the history ring (0: none), 108 u32 slot size (bytes, multiple of 64)
    128  u64  seq: seqlock counter, odd while a write is in progress, +2 per record   (cache line 2: writer-hot)
    136  u32  futex word: low 32 bits of seq after each publish (FUTEX_WAIT/WAKE target)
    144  i64  t_stamp_ns of the last record (monotonic, or simulated time in lockstep runs)
    152  i64  t_mono_ns: time.monotonic_ns() when the last record was written (age / rate in ``bruce shm ls``)
    160  u64  write count (records published since creation)
    168  i64  heartbeat, monotonic ns (every write, and Segment.heartbeat())
    192  u32  waiters: number of readers blocked in wait_newer                       (cache line 4: reader-hot)
    256  dtype text (JSON), then zero padding up to the payload offset
    payload offset: the latest record; then (history > 0) the ring, from the next multiple of 64: ``history`` slots
    of [u64 seq (odd while written), i64 t_stamp_ns, record], the record of seq 2k in slot (k - 1) % history
    (a reader that wakes late drains the records it missed from it: ``Segment.read_since``).
"""

from __future__ import annotations

import hashlib
import json
import struct

from typing import Any, Mapping, cast

import numpy as np

MAGIC = b"BRUCESHM"
LAYOUT_VERSION = 1
HEADER_SIZE = 256
ALIGN = 64

OFF_MAGIC = 0
OFF_LAYOUT = 8
OFF_PAYLOAD_OFF = 12
OFF_PAYLOAD_SIZE = 16
OFF_SCHEMA_VERSION = 20
OFF_SCHEMA_HASH = 24
OFF_SCHEMA_NAME = 40
OFF_DESCR_OFF = 72
OFF_DESCR_LEN = 76
OFF_CREATED = 80
OFF_PID = 88
OFF_FLAGS = 92
OFF_START = 96
OFF_RING_N = 104
OFF_SLOT_SIZE = 108
SLOT_HEADER = 16
OFF_SEQ = 128
OFF_FUTEX = 136
OFF_T_STAMP = 144
OFF_T_MONO = 152
OFF_WRITE_COUNT = 160
OFF_HEARTBEAT = 168
OFF_WAITERS = 192

SCHEMA_NAME_LEN = 32
FLAG_CLOSED = 1  # the last writer closed it cleanly (pid is then 0)

_STATIC = struct.Struct("<8sIIII16s32sIIq")  # magic .. created (offsets 0..87)


def record_fields(dtype: np.dtype) -> Mapping[str, tuple[np.dtype, int]]:
    """``dtype.fields`` of a structured dtype: field name -> (field dtype, byte offset). numpy's stubs key it by
    ``LiteralString`` and allow None; a blackboard record's dtype is always structured."""
    fields = dtype.fields
    if fields is None:
        raise TypeError(f"blackboard records need a structured dtype, got {dtype}")
    return cast("Mapping[str, tuple[np.dtype, int]]", fields)


def dtype_text(dtype: np.dtype) -> str:
    """JSON text of ``dtype`` that :func:`dtype_from_text` turns back into an equal dtype (offsets included)."""
    d = np.dtype(dtype)
    fields = record_fields(d)
    names = list(d.names or ())
    spec: dict[str, Any] = {
        "names": names, "formats": [fields[n][0].str if fields[n][0].shape == () else
                                    [fields[n][0].base.str, list(fields[n][0].shape)] for n in names],
        "offsets": [fields[n][1] for n in names], "itemsize": d.itemsize}
    return json.dumps(spec, separators=(",", ":"))


def dtype_from_text(text: str) -> np.dtype:
    """Inverse of :func:`dtype_text`."""
    spec = json.loads(text)
    fmts = [f if isinstance(f, str) else (f[0], tuple(f[1])) for f in spec["formats"]]
    return np.dtype({"names": spec["names"], "formats": fmts, "offsets": spec["offsets"],
                     "itemsize": spec["itemsize"]})


def dtype_hash(dtype: np.dtype) -> bytes:
    """16-byte hash of a dtype's full description (field names, types, shapes, byte order, offsets, size)."""
    return hashlib.blake2b(dtype_text(dtype).encode(), digest_size=16).digest()


def payload_offset(descr_len: int) -> int:
    return (HEADER_SIZE + descr_len + ALIGN - 1) // ALIGN * ALIGN


def slot_size(itemsize: int) -> int:
    """Bytes of one history slot: its 16-byte header and a record, rounded up to 64."""
    return (SLOT_HEADER + itemsize + ALIGN - 1) // ALIGN * ALIGN


def ring_offset(payload_off: int, payload_size: int) -> int:
    """Offset of the first history slot: the first multiple of 64 after the latest record."""
    return (payload_off + payload_size + ALIGN - 1) // ALIGN * ALIGN


def segment_size(dtype: np.dtype, history: int = 0) -> int:
    """Total bytes of a segment holding one record of ``dtype`` and a ring of ``history`` more."""
    off = payload_offset(len(dtype_text(dtype).encode()))
    n = np.dtype(dtype).itemsize
    return ring_offset(off, n) + history * slot_size(n) if history > 0 else off + n


def write_static(buf: memoryview, dtype: np.dtype, schema_name: str, schema_version: int, created_ns: int,
                 history: int = 0) -> None:
    """Fill the static part of a fresh header (magic last, so a half-written header never looks valid)."""
    text = dtype_text(dtype).encode()
    off = payload_offset(len(text))
    name = schema_name.encode()[:SCHEMA_NAME_LEN]
    packed = _STATIC.pack(b"\0" * 8, LAYOUT_VERSION, off, np.dtype(dtype).itemsize, schema_version,
                          dtype_hash(dtype), name, HEADER_SIZE, len(text), created_ns)
    buf[0:_STATIC.size] = packed
    buf[HEADER_SIZE:HEADER_SIZE + len(text)] = text
    struct.pack_into("<II", buf, OFF_RING_N, history, slot_size(np.dtype(dtype).itemsize) if history > 0 else 0)
    buf[OFF_MAGIC:OFF_MAGIC + 8] = MAGIC


class HeaderInfo:
    """The static header of a mapped segment, decoded (no copy of the payload)."""

    __slots__ = ("magic_ok", "layout", "payload_off", "payload_size", "schema_version", "schema_hash",
                 "schema_name", "descr", "created_ns")

    def __init__(self, buf: memoryview) -> None:
        (magic, self.layout, self.payload_off, self.payload_size, self.schema_version, self.schema_hash, name,
         descr_off, descr_len, self.created_ns) = _STATIC.unpack_from(buf, 0)
        self.magic_ok = magic == MAGIC and self.layout == LAYOUT_VERSION
        self.schema_name = name.rstrip(b"\0").decode(errors="replace")
        ok = self.magic_ok and descr_off == HEADER_SIZE and descr_off + descr_len <= len(buf)
        self.descr = bytes(buf[descr_off:descr_off + descr_len]).decode(errors="replace") if ok else ""

    def dtype(self) -> np.dtype:
        return dtype_from_text(self.descr)

    def label(self) -> str:
        """``name v<version> #<hash8> (<size> B)``, the way error messages name a schema."""
        name = self.schema_name or "ad-hoc"
        return f"'{name}' v{self.schema_version} #{self.schema_hash.hex()[:8]} ({self.payload_size} B)"


def schema_label(name: str, version: int, dtype: np.dtype) -> str:
    """Same format as :meth:`HeaderInfo.label` for a schema we hold locally."""
    return f"'{name or 'ad-hoc'}' v{version} #{dtype_hash(dtype).hex()[:8]} ({np.dtype(dtype).itemsize} B)"


def read_i64(buf: memoryview, off: int) -> int:
    return struct.unpack_from("<q", buf, off)[0]


def read_u64(buf: memoryview, off: int) -> int:
    return struct.unpack_from("<Q", buf, off)[0]


def read_i32(buf: memoryview, off: int) -> int:
    return struct.unpack_from("<i", buf, off)[0]


def read_u32(buf: memoryview, off: int) -> int:
    return struct.unpack_from("<I", buf, off)[0]


def write_fmt(buf: memoryview, fmt: str, off: int, value: int) -> None:
    struct.pack_into(fmt, buf, off, value)
