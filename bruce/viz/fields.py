"""Plottable blackboard fields: ``segment.field`` or ``segment.field[i]`` / ``[i,j,...]`` naming one scalar."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from bruce.errors import UserError
from bruce.shm.errors import ShmError
from bruce.shm.schemas import get_schema

_RE = re.compile(r"^([a-z_]+)\.([A-Za-z_][A-Za-z0-9_]*)(?:\[([0-9, ]+)\])?$")


@dataclass(frozen=True)
class FieldRef:
    """One scalar of a segment's record, e.g. ``state.p_wcom[2]`` (CoM height, m)."""

    segment: str
    field: str
    index: tuple[int, ...]
    unit: str

    @property
    def label(self) -> str:
        idx = f"[{','.join(map(str, self.index))}]" if self.index else ""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.segment}.{self.field}{idx}{unit}"

    def value(self, snapshot: dict[str, Any]) -> float | None:
        """The scalar from ``snapshot`` (``{segment: record}``), None when the segment has no record yet."""
        rec = snapshot.get(self.segment)
        if rec is None:
            return None
        v = rec[self.field]
        return float(v[self.index] if self.index else v)


def parse_field(text: str) -> FieldRef:
    """Parse and check ``segment.field[i,...]`` against :mod:`bruce.shm.schemas`; UserError on a bad name/index."""
    m = _RE.match(text.strip())
    if not m:
        raise UserError(f"bad field {text!r}: expected SEGMENT.FIELD or SEGMENT.FIELD[i] (e.g. state.p_wcom[2])")
    seg, name, idx = m.group(1), m.group(2), m.group(3)
    try:
        f = get_schema(seg).field(name)
    except ShmError as e:
        raise UserError(str(e)) from None
    index = tuple(int(x) for x in idx.split(",")) if idx else ()
    if len(index) != len(f.shape) or any(not 0 <= i < n for i, n in zip(index, f.shape)):
        raise UserError(f"{seg}.{name} has shape {f.shape}: give one index per axis within it (got {text!r})")
    if f.type.startswith("S"):
        raise UserError(f"{seg}.{name} is text, not a number")
    return FieldRef(seg, name, index, f.unit)
