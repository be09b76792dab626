"""``bruce log export --csv DIR``: one CSV per segment (every recorded write, fields flattened) + schemas.json."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from bruce.errors import UserError
from bruce.log.reader import Channel, Log


def _columns(ch: Channel) -> tuple[list[str], list[np.ndarray]]:
    """Flattened columns of a channel: ``log_ns, seq, stamp_ns``, then every field component ``name[i][j]``."""
    heads = ["log_ns", "seq", "stamp_ns"]
    cols: list[np.ndarray] = [ch.log_ns, ch.seq.astype(np.int64), ch.t_ns]
    for name in ch.schema.dtype.names or ():
        a = ch.records[name]
        shape = a.shape[1:]
        flat = a.reshape(len(a), -1)
        if shape:
            heads += [name + "".join(f"[{i}]" for i in ix) for ix in np.ndindex(*shape)]
        else:
            heads.append(name)
        cols += [flat[:, k] for k in range(flat.shape[1])]
    return heads, cols


def _fmt(a: np.ndarray) -> list[str]:
    """CSV cells: floats round-trip (repr), integers, text fields (bytes) decoded and quoted."""
    k = a.dtype.kind
    if k == "f":
        return [repr(float(x)) for x in a]
    if k in "biu":
        return [str(int(x)) for x in a]
    if k == "S":
        return ['"' + x.decode("utf-8", "replace").replace('"', '""') + '"' for x in a]
    return ['"' + str(x).replace('"', '""') + '"' for x in a]


def export_csv(log: Log, out_dir: str) -> dict[str, Any]:
    """Write ``<segment>.csv`` for every channel and ``schemas.json`` (units, docs) into ``out_dir`` (created)."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise UserError(f"{out_dir}: exists and is not a directory")
    parent = os.path.dirname(os.path.abspath(out_dir))
    if not os.path.isdir(parent):
        raise UserError(f"{out_dir}: directory {parent} does not exist")
    os.makedirs(out_dir, exist_ok=True)
    files: dict[str, Any] = {}
    schemas: dict[str, Any] = {}
    for name, ch in log.channels.items():
        heads, cols = _columns(ch)
        path = os.path.join(out_dir, f"{name}.csv")
        text = [_fmt(c) for c in cols]
        with open(path, "w") as f:
            f.write(",".join(heads) + "\n")
            for row in zip(*text):
                f.write(",".join(row) + "\n")
        files[name] = {"path": path, "rows": len(ch), "columns": len(heads)}
        schemas[name] = {"schema": ch.schema.schema, "version": ch.schema.version, "hash": ch.schema.hash,
                         "doc": ch.schema.doc,
                         "columns": {"log_ns": "recorder clock (unix ns)", "seq": "segment sequence (+2 per write)",
                                     "stamp_ns": "writer time stamp of the write (ns)"},
                         "fields": [{"name": f.name, "type": f.type, "shape": list(f.shape), "unit": f.unit,
                                     "doc": f.doc} for f in ch.schema.fields]}
    with open(os.path.join(out_dir, "schemas.json"), "w") as f:
        json.dump(schemas, f, indent=1)
    return {"dir": out_dir, "truncated": log.truncated, "files": files}
