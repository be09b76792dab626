"""Errors of the blackboard. All are :class:`bruce.errors.UserError` (the CLI prints one line, exit 2)."""

from __future__ import annotations

from bruce.errors import UserError


class ShmError(UserError):
    """Base class of blackboard errors."""


class SegmentNotFound(ShmError):
    """No segment of that name exists in the namespace."""


class SchemaMismatch(ShmError):
    """The segment holds records of another schema than the caller expects (the message names both)."""


class WriterExists(ShmError):
    """A live process already writes this segment (one writer per segment)."""


class StaleWriter(ShmError):
    """The writer died in the middle of a write: no consistent record until a new writer reclaims the segment."""


class NotWritable(ShmError):
    """An operator tried to set a field of a segment that is not operator-writable, or an unknown field."""


class ForeignSegment(ShmError):
    """A segment file owned by another user, or whose mode lets another user read or write it (refused)."""


class SegmentCorrupt(ShmError):
    """A segment whose file was shrunk under its mapping, whose header is not a valid bruce header, or whose
    sequence went backwards: its records cannot be trusted."""


def segment_fault_text(name: str, e: BaseException) -> str:
    """One line (it fits the 48 bytes of a fault text) naming segment ``name`` and what :meth:`Segment.verify` or an
    access found: its owner/mode changed, it was replaced/removed, or truncated/corrupt (#19)."""
    why = ("owner/mode changed" if isinstance(e, ForeignSegment) else
           "replaced/removed" if "replaced" in str(e) else "truncated/corrupt")
    return f"segment {name} {why}"
