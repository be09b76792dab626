"""What the Zenoh bridge puts on the wire: key expressions, the per-sample attachment, the schema and command JSON.

Pure functions, no session and no shared memory (the bridge, the remote tools and tests share them).

Keys (``<robot>`` is the blackboard namespace, ``<segment>`` the segment name)::

    bruce/<robot>/<segment>          one sample per published record: payload = the record's raw bytes (the
                                     numpy structured dtype of the schema, little-endian, aligned as on the
                                     blackboard), attachment = ATTACHMENT (seq, t_ns, schema hash);
                                     encoding ENCODING_RECORD. A ``get`` on this key returns the current record.
    bruce/<robot>/<segment>/schema   JSON (ENCODING_JSON): the dtype description and its hash, the schema name,
                                     version and fields with units. Put once when the bridge starts publishing the
                                     segment; a ``get`` returns it at any time (late joiners).
    bruce/<robot>/user               also the remote command key: a JSON command (ENCODING_JSON, see
                                     :func:`encode_command`), accepted only by a bridge run with --allow-commands.
    bruce/<robot>/user/ack           JSON verdict of the bridge on each command, and on command time-outs.
    bruce/<robot>/_bridge/ls         ``get``: JSON status of the bridge and of every segment of the namespace.
"""

from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from bruce.shm import layout as L
from bruce.shm.schemas import SCHEMAS

PREFIX = "bruce"
ENCODING_RECORD = "application/x-bruce-record"
ENCODING_JSON = "application/json"
SCHEMA_FORMAT = "bruce-record/1"
COMMAND_FORMAT = "bruce-user-command/1"

# magic, attachment version, flags, seq (u64), t_ns (i64, the writer's stamp), schema hash (16 bytes)
ATTACHMENT = struct.Struct("<4sHHQq16s")
ATTACHMENT_MAGIC = b"BRZ1"
ATTACHMENT_VERSION = 1
ATTACHMENT_TEXT = ("little-endian <4sHHQq16s: magic 'BRZ1', version u16 (1), flags u16 (0), seq u64 (blackboard "
                   "sequence, +2 per record), t_ns i64 (writer's time stamp), schema hash (16 bytes)")

_CHUNK = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class WireError(ValueError):
    """A sample, schema or command that does not follow this module's format."""


def _check(kind: str, text: str, wildcard: bool = False) -> str:
    if wildcard and text == "*":
        return text
    if not isinstance(text, str) or not _CHUNK.match(text):
        raise WireError(f"bad {kind} name {text!r}: use 1-64 characters of A-Z a-z 0-9 _ -")
    return text


def data_key(robot: str, segment: str) -> str:
    """``bruce/<robot>/<segment>``; ``robot`` (or ``segment``) may be ``*`` for a subscription."""
    return f"{PREFIX}/{_check('robot', robot, True)}/{_check('segment', segment, True)}"


def schema_key(robot: str, segment: str) -> str:
    return data_key(robot, segment) + "/schema"


def ack_key(robot: str) -> str:
    return data_key(robot, "user") + "/ack"


def ls_key(robot: str) -> str:
    return f"{PREFIX}/{_check('robot', robot, True)}/_bridge/ls"


def split_key(key: str) -> tuple[str, str, str]:
    """``(robot, segment, rest)`` of a bridge key (``rest`` is "" for a data key, "schema", "ack", ...)."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != PREFIX:
        raise WireError(f"not a bruce key: {key!r}")
    return parts[1], parts[2], "/".join(parts[3:])


# ------------------------------------------------------------------------------------------------ samples
@dataclass(frozen=True)
class SampleMeta:
    """Decoded attachment of a record sample."""

    seq: int
    t_ns: int
    schema_hash: bytes


def pack_attachment(seq: int, t_ns: int, schema_hash: bytes) -> bytes:
    return ATTACHMENT.pack(ATTACHMENT_MAGIC, ATTACHMENT_VERSION, 0, int(seq), int(t_ns), bytes(schema_hash))


def unpack_attachment(raw: bytes | None) -> SampleMeta:
    """The attachment of a record sample; WireError if absent or not ours."""
    if raw is None or len(raw) != ATTACHMENT.size:
        raise WireError(f"record sample without a {ATTACHMENT.size}-byte bruce attachment")
    magic, version, _flags, seq, t_ns, h = ATTACHMENT.unpack(raw)
    if magic != ATTACHMENT_MAGIC or version != ATTACHMENT_VERSION:
        raise WireError(f"unknown attachment (magic {magic!r}, version {version})")
    return SampleMeta(seq, t_ns, h)


def decode_record(payload: bytes, dtype: np.dtype) -> np.void:
    """A record (copy) from a sample payload; WireError if the size differs from the dtype's."""
    if len(payload) != dtype.itemsize:
        raise WireError(f"payload of {len(payload)} bytes, schema record is {dtype.itemsize} bytes")
    return np.frombuffer(payload, dtype=dtype, count=1)[0].copy()


