"""Selecting fields of a recording by name: ``seg.field``, ``seg.field[i]``, ``seg.field[i,j]``."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from bruce.errors import UserError
from bruce.log.reader import Channel, Log

_SPEC = re.compile(r"^([A-Za-z0-9_-]+)\.([A-Za-z_][A-Za-z0-9_]*)(?:\[([0-9, ]+)\])?$")


@dataclass(frozen=True)
class Selection:
    """One plotted/exported quantity: a channel, a field, an optional index into the field's shape."""

    spec: str
    channel: Channel
    field: str
    index: tuple[int, ...]

    @property
    def unit(self) -> str:
        f = self.channel.schema.field(self.field)
        return f.unit if f is not None else ""

    def values(self) -> np.ndarray:
        """``(n, k)`` float array: one column per component of the selection (row-major over the field's shape)."""
        a = self.channel.records[self.field]
        if self.index:
            a = a[(slice(None), *self.index)]
        return np.asarray(a, dtype=float).reshape(len(a), -1)

    def labels(self) -> list[str]:
        shape = self.channel.schema.dtype.fields[self.field][0].shape[len(self.index):]
        base = f"{self.channel.segment}.{self.field}"
        pre = list(self.index)
        if not shape:
            return [base + (f"[{','.join(map(str, pre))}]" if pre else "")]
        return [f"{base}[{','.join(map(str, pre + list(ix)))}]" for ix in np.ndindex(*shape)]


def select(log: Log, spec: str) -> Selection:
    """Parse ``spec`` against ``log``; UserError (one line) for a bad spec, unknown segment/field or index."""
    m = _SPEC.match(spec.strip())
    if not m:
        raise UserError(f"bad field {spec!r}: expected SEGMENT.FIELD or SEGMENT.FIELD[i] (e.g. state.p_wb[2])")
    seg, name, idx = m.group(1), m.group(2), m.group(3)
    ch = log.channel(seg)
    names = ch.schema.dtype.names or ()
    if name not in names:
        raise UserError(f"unknown field {seg}.{name} (fields of {seg}: {', '.join(names)})")
    shape = ch.schema.dtype.fields[name][0].shape
    index: tuple[int, ...] = ()
    if idx is not None:
        try:
            index = tuple(int(x) for x in idx.split(",") if x.strip() != "")
        except ValueError:
            raise UserError(f"bad index in {spec!r}") from None
        if len(index) > len(shape) or any(i >= n for i, n in zip(index, shape)):
            raise UserError(f"index [{idx}] out of range for {seg}.{name} of shape {shape or 'scalar'}")
    if ch.schema.dtype.fields[name][0].base.kind not in "biuf":
        raise UserError(f"{seg}.{name} is not numeric")
    return Selection(spec, ch, name, index)
