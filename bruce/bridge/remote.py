"""The receiving side: read a robot's blackboard through its Zenoh bridge (``bruce shm ... --remote``, scripts).

>>> from bruce.bridge.remote import RemoteRobot
>>> with RemoteRobot("tcp/192.168.1.20:7447") as robot:               # robot=None: whichever bridge answers
...     rec, meta = robot.get("state", expected=schemas.STATE)         # current record (SchemaMismatch if it differs)
...     sub = robot.subscribe("state", expected=schemas.STATE)         # every sample: sub.get(timeout) ...
...     sub.stats()                                                    # received, gaps (missing seq), mismatches

Schema check: with ``expected`` (a schema or dtype the caller was built against) the remote schema's hash must
equal the expected one; otherwise :class:`bruce.shm.SchemaMismatch` names both (and a subscription drops every
sample whose attachment carries another hash, counting it in ``mismatched``). Without ``expected`` the remote
schema is taken as published.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from bruce.bridge import wire
from bruce.bridge.session import callback as zcallback
from bruce.bridge.session import open_session, remote_spec
from bruce.errors import UserError
from bruce.shm import layout as L
from bruce.shm.errors import SchemaMismatch
from bruce.shm.segment import _split_schema


def _expected_dtype(expected: Any) -> tuple[np.dtype, str, int] | None:
    if expected is None:
        return None

    return _split_schema(expected)


def check_schema(remote: wire.RemoteSchema, expected: Any) -> None:
    """SchemaMismatch if ``remote`` is not the ``expected`` schema/dtype (None: accept anything)."""
    exp = _expected_dtype(expected)
    if exp is None:
        return
    dt, name, ver = exp
    if L.dtype_hash(dt) != remote.hash or (name and remote.name and (name != remote.name or ver != remote.version)):
        raise SchemaMismatch(f"remote {wire.data_key(remote.robot, remote.segment)} has schema {remote.label()}, "
                             f"expected {L.schema_label(name, ver, dt)}")


@dataclass(frozen=True)
class Received:
    """One record from the robot: the record, its blackboard seq and writer stamp, and our arrival time."""

    record: np.void
    seq: int
    t_ns: int
    robot: str
    segment: str
    t_recv_mono_ns: int


class Subscription:
    """Every sample of one remote segment, in order, in a bounded queue (oldest dropped when full, counted)."""

    def __init__(self, robot: "RemoteRobot", segment: str, schema: wire.RemoteSchema, maxlen: int,
                 callback: Callable[[Received], None] | None) -> None:
        self.segment = segment
        self.schema = schema
        self.received = 0
        self.gaps = 0          # missing sequence numbers between consecutive samples (records lost on the way)
        self.out_of_order = 0
        self.mismatched = 0    # samples whose schema hash is not the one checked at subscription
        self.malformed = 0
        self.overflow = 0      # samples dropped because the consumer did not keep up
        self.first_seq = 0
        self.last_seq = 0
        self.errors: list[str] = []
        self._cb = callback
        self._q: "queue.Queue[Received]" = queue.Queue(maxsize=maxlen)
        self._lock = threading.Lock()
        self._latest: Received | None = None
        self._sub = robot.session.declare_subscriber(wire.data_key(schema.robot, segment),
                                                     zcallback(self._on_sample))

    def _error(self, msg: str) -> None:
        if not self.errors or self.errors[-1] != msg:
            self.errors.append(msg)
            del self.errors[:-20]

    def _on_sample(self, sample: Any) -> None:
        t = time.monotonic_ns()
        if str(sample.encoding) != wire.ENCODING_RECORD:
            return  # e.g. a JSON command on the user key
        try:
            att = sample.attachment
            meta = wire.unpack_attachment(None if att is None else bytes(att.to_bytes()))
            if meta.schema_hash != self.schema.hash:
                with self._lock:
                    self.mismatched += 1
                    self._error(f"{self.segment}: sample of schema #{meta.schema_hash.hex()[:8]}, subscribed to "
                                f"{self.schema.label()} (the robot's segment changed schema)")
                return
            rec = wire.decode_record(bytes(sample.payload.to_bytes()), self.schema.dtype)
        except wire.WireError as e:
            with self._lock:
                self.malformed += 1
                self._error(f"{self.segment}: {e}")
            return
        r = Received(rec, meta.seq, meta.t_ns, self.schema.robot, self.segment, t)
        with self._lock:
            if self.received == 0:
                self.first_seq = meta.seq
            elif meta.seq <= self.last_seq:
                self.out_of_order += 1
            elif meta.seq > self.last_seq + 2:
                self.gaps += (meta.seq - self.last_seq) // 2 - 1
            self.received += 1
            self.last_seq = max(self.last_seq, meta.seq)
            self._latest = r
        if self._cb is not None:
            self._cb(r)
            return
        while True:
            try:
                self._q.put_nowait(r)
                return
            except queue.Full:
                try:
                    self._q.get_nowait()
                    with self._lock:
                        self.overflow += 1
                except queue.Empty:
                    pass

    def get(self, timeout: float | None = None) -> Received:
        """The next sample (TimeoutError after ``timeout`` s)."""
        try:
            return self._q.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError(f"no {self.segment} sample within {timeout:g} s") from None

    def latest(self) -> Received | None:
        with self._lock:
            return self._latest

    def stats(self) -> dict[str, Any]:
        with self._lock:
            return {"segment": self.segment, "received": self.received, "first_seq": self.first_seq,
                    "last_seq": self.last_seq, "gaps": self.gaps, "out_of_order": self.out_of_order,
                    "mismatched": self.mismatched, "malformed": self.malformed, "overflow": self.overflow,
                    "errors": list(self.errors)}

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # noqa: BLE001 - session already closed
            pass


class RemoteRobot:
    """A connection to a robot's bridge. ``robot``: its namespace; None = the first bridge that answers."""

    def __init__(self, endpoint: str | None = None, robot: str | None = None, *, session: Any = None,
                 timeout: float = 3.0, config_file: str | None = None) -> None:
        if session is None and endpoint is None:
            raise UserError("a remote endpoint (or an open session) is needed")
        self.endpoint = endpoint
        self.timeout = timeout
        self._own = session is None
        self.session = open_session(remote_spec(endpoint, timeout, config_file)) if session is None else session
        self.robot = robot
        self._subs: list[Subscription] = []

    def __enter__(self) -> "RemoteRobot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for s in self._subs:
            s.close()
        self._subs.clear()
        if self._own and self.session is not None:
            self.session.close()
        self.session = None

    def _where(self) -> str:
        return f"robot {self.robot!r}" if self.robot else "any robot"

    def _get(self, key: str, timeout: float | None) -> list[Any]:
        """Replies (ok samples) to a ``get`` on ``key``, retried until one comes or ``timeout`` s pass (a just
        opened session may not have learnt the bridge's queryables yet)."""
        t_end = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            left = t_end - time.monotonic()
            replies = [r.ok for r in self.session.get(key, timeout=max(min(left, 1.0), 0.05)) if r.ok is not None]
            if replies or time.monotonic() >= t_end:
                return replies
            time.sleep(0.05)

    def schema(self, segment: str, expected: Any = None, timeout: float | None = None) -> wire.RemoteSchema:
        """The published schema of ``segment`` (checked against ``expected``); UserError if no bridge has it."""
        replies = self._get(wire.schema_key(self.robot or "*", segment), timeout)
        if not replies:
            raise UserError(f"no bridge of {self._where()} at {self.endpoint or 'the session'} publishes segment "
                            f"{segment!r} (absent there, or not in its --segments; `bruce shm ls --remote ...` lists them)")
        sch = wire.parse_schema(bytes(replies[0].payload.to_bytes()))
        if self.robot is None:
            self.robot = sch.robot
        check_schema(sch, expected)
        return sch

    def get(self, segment: str, expected: Any = None, timeout: float | None = None) -> Received:
        """The current record of ``segment`` (asked of the bridge, read from its blackboard at that moment)."""
        sch = self.schema(segment, expected, timeout)
        replies = self._get(wire.data_key(sch.robot, segment), timeout)
        for rep in replies:
            if str(rep.encoding) != wire.ENCODING_RECORD:
                continue
            att = rep.attachment
            meta = wire.unpack_attachment(None if att is None else bytes(att.to_bytes()))
            if meta.schema_hash != sch.hash:
                raise SchemaMismatch(f"remote {segment}: record of schema #{meta.schema_hash.hex()[:8]}, its schema "
                                     f"message says {sch.label()}")
            rec = wire.decode_record(bytes(rep.payload.to_bytes()), sch.dtype)
            return Received(rec, meta.seq, meta.t_ns, sch.robot, segment, time.monotonic_ns())
        raise UserError(f"the bridge of {sch.robot!r} has no record of {segment!r} yet (segment not attached)")

    def subscribe(self, segment: str, expected: Any = None, maxlen: int = 100000,
                  callback: Callable[[Received], None] | None = None) -> Subscription:
        """Every future sample of ``segment`` (schema fetched and checked first: SchemaMismatch, UserError).
        ``callback``: called with each :class:`Received` in Zenoh's thread (short, non-blocking) instead of queueing."""
        sch = self.schema(segment, expected)
        sub = Subscription(self, segment, sch, maxlen, callback)
        self._subs.append(sub)
        return sub

    def ls(self, timeout: float | None = None) -> list[dict[str, Any]]:
        """The ``_bridge/ls`` answer of every bridge reached (one dict per robot)."""
        replies = self._get(wire.ls_key(self.robot or "*"), timeout)
        out = []
        for rep in replies:
            try:
                out.append(json.loads(bytes(rep.payload.to_bytes())))
            except ValueError:
                continue
        if not out:
            raise UserError(f"no bridge of {self._where()} answered at {self.endpoint or 'the session'} "
                            "(is `bruce bridge zenoh` running there, listening on that endpoint?)")
        return sorted(out, key=lambda d: d.get("robot", ""))


class RecordView:
    """What :func:`bruce.shm.display.format_record` needs of a segment (name, dtype, schema name) for a remote one."""

    def __init__(self, schema: wire.RemoteSchema) -> None:
        self.name = schema.segment
        self.namespace = schema.robot
        self.dtype = schema.dtype
        self.schema_name = schema.name
        self.schema_version = schema.version