# ------------------------------------------------------------------------------------------------ schema
@dataclass(frozen=True)
class RemoteSchema:
    """A segment's schema as published by a bridge."""

    robot: str
    segment: str
    name: str
    version: int
    hash: bytes
    dtype: np.dtype
    fields: tuple[dict[str, Any], ...]
    rate_hz: float | None

    def label(self) -> str:
        return L.schema_label(self.name, self.version, self.dtype)


def schema_json(robot: str, segment: str, dtype: np.dtype, name: str, version: int,
                rate_hz: float | None) -> bytes:
    """The JSON published on ``bruce/<robot>/<segment>/schema`` (fields with units when the schema is registered)."""
    reg = SCHEMAS.get(name)
    fields: list[dict[str, Any]] = []
    if reg is not None and L.dtype_hash(reg.dtype) == L.dtype_hash(dtype):
        fields = [{"name": f.name, "type": f.type, "shape": list(f.shape), "unit": f.unit, "doc": f.doc}
                  for f in reg.fields]
    doc = {"format": SCHEMA_FORMAT, "robot": robot, "segment": segment, "schema": name, "version": int(version),
           "hash": L.dtype_hash(dtype).hex(), "dtype": json.loads(L.dtype_text(dtype)),
           "itemsize": int(dtype.itemsize), "fields": fields, "rate_hz": rate_hz, "attachment": ATTACHMENT_TEXT}
    return json.dumps(doc, separators=(",", ":")).encode()


def parse_schema(raw: bytes) -> RemoteSchema:
    """Inverse of :func:`schema_json`; checks that the dtype description matches the hash it came with."""
    try:
        doc = json.loads(bytes(raw))
        if doc.get("format") != SCHEMA_FORMAT:
            raise WireError(f"unknown schema format {doc.get('format')!r}")
        dt = L.dtype_from_text(json.dumps(doc["dtype"]))
        h = bytes.fromhex(doc["hash"])
        out = RemoteSchema(str(doc["robot"]), str(doc["segment"]), str(doc["schema"]), int(doc["version"]), h, dt,
                           tuple(doc.get("fields") or ()), doc.get("rate_hz"))
    except (ValueError, KeyError, TypeError) as e:
        if isinstance(e, WireError):
            raise
        raise WireError(f"unreadable schema message ({e})") from None
    if L.dtype_hash(dt) != h:
        raise WireError(f"schema of {out.segment}: its dtype description does not match its hash")
    return out


# ------------------------------------------------------------------------------------------------ commands
@dataclass(frozen=True)
class Command:
    """A remote ``user`` command: fields to set (validated by the bridge), sender id and counter, wall time."""

    fields: dict[str, Any]
    sender: str
    seq: int
    t_wall_ns: int


def encode_command(fields: Mapping[str, Any], sender: str, seq: int, t_wall_ns: int) -> bytes:
    """JSON of a command. ``t_wall_ns``: the sender's ``time.time_ns()`` (robot and sender clocks must agree to
    well within the bridge's deadline, e.g. NTP/chrony). Non-finite numbers are sent as such (the bridge rejects
    them)."""
    doc = {"format": COMMAND_FORMAT, "sender": str(sender), "seq": int(seq), "t_wall_ns": int(t_wall_ns),
           "fields": {str(k): (v.item() if isinstance(v, np.generic) else v) for k, v in fields.items()}}
    return json.dumps(doc, allow_nan=True).encode()


