"""Records as protobuf messages: the well-known MCAP encoding of a bruce recording, exact to the byte.

MCAP: schema encoding ``protobuf`` (schema data: a serialized ``google.protobuf.FileDescriptorSet`` with one file
and one proto3 message ``bruce.<schema>``, :func:`descriptor_set`), message encoding ``protobuf``. Foxglove,
Lichtblick and PlotJuggler decode it from the schema in the file; so do ``mcap-protobuf-support`` and any
protobuf runtime. No protobuf package is needed to write it: the wire format is produced here.

The message of a dtype (field numbers in dtype order, from 1):

============  ==========================  =============================================================
numpy         proto3 type                 wire bytes
============  ==========================  =============================================================
f8 / f4       double / float              the record's own little-endian bytes (fixed64 / fixed32)
i8 / i4       sfixed64 / sfixed32         the record's own bytes
u8 / u4       fixed64 / fixed32           the record's own bytes
u1 / u2       uint32 (varint)             value < 128: the record's own low byte
i1 / i2       sint32 (zigzag varint)
b1            bool
S<n>          string                      the text up to its trailing NULs, invalid UTF-8 replaced
array         repeated (packed), row-major
============  ==========================  =============================================================

plus field ``raw_rest`` (number = fields + 1, ``bytes``): every byte of the record that no numeric field covers
(alignment padding and the text fields' raw bytes), in offset order. :func:`decode_record` puts the numeric
fields' values and ``raw_rest`` back at their offsets: the raw record, byte for byte (NaN payloads included).

Speed: for each dtype a gather index is computed once; a record whose one-byte varints are all < 128 (the usual
case) is encoded by one numpy fancy-index of its bytes and the constant tags; only text fields, i1/i2/u2/b1 and
u1 values >= 128 go through Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.shm import layout as L

SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"
PACKAGE = "bruce"
REST_FIELD = "raw_rest"

# descriptor.proto FieldDescriptorProto.Type
T_DOUBLE, T_FLOAT, T_FIXED64, T_FIXED32, T_BOOL, T_STRING, T_BYTES, T_UINT32, T_SFIXED32, T_SFIXED64, T_SINT32 = (
    1, 2, 6, 7, 8, 9, 12, 13, 15, 16, 17)
LABEL_OPTIONAL, LABEL_REPEATED = 1, 3
_FIXED = {"f8": T_DOUBLE, "f4": T_FLOAT, "i8": T_SFIXED64, "i4": T_SFIXED32, "u8": T_FIXED64, "u4": T_FIXED32}
_VARINT = {"u1": T_UINT32, "u2": T_UINT32, "i1": T_SINT32, "i2": T_SINT32, "b1": T_BOOL}


class ProtobufLayoutError(ValueError):
    """A dtype this encoding does not cover (big-endian or an unsupported field type)."""


def varint(n: int) -> bytes:
    """Protobuf base-128 varint of a non-negative int."""
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _tag(num: int, wire: int) -> bytes:
    return varint(num << 3 | wire)


def _ld(num: int, payload: bytes) -> bytes:
    """A length-delimited field."""
    return _tag(num, 2) + varint(len(payload)) + payload


def _zigzag(v: int) -> int:
    return (v << 1) ^ (v >> 63) if v < 0 else v << 1


@dataclass(frozen=True)
class _Field:
    name: str
    num: int
    code: str        # numpy kind + itemsize ("f8", "u1", "S16", ...)
    offset: int
    count: int       # elements (1 for a scalar)
    size: int        # bytes per element
    shaped: bool
    ptype: int


def _code(base: np.dtype) -> str:
    if base.kind == "S":
        return f"S{base.itemsize}"
    if base.itemsize > 1 and base.byteorder == ">":
        raise ProtobufLayoutError(f"big-endian field type {base.str} is not supported")
    return f"{base.kind}{base.itemsize}"


def _fields(dtype: np.dtype) -> list[_Field]:
    out = []
    for i, name in enumerate(dtype.names or ()):
        sub, off = dtype.fields[name][:2]
        base = sub.base
        code = _code(base)
        if code.startswith("S"):
            ptype = T_STRING
        elif code in _FIXED:
            ptype = _FIXED[code]
        elif code in _VARINT:
            ptype = _VARINT[code]
        else:
            raise ProtobufLayoutError(f"field {name}: numpy type {base.str} has no protobuf mapping here")
        n = int(np.prod(sub.shape)) if sub.shape else 1
        out.append(_Field(name, i + 1, code, off, n, base.itemsize, bool(sub.shape), ptype))
    return out


def message_name(schema: str) -> str:
    """The proto message name of a schema (``state`` -> ``state``; anything not an identifier -> ``_``)."""
    s = "".join(c if c.isalnum() or c == "_" else "_" for c in (schema or "record"))
    return s if not s[0].isdigit() else f"_{s}"


def descriptor_set(dtype: np.dtype, schema: str) -> bytes:
    """The serialized FileDescriptorSet of ``bruce.<schema>`` for ``dtype`` (the MCAP schema data)."""
    dtype = np.dtype(dtype)
    fields = _fields(dtype)
    body = _ld(1, message_name(schema).encode())
    for f in fields:
        fd = (_ld(1, f.name.encode()) + _tag(3, 0) + varint(f.num)
              + _tag(4, 0) + varint(LABEL_REPEATED if f.shaped else LABEL_OPTIONAL)
              + _tag(5, 0) + varint(f.ptype) + _ld(10, f.name.encode()))
        body += _ld(2, fd)
    rest = (_ld(1, REST_FIELD.encode()) + _tag(3, 0) + varint(len(fields) + 1) + _tag(4, 0) + varint(LABEL_OPTIONAL)
            + _tag(5, 0) + varint(T_BYTES) + _ld(10, REST_FIELD.encode()))
    body += _ld(2, rest)
    h = L.dtype_hash(dtype).hex()[:16]
    fdp = (_ld(1, f"bruce/{message_name(schema)}_{h}.proto".encode()) + _ld(2, PACKAGE.encode())
           + _ld(4, body) + _ld(12, b"proto3"))
    return _ld(1, fdp)


def full_name(schema: str) -> str:
    """The MCAP schema name: the message's full name."""
    return f"{PACKAGE}.{message_name(schema)}"


