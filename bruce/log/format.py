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
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

SCHEMA_ENCODING = "bruce.numpy"   # schema data: the JSON below
MESSAGE_ENCODING = "bruce.numpy"  # message data: raw record bytes of the schema's dtype
FORMAT_VERSION = 1
PROFILE = "bruce"
SEQ_MOD = 2 ** 32
META_RECORDER = "bruce.recorder"  # metadata record written at start (namespace, host, ...)
META_STATS = "bruce.recorder.stats"  # metadata record written on a clean stop (per-segment counts, gaps)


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
    from bruce.shm import layout as L
    from bruce.shm.schemas import SCHEMAS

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
    from bruce.shm import layout as L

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