# Bounds of a command message. A command is ~200 bytes of a flat object ({"fields": {name: number|name}}); the
# bounds make every parse step O(size) and keep Python's recursion and integer conversion out of reach
# (a 401-digit integer overflowed float(), a 100,000-deep array exhausted the recursion limit).
MAX_COMMAND_BYTES = 4096
MAX_COMMAND_DEPTH = 2      # the message object and its "fields" object; values are scalars
MAX_COMMAND_FIELDS = 32    # more than the user schema has fields
MAX_NAME_CHARS = 64        # sender ids, field names and enum names
MAX_INT_DIGITS = 20        # seq and t_wall_ns are int64; a longer literal is not a number of ours
INT64_MAX = 2**63 - 1


def _json_depth_ok(text: str, limit: int) -> bool:
    """Whether no array/object in ``text`` (JSON) nests deeper than ``limit``; brackets inside strings ignored."""
    if text.count("[") + text.count("{") <= limit:  # the usual command: no scan needed
        return True
    depth = 0
    in_str = False
    esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return False
        elif ch in "]}":
            depth -= 1
    return True


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise WireError(f"integer literal of {len(text)} characters (at most {MAX_INT_DIGITS} digits)")
    return int(text)


def decode_command(raw: bytes) -> Command:
    """Parse a command (WireError on anything malformed, never another exception).

    Bounded: at most MAX_COMMAND_BYTES bytes, objects nested at most MAX_COMMAND_DEPTH deep, integer literals of
    at most MAX_INT_DIGITS digits, ``seq`` in [0, 2^63), ``t_wall_ns`` an int64, at most MAX_COMMAND_FIELDS fields,
    names at most MAX_NAME_CHARS characters. Field values come out as floats (numbers) or str (enum names);
    their ranges are checked by the bridge with :func:`bruce.shm.schemas.validate_user_update` (NaN, +-inf and
    out-of-range values are rejected there)."""
    try:
        if len(raw) > MAX_COMMAND_BYTES:
            raise WireError(f"command of {len(raw)} bytes (at most {MAX_COMMAND_BYTES})")
        text = bytes(raw).decode("utf-8")
        if not _json_depth_ok(text, MAX_COMMAND_DEPTH):
            raise WireError(f"command nests deeper than {MAX_COMMAND_DEPTH} levels")
        doc = json.loads(text, parse_int=_bounded_int)
    except WireError:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError, OverflowError, TypeError, MemoryError) as e:
        raise WireError(f"command is not JSON ({type(e).__name__}: {str(e)[:80]})") from None
    if not isinstance(doc, dict) or doc.get("format") != COMMAND_FORMAT:
        raise WireError(f"not a {COMMAND_FORMAT} message")
    fields, sender, seq, t = doc.get("fields"), doc.get("sender"), doc.get("seq"), doc.get("t_wall_ns")
    if not isinstance(fields, dict) or not fields:
        raise WireError("command without fields")
    if len(fields) > MAX_COMMAND_FIELDS:
        raise WireError(f"command with {len(fields)} fields (at most {MAX_COMMAND_FIELDS})")
    if (not isinstance(sender, str) or not isinstance(seq, int) or isinstance(seq, bool) or not isinstance(t, int)
            or isinstance(t, bool)):
        raise WireError("command without sender (str), seq (int) and t_wall_ns (int)")
    if not 0 < len(sender) <= MAX_NAME_CHARS:
        raise WireError(f"command sender id must be 1-{MAX_NAME_CHARS} characters")
    if not 0 <= seq <= INT64_MAX or not -INT64_MAX - 1 <= t <= INT64_MAX:
        raise WireError("command seq must be in [0, 2^63) and t_wall_ns an int64")
    out: dict[str, float | str] = {}
    for k, v in fields.items():
        if len(k) > MAX_NAME_CHARS:
            raise WireError(f"command field name of {len(k)} characters (at most {MAX_NAME_CHARS})")
        if isinstance(v, str):
            if len(v) > MAX_NAME_CHARS:
                raise WireError(f"command value of {len(v)} characters (at most {MAX_NAME_CHARS})")
            out[k] = v
        elif isinstance(v, (int, float)):  # bool is an int: true/false as 1/0
            out[k] = float(v)              # |v| < 10^20 here: no OverflowError
        else:
            raise WireError(f"command value {str(v)[:40]!r} is not a number or a name")
    return Command(out, sender, seq, t)
