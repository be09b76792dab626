"""The e-stop: a latch on the blackboard that any local tool can set at any time, whoever writes ``user``.

``user.estop`` goes through the planner and can be blocked by whoever holds the ``user`` writer (``bruce teleop``).
This latch has its own segment ``/bruce.<robot>.estop`` (schema :data:`bruce.shm.schemas.ESTOP`) that nobody holds:
:func:`trigger` and :func:`release` take the writer for one write (retrying for ``TAKE_S`` if another tool is
writing at that instant) and close it again. The drivers' command path polls :class:`EstopMonitor.active` every
cycle and damps every joint while it is latched; it stays latched (sim and hardware) until :func:`release`, which
only a local user of the stack's uid can call (``bruce shm estop --reset``).

Both refuse a namespace without a live stack (:func:`stack_alive`): an e-stop sent to a typo must fail loudly, and
leaves nothing behind.
"""

from __future__ import annotations

import os
import time

import numpy as np

from bruce.enums import Source
from bruce.shm.errors import SegmentNotFound, ShmError, WriterExists
from bruce.shm.names import list_segments, resolve_namespace
from bruce.shm.schemas import ESTOP, SCHEMAS
from bruce.shm.segment import Segment

TAKE_S = 1.0            # how long trigger/release retry while another tool holds the latch's writer (microseconds)
REATTACH_NS = 100_000_000  # a monitor without the segment (or with a replaced one) looks again this often


def stack_alive(namespace: str) -> bool:
    """Whether a live process writes at least one of the stack's own segments of ``namespace`` (a running stack or
    driver; the operator-writable ones and the e-stop latch do not count: a teleop alone is no stack)."""
    for name in list_segments(namespace):
        if name == ESTOP.name or (name in SCHEMAS and SCHEMAS[name].operator_writable):
            continue
        try:
            seg = Segment.attach(name, None, namespace=namespace)
        except ShmError:
            continue
        try:
            if seg.writer_pid and seg.writer_alive():
                return True
        finally:
            seg.close()
    return False


def require_stack(namespace: str | None) -> str:
    """The namespace, or ShmError (one line) if no live stack runs in it."""
    ns = resolve_namespace(namespace)
    if not stack_alive(ns):
        raise ShmError(f"no running stack in namespace {ns!r} (no segment with a live writer; `bruce shm ls --robot "
                       f"{ns}` lists it): refused, nothing written")
    return ns


def _write(ns: str, latched: bool, reason: str, source: Source) -> np.void:
    deadline = time.monotonic() + TAKE_S
    while True:
        try:
            w = Segment.create(ESTOP.name, ESTOP, namespace=ns, unlink_on_exit=False)
            break
        except WriterExists:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.001)
    try:
        cur, seq, _ = w.read()
        rec = ESTOP.zeros() if seq == 0 else cur.copy()
        rec["t_ns"] = time.monotonic_ns()
        rec["latched"] = int(latched)
        rec["source"] = int(source)
        rec["pid"] = os.getpid()
        rec["reason"] = reason.encode()[:48]
        if latched:
            rec["count"] = int(rec["count"]) + 1
        w.write(rec)
    finally:
        w.close(unlink=False)
    return rec


def trigger(namespace: str | None = None, reason: str = "e-stop", source: Source = Source.CLI) -> np.void:
    """Latch the e-stop of the running stack in ``namespace`` (ShmError if none runs). Returns the record."""
    return _write(require_stack(namespace), True, reason, source)


def release(namespace: str | None = None, reason: str = "reset", source: Source = Source.CLI) -> np.void:
    """Release the latch (the deliberate local reset). ShmError if no stack runs or nothing was latched."""
    ns = require_stack(namespace)
    try:
        seg = Segment.attach(ESTOP.name, ESTOP, namespace=ns)
    except SegmentNotFound:
        raise ShmError(f"namespace {ns!r} has no e-stop latch (never triggered): nothing to reset") from None
    seg.close()
    return _write(ns, False, reason, source)


def read(namespace: str | None = None) -> np.void | None:
    """The latch's record, None if it was never created."""
    ns = resolve_namespace(namespace)
    try:
        seg = Segment.attach(ESTOP.name, ESTOP, namespace=ns)
    except SegmentNotFound:
        return None
    try:
        rec, seq, _ = seg.read()
        return rec if seq else None
    finally:
        seg.close()


class EstopMonitor:
    """The drivers' view of the latch: :meth:`active` is cheap (a sequence load while nothing changes) and never
    raises; a missing segment is looked for again every ``REATTACH_NS``. A latch that cannot be read any more
    (corrupt, foreign) counts as active: the safe side."""

    def __init__(self, namespace: str) -> None:
        self.namespace = namespace
        self._seg: Segment | None = None
        self._seq = -1
        self._latched = False
        self._next_try = 0
        self.reason = ""

    def _attach(self) -> None:
        now = time.monotonic_ns()
        if now < self._next_try:
            return
        self._next_try = now + REATTACH_NS
        try:
            self._seg = Segment.attach(ESTOP.name, ESTOP, namespace=self.namespace)
            self._seq = -1
        except SegmentNotFound:
            self._seg = None
        except ShmError as e:  # a latch that is there but unusable: damp
            self._seg = None
            self._latched = True
            self.reason = f"e-stop latch unreadable: {e}"[:120]

    def active(self) -> bool:
        """Whether the e-stop is latched now."""
        if self._seg is None:
            self._attach()
            if self._seg is None:
                return self._latched
        seg = self._seg
        try:
            seq = seg.seq()
            if seq != self._seq:
                rec, self._seq, _ = seg.read()
                self._latched = bool(rec["latched"])
                self.reason = rec["reason"].decode(errors="replace")
            elif time.monotonic_ns() >= self._next_try:  # now and then: was the latch replaced under us?
                self._next_try = time.monotonic_ns() + REATTACH_NS
                if seg.is_orphaned():
                    seg.close()
                    self._seg = None
        except ShmError as e:
            self._latched = True
            self.reason = f"e-stop latch unreadable: {e}"[:120]
        return self._latched

    def close(self) -> None:
        if self._seg is not None:
            self._seg.close()
            self._seg = None
