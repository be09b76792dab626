"""The MCAP layout of a bruce recording (one place: the recorder writes it, the readers parse it).

One MCAP channel per segment, topic ``/<namespace>/<segment>``. Each message is one write of the segment:

* ``data``: the record's raw bytes, exactly the segment's numpy structured dtype (little-endian, aligned);
* ``sequence``: the segment's sequence number (+2 per write) modulo 2**32 - a difference other than 2 between two
  consecutive messages of a channel is a gap (``diff // 2 - 1`` writes missed);
* ``publish_time``: the writer's stamp ``t_ns`` (int ns, monotonic or simulated time; negative stamps clamp to 0);
* ``log_time``: the recorder's wall clock when it read the record (Unix ns).

Schema (encoding :data:`SCHEMA_ENCODING`, message encoding :data:`MESSAGE_ENCODING`): UTF-8 JSON with the dtype
(``dtype``: the blackboard's own dtype text, offsets included), its 16-byte hash as on the blackboard, and per field
the numpy type, shape, unit and doc (units and docs from :mod:`bruce.shm.schemas` when the segment uses a registered
schema), so a recording can be decoded without this package: ``np.frombuffer(data, dtype)``.

Well-known encoding (``encoding`` "both", the default, or "protobuf"): each segment also (or only) has a channel
``/<namespace>/<segment>/pb`` with schema encoding and message encoding ``protobuf`` (schema name
``bruce.<schema>``, data a FileDescriptorSet; :mod:`bruce.log.pbenc`), same ``sequence``/``publish_time``/
``log_time``. Its channel metadata carries ``dtype`` (the dtype text) and ``schema_hash``:
``bruce.log.pbenc.decode_record(data, dtype)`` gives back the raw record byte for byte.

Schema hash (``schema_hash``, ``hash``): ``blake2b(text, digest_size=16)`` of the canonical dtype text, UTF-8,
:func:`bruce.shm.layout.dtype_text`: compact JSON (separators ``,`` and ``:``, no spaces), keys in this order:
``names`` (field names in dtype order), ``formats`` (per field numpy's ``dtype.str`` such as ``"<f8"``, ``"|u1"``,
``"|S16"``, or for an array field ``[base.str, [shape...]]``), ``offsets`` (byte offsets), ``itemsize``. E.g.
``{"names":["t_ns","q"],"formats":["<i8",["<f8",[10]]],"offsets":[0,8],"itemsize":88}``. The same hash is in
every blackboard header and every Zenoh sample attachment.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.log import pbenc
from bruce.shm import layout as L
from bruce.shm.schemas import SCHEMAS

SCHEMA_ENCODING = "bruce.numpy"   # schema data: the JSON below
MESSAGE_ENCODING = "bruce.numpy"  # message data: raw record bytes of the schema's dtype
FORMAT_VERSION = 1
PROFILE = "bruce"
SEQ_MOD = 2 ** 32
META_RECORDER = "bruce.recorder"  # metadata record written at start (namespace, host, ...)
META_STATS = "bruce.recorder.stats"  # metadata record written on a clean stop (per-segment counts, gaps)
ENCODINGS = ("both", "raw", "protobuf")
PB_SUFFIX = "/pb"  # topic of the protobuf channel: /<namespace>/<segment>/pb


@dataclass(frozen=True)
class FieldInfo:
    """One field of a recorded record: numpy type string, shape, unit, doc."""

    name: str
    type: str
    shape: tuple[int, ...]
    unit: str
    doc: str


@dataclass(frozen=True)
class SchemaInfo:
    """A recorded segment's schema, parsed back from the file."""

    segment: str
    schema: str
    version: int
    hash: str
    dtype: np.dtype
    fields: tuple[FieldInfo, ...]
    doc: str

    def field(self, name: str) -> FieldInfo | None:
        for f in self.fields:
            if f.name == name:
                return f
        return None