class RecordProtobuf:
    """Encodes raw records of one dtype to protobuf messages (see the module doc)."""

    def __init__(self, dtype: np.dtype) -> None:
        self.dtype = np.dtype(dtype)
        self.fields = _fields(self.dtype)
        covered = np.zeros(self.dtype.itemsize, bool)
        for f in self.fields:
            if f.ptype != T_STRING:
                covered[f.offset:f.offset + f.count * f.size] = True
        self.rest_offsets = np.flatnonzero(~covered)
        self._u1 = [f for f in self.fields if f.code == "u1"]
        self._slow = [f for f in self.fields if f.ptype == T_STRING or (f.code not in _FIXED and f.code != "u1")]
        self._small = np.asarray([o for f in self._u1 for o in range(f.offset, f.offset + f.count)], np.intp)
        self._fast = self._plan(with_u1=True)      # every u1 byte < 128: u1 fields gathered as they are
        self._no_u1 = self._plan(with_u1=False)    # otherwise: u1 fields encoded in Python

    def _plan(self, with_u1: bool) -> tuple[np.ndarray, np.ndarray]:
        """``(index, consts)``: the message (less the Python-encoded fields) is ``concat(record, consts)[index]``."""
        size = self.dtype.itemsize
        idx: list[int] = []
        consts = bytearray()

        def const(b: bytes) -> None:
            idx.extend(range(size + len(consts), size + len(consts) + len(b)))
            consts.extend(b)

        for f in self.fields:
            if f.code in _FIXED:
                wire = 1 if f.size == 8 else 5
                const(_tag(f.num, 2) + varint(f.count * f.size) if f.shaped else _tag(f.num, wire))
            elif f.code == "u1" and with_u1:
                const(_tag(f.num, 2) + varint(f.count) if f.shaped else _tag(f.num, 0))
            else:
                continue
            idx.extend(range(f.offset, f.offset + f.count * f.size))
        if len(self.rest_offsets):
            const(_tag(len(self.fields) + 1, 2) + varint(len(self.rest_offsets)))
            idx.extend(int(i) for i in self.rest_offsets)
        return np.asarray(idx, np.intp), np.frombuffer(bytes(consts), np.uint8)

    def _python(self, f: _Field, raw: np.ndarray) -> bytes:
        vals = np.frombuffer(raw[f.offset:f.offset + f.count * f.size].tobytes(), np.dtype(f.code))
        if f.ptype == T_STRING:
            return b"".join(_ld(f.num, v.decode("utf-8", errors="replace").encode()) for v in vals.tolist())
        conv = _zigzag if f.ptype == T_SINT32 else int
        enc = [varint(conv(int(v))) for v in vals.tolist()]
        return _ld(f.num, b"".join(enc)) if f.shaped else _tag(f.num, 0) + enc[0]

    def encode_bytes(self, data: bytes | memoryview) -> bytes:
        """The protobuf message of the raw record ``data`` (``dtype.itemsize`` bytes)."""
        raw = np.frombuffer(data, np.uint8, count=self.dtype.itemsize)
        fast = not len(self._small) or int(raw[self._small].max()) < 0x80
        idx, consts = self._fast if fast else self._no_u1
        out = np.concatenate([raw, consts])[idx].tobytes()
        slow = self._slow if fast else self._slow + self._u1
        return out + b"".join(self._python(f, raw) for f in slow) if slow else out

    def encode(self, rec: Any) -> bytes:
        return self.encode_bytes(np.asarray(rec, dtype=self.dtype).tobytes())


