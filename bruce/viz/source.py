"""Where the viewers get records: the live blackboard (read only) or an MCAP recording (``bruce shm record``).

A *snapshot* is ``{segment: record}`` (numpy structured scalars of :mod:`bruce.shm.schemas`) for the segments that
have data. Live reading never waits on a segment (no futex waiter is registered, so a writer's publish costs the
same with or without a viewer): the viewer polls :meth:`LiveSource.poll` at its own frame rate and copies one record
per segment (~1-2 us each, seqlock-consistent).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bruce.errors import UserError
from bruce.log.reader import read_log
from bruce.shm import Segment, ShmError

VIEW_SEGMENTS = ("state", "plan", "joints", "supervisor", "sense", "command_joints", "user", "gains", "arms",
                 "arms_command")
"""Segments the view reads (the scene uses ``state``, ``plan`` and ``arms`` when there is one; any scalar of these can
be plotted). ``model`` (3 KB of matrices) is left out. ``arms``/``arms_command`` exist only with arm servos (arm bodies
in the simulator, or the hardware's Dynamixels): without them the arms are drawn at the held posture."""

Snapshot = dict[str, Any]


class LiveSource:
    """Reads the latest records of ``segments`` in namespace ``namespace``; segments that do not exist yet (or were
    re-created by a restarted stack) are (re)attached on a later :meth:`poll`."""

    def __init__(self, namespace: str, segments: tuple[str, ...] = VIEW_SEGMENTS, retry_s: float = 0.5):
        self.namespace = namespace
        self.segments = tuple(segments)
        self._segs: dict[str, Any] = {}
        self._next_try: dict[str, float] = {}
        self._retry_s = retry_s
        self.seqs: dict[str, int] = {}

    def _attach(self, name: str) -> Any:
        now = time.monotonic()
        if now < self._next_try.get(name, 0.0):
            return None
        self._next_try[name] = now + self._retry_s
        try:
            seg = Segment.attach(name, None, namespace=self.namespace)
        except ShmError:
            return None
        self._segs[name] = seg
        return seg

    def poll(self) -> Snapshot:
        """The latest record of every available segment (a segment whose writer left is dropped and re-attached)."""
        snap: Snapshot = {}
        for name in self.segments:
            seg = self._segs.get(name) or self._attach(name)
            if seg is None:
                continue
            try:
                rec, seq, _ = seg.read()
            except ShmError:
                self._drop(name)
                continue
            if seq == 0:
                continue
            if seg.stale or seg.is_orphaned():
                self._drop(name)  # the stack stopped or restarted: attach to the new segment when it appears
            self.seqs[name] = seq
            snap[name] = rec
        return snap

    def _drop(self, name: str) -> None:
        seg = self._segs.pop(name, None)
        if seg is not None:
            seg.close()

    def close(self) -> None:
        for name in list(self._segs):
            self._drop(name)


class ReplaySource:
    """A recording as a function of time: :meth:`at` gives the latest record of each segment at or before ``t``
    (seconds from the first ``state`` record, on the records' own ``t_ns`` clock: simulated time for lockstep
    logs). A log spanning a restart (time going back) is not supported: play its parts separately."""

    def __init__(self, path: str, segments: tuple[str, ...] = VIEW_SEGMENTS):
        log = read_log(path)
        self.path = path
        self.channels = {k: v for k, v in log.channels.items() if k in segments and len(v) > 0}
        if "state" not in self.channels:
            raise UserError(f"{path}: no 'state' records to replay (segments: {', '.join(log.channels) or 'none'})")
        self.truncated = log.truncated
        # the records' own time (simulated time in a lockstep log), else the writer's stamp
        self.t_ns = {k: (np.asarray(ch.records["t_ns"], np.int64) if "t_ns" in (ch.records.dtype.names or ())
                         else np.asarray(ch.t_ns, np.int64)) for k, ch in self.channels.items()}
        self.t0_ns = int(self.t_ns["state"][0])
        self.duration = float(self.t_ns["state"][-1] - self.t0_ns) / 1e9

    def at(self, t: float) -> Snapshot:
        """Snapshot at ``t`` seconds into the recording (clamped to [0, duration])."""
        t_ns = self.t0_ns + int(round(min(max(t, 0.0), self.duration) * 1e9))
        snap: Snapshot = {}
        for name, ch in self.channels.items():
            i = int(np.searchsorted(self.t_ns[name], t_ns, side="right")) - 1
            if i >= 0:
                snap[name] = ch.records[i]
        return snap

    def close(self) -> None:
        pass
