"""Turning records into text and JSON, with the units and docs of their schema (``bruce shm show|watch``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.shm import layout as L
from bruce.shm.errors import ShmError
from bruce.shm.schemas import SCHEMAS, Field, Schema
from bruce.shm.segment import Segment


def schema_of(seg: Segment) -> Schema | None:
    """The registered schema of an attached segment, if its dtype is exactly the registered one."""
    s = SCHEMAS.get(seg.schema_name)
    if s is not None and L.dtype_hash(s.dtype) == L.dtype_hash(seg.dtype):
        return s
    return None


def check_fields(seg: Segment, fields: list[str] | None) -> list[str]:
    """The fields to show: all, or ``fields`` after checking each exists (ShmError names the valid ones)."""
    names = list(seg.dtype.names or ())
    if not fields:
        return names
    for f in fields:
        if f not in names:
            raise ShmError(f"segment {seg.name!r} has no field {f!r} (fields: {', '.join(names)})")
    return list(fields)


def value_json(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        if v.dtype.kind == "S":
            return [x.decode(errors="replace") for x in v.reshape(-1)] if v.ndim else v.item().decode()
        return v.tolist()
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    if isinstance(v, np.generic):
        return v.item()
    return v


def record_json(rec: np.void, names: list[str]) -> dict[str, Any]:
    return {n: value_json(rec[n]) for n in names}


def _fmt_value(v: Any, f: Field | None) -> str:
    if f is not None and f.enum is not None and np.ndim(v) == 0:
        try:
            return f"{f.enum(int(v)).name.lower()} ({int(v)})"
        except ValueError:
            return f"{int(v)} (unknown)"
    if isinstance(v, np.ndarray):
        if v.dtype.kind == "S":
            return "[" + ", ".join(repr(x.decode(errors="replace")) for x in v.reshape(-1)) + "]"
        if v.dtype.kind == "f":
            return np.array2string(v, precision=5, suppress_small=True, max_line_width=100, threshold=64)
        return np.array2string(v, max_line_width=100, threshold=64)
    if isinstance(v, bytes):
        return repr(v.decode(errors="replace"))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


def format_record(seg: Segment, rec: np.void, names: list[str]) -> list[str]:
    """One block of lines per field: ``name = value  [unit]  doc`` (units/docs when the schema is registered)."""
    schema = schema_of(seg)
    out = []
    width = max((len(n) for n in names), default=0)
    for n in names:
        f = schema.by_name.get(n) if schema is not None else None
        text = _fmt_value(rec[n], f)
        unit = f" [{f.unit}]" if f is not None and f.unit else ""
        doc = f"  # {f.doc}" if f is not None and f.doc else ""
        lines = text.splitlines() or [""]
        if len(lines) == 1:
            out.append(f"{n:<{width}} = {lines[0]}{unit}{doc}")
        else:
            out.append(f"{n:<{width}} ={unit}{doc}")
            out.extend("    " + ln for ln in lines)
    return out