def _read_varint(b: bytes, i: int) -> tuple[int, int]:
    n = shift = 0
    while True:
        x = b[i]
        i += 1
        n |= (x & 0x7F) << shift
        if not x & 0x80:
            return n, i
        shift += 7


def decode_record(data: bytes, dtype: np.dtype) -> bytes:
    """The raw record (``dtype.itemsize`` bytes) a message of :class:`RecordProtobuf` encodes, byte for byte.

    Raises ValueError on a message that is not of this layout."""
    dtype = np.dtype(dtype)
    fields = {f.num: f for f in _fields(dtype)}
    enc = RecordProtobuf(dtype)
    out = bytearray(dtype.itemsize)
    b = bytes(data)
    i = 0
    try:
        while i < len(b):
            key, i = _read_varint(b, i)
            num, wire = key >> 3, key & 7
            if wire == 0:
                v, i = _read_varint(b, i)
                payload: Any = [v]
            elif wire == 1 or wire == 5:
                k = 8 if wire == 1 else 4
                payload = b[i:i + k]
                i += k
            elif wire == 2:
                n, i = _read_varint(b, i)
                payload = b[i:i + n]
                i += n
            else:
                raise ValueError(f"wire type {wire}")
            if num == len(fields) + 1:
                rest = np.frombuffer(payload, np.uint8)
                if len(rest) != len(enc.rest_offsets):
                    raise ValueError("raw_rest of the wrong length")
                for off, x in zip(enc.rest_offsets.tolist(), rest.tolist()):
                    out[off] = x
                continue
            f = fields.get(num)
            if f is None or f.ptype == T_STRING:
                continue  # text fields' bytes come from raw_rest
            if f.code in _FIXED:
                out[f.offset:f.offset + len(payload)] = payload
                continue
            vals = payload
            if wire == 2:  # packed varints
                vals, j = [], 0
                while j < len(payload):
                    v, j = _read_varint(payload, j)
                    vals.append(v)
            if f.ptype == T_SINT32:
                vals = [(v >> 1) ^ -(v & 1) for v in vals]
            arr = np.asarray(vals, dtype=np.int64).astype(np.dtype(f.code))
            out[f.offset:f.offset + arr.nbytes] = arr.tobytes()
    except IndexError:
        raise ValueError("truncated protobuf message") from None
    return bytes(out)
