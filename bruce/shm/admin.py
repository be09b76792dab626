"""Inspecting and cleaning a namespace of the blackboard (used by ``bruce shm ls|reset`` and the supervisor)."""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from typing import Any

import posix_ipc

from bruce.shm.errors import ForeignSegment, ShmError
from bruce.shm.names import list_segments, resolve_namespace, shm_name, shm_path
from bruce.shm.segment import Segment, SegmentStatus


@dataclass(frozen=True)
class Entry:
    """One segment of a namespace: its status, or why it could not be read (``error``; state "corrupt", or
    "foreign" for a file of another user or with a mode open to other users)."""

    name: str
    status: SegmentStatus | None
    error: str = ""
    rate_hz: float | None = None
    foreign: bool = False

    @property
    def state(self) -> str:
        if self.status is not None:
            return self.status.writer_state
        return "foreign" if self.foreign else "corrupt"

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "state": self.state, "rate_hz": self.rate_hz}
        if self.status is not None:
            st = asdict(self.status)
            d.update({k: st[k] for k in ("schema", "schema_version", "schema_hash", "payload_bytes", "total_bytes",
                                         "writer_pid", "seq", "write_count", "t_stamp_ns", "waiters", "orphaned")})
            d["age_ms"] = self.status.age_ms()
        else:
            d["error"] = self.error
        return d


def _status(namespace: str, name: str) -> Entry:
    try:
        seg = Segment.attach(name, None, namespace=namespace)
    except ForeignSegment as e:
        return Entry(name, None, str(e), foreign=True)
    except ShmError as e:
        return Entry(name, None, str(e))
    try:
        return Entry(name, seg.status())
    finally:
        seg.close()


def scan(namespace: str | None = None, window: float = 0.0) -> list[Entry]:
    """Status of every segment of ``namespace``; with ``window`` > 0 s also the write rate over that window."""
    ns = resolve_namespace(namespace)
    first = [_status(ns, n) for n in list_segments(ns)]
    if window <= 0:
        return first
    t0 = time.monotonic()
    time.sleep(window)
    out = []
    for e in first:
        e2 = _status(ns, e.name)
        dt = time.monotonic() - t0
        rate = None
        if e.status is not None and e2.status is not None:
            rate = max(e2.status.write_count - e.status.write_count, 0) / dt
        out.append(Entry(e2.name, e2.status, e2.error, rate, e2.foreign))
    return out


def remove(namespace: str, name: str) -> None:
    """Unlink one segment's name (attached processes keep their mapping; see Segment.is_orphaned)."""
    try:
        posix_ipc.unlink_shared_memory(shm_name(namespace, name))
    except posix_ipc.ExistentialError:
        pass
    except posix_ipc.PermissionsError as e:
        raise ShmError(f"{shm_path(namespace, name)}: cannot remove it ({e})") from None


def _others(namespace: str, name: str) -> bool:
    """Whether the file belongs to another user (never removed by reset: its owner or root removes it by hand)."""
    try:
        return os.stat(shm_path(namespace, name)).st_uid != os.geteuid()
    except FileNotFoundError:
        return False


def reset(namespace: str | None = None, everything: bool = False, force: bool = False) -> list[Entry]:
    """Remove the stale, closed and corrupt segments of ``namespace`` (``everything``: all of them).

    ``everything`` refuses (ShmError, nothing removed) while a live writer exists, unless ``force``. Returns the
    entries removed. Files of another user are never removed (listed as "foreign" by ``scan``), even by root: a
    squatted name is reported, and its owner removes it.
    """
    ns = resolve_namespace(namespace)
    entries = scan(ns)
    live = [e for e in entries if e.state == "live"]
    if everything and live and not force:
        who = ", ".join(f"{e.name} (pid {e.status.writer_pid})" for e in live if e.status is not None)
        raise ShmError(f"refusing to remove segments with live writers: {who} (stop them, or add --force)")
    doomed = [e for e in (entries if everything else [e for e in entries if e.state != "live"])
              if not _others(ns, e.name)]
    for e in doomed:
        if os.path.exists(shm_path(ns, e.name)):
            remove(ns, e.name)
    return doomed