def schema_json(segment: str, dtype: np.dtype, schema_name: str, schema_version: int) -> bytes:
    """The schema record's data for ``segment`` holding ``dtype`` (units/docs if it is a registered schema)."""
    reg = SCHEMAS.get(schema_name or segment)
    if reg is not None and L.dtype_hash(reg.dtype) != L.dtype_hash(dtype):
        reg = None  # an ad-hoc dtype under a known name: no units rather than wrong ones
    fields = []
    for name in dtype.names or ():
        sub = dtype.fields[name][0]
        f = reg.by_name.get(name) if reg is not None else None
        fields.append({"name": name, "type": sub.base.str, "shape": list(sub.shape),
                       "unit": f.unit if f is not None else "", "doc": f.doc if f is not None else ""})
    doc = {
        "format": f"{SCHEMA_ENCODING}/{FORMAT_VERSION}",
        "segment": segment,
        "schema": schema_name,
        "version": int(schema_version),
        "hash": L.dtype_hash(dtype).hex(),
        "itemsize": int(dtype.itemsize),
        "dtype": json.loads(L.dtype_text(dtype)),
        "doc": reg.doc if reg is not None else "",
        "fields": fields,
    }
    return json.dumps(doc, separators=(",", ":")).encode()


def parse_schema(data: bytes) -> SchemaInfo:
    """Inverse of :func:`schema_json`. Raises ValueError on data that is not a bruce schema."""
    try:
        d: dict[str, Any] = json.loads(bytes(data).decode())
        dt = L.dtype_from_text(json.dumps(d["dtype"]))
        fields = tuple(FieldInfo(f["name"], f["type"], tuple(f["shape"]), f.get("unit", ""), f.get("doc", ""))
                       for f in d["fields"])
        return SchemaInfo(d["segment"], d.get("schema", ""), int(d.get("version", 0)), d.get("hash", ""), dt,
                          fields, d.get("doc", ""))
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"not a bruce.numpy schema ({e})") from None


def topic(namespace: str, segment: str) -> str:
    return f"/{namespace}/{segment}"


def pb_topic(namespace: str, segment: str) -> str:
    return topic(namespace, segment) + PB_SUFFIX


def register_channels(writer: Any, encoding: str, namespace: str, segment: str, dtype: np.dtype, schema_name: str,
                      schema_version: int, encoders: dict[int, Any], also: dict[int, list[tuple[int, Any]]],
                      meta: dict[str, str] | None = None) -> int:
    """Register the schema(s) and channel(s) of one segment on an ``mcap.writer.Writer``; returns the channel id
    records are queued under. ``encoders`` / ``also`` are filled for the writer: channel id -> protobuf encoder of
    its own messages, and channel id -> further ``(channel id, encoder)`` each record also goes to."""
    h = L.dtype_hash(dtype).hex()
    base = {"namespace": namespace, "segment": segment, "schema_hash": h,
            "sequence": "segment seq (+2 per write) mod 2^32", "publish_time": "writer stamp t_ns", **(meta or {})}

    def raw() -> int:
        sid = writer.register_schema(schema_name or segment, SCHEMA_ENCODING,
                                     schema_json(segment, dtype, schema_name, schema_version))
        return int(writer.register_channel(topic(namespace, segment), MESSAGE_ENCODING, sid, base))

    raw_cid = raw() if encoding in ("both", "raw") else None
    if raw_cid is not None and encoding == "raw":
        return raw_cid
    try:
        enc = pbenc.RecordProtobuf(dtype)
    except pbenc.ProtobufLayoutError:  # an ad-hoc dtype protobuf cannot hold (big-endian, complex): raw only
        return raw_cid if raw_cid is not None else raw()
    sid = writer.register_schema(pbenc.full_name(schema_name or segment), pbenc.SCHEMA_ENCODING,
                                 pbenc.descriptor_set(dtype, schema_name or segment))
    pb_cid = writer.register_channel(pb_topic(namespace, segment), pbenc.MESSAGE_ENCODING, sid, {
        **base, "dtype": L.dtype_text(dtype), "raw_record": "bruce.log.pbenc.decode_record(data, dtype)"})
    if raw_cid is None:
        encoders[pb_cid] = enc
        return pb_cid
    also[raw_cid] = [(pb_cid, enc)]
    return raw_cid
