"""Remote ``user`` commands: the bridge's gate (validation, deadline, loss of the sender) and a sender.

The gate is pure: it is given the clocks, decides, and returns the record to write (the bridge writes it).

* Disabled gate (bridge without --allow-commands): every command is rejected, nothing is written.
* A command is decoded (:func:`bruce.bridge.wire.decode_command`), checked for age (the sender's wall-clock
  ``t_wall_ns`` against ours: older than ``deadline_s`` -> dropped; more than ``deadline_s`` in the future ->
  dropped as clock skew), for order (a counter not above the sender's last one -> dropped), then validated by
  :func:`bruce.shm.schemas.validate_user_update` (types, ranges, NaN) on top of the current ``user`` record.
  Any failure: nothing is written.
* Loss of the sender: once a command was accepted, if no further command is accepted within ``deadline_s``
  (our monotonic clock), :meth:`CommandGate.check_timeout` returns the current record with vx = vy = yaw_rate = 0
  and walk = 0 (validated the same way): the robot stops walking and stands. It does so once per loss.
* Who sent it: the bridge passes the ``identity`` Zenoh authenticated for the sample's source (the client
  certificate's common name with mutual TLS, else ``zid:<Zenoh id>``; docs/bridge.md), or None when the sample
  carries no source information. Replay state (the last accepted ``seq``) is kept per ``(identity, sender)``, for
  as long as a replayed command could still pass the age check.
* Remote e-stop: once a remote command set ``estop = 1`` the gate is latched: every remote command that would
  leave ``estop = 0`` is rejected until :meth:`CommandGate.reset_estop` (a local reset, never a remote one; the
  bridge also latches the blackboard's e-stop, :mod:`bruce.shm.estop`, and resets the gate when that is released).
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from functools import partial
from typing import Any, Callable

import numpy as np

from bruce.bridge import wire
from bruce.bridge.session import callback
from bruce.enums import Source
from bruce.errors import UserError
from bruce.shm.schemas import validate_user_update

ZERO_VELOCITY = {"vx": 0.0, "vy": 0.0, "yaw_rate": 0.0, "walk": 0}
MAX_SENDERS = 1024  # distinct (identity, sender) pairs in the replay memory at once; more: new ones rejected
REPLAY_WINDOWS = 3  # a replay entry is kept this many deadlines after its last accept (age + clock-skew window)


@dataclass(frozen=True)
class Verdict:
    """The gate's decision on one command: ``record`` to write if accepted, else ``error`` (one line)."""

    accepted: bool
    error: str = ""
    record: np.void | None = None
    sender: str = ""
    seq: int = -1
    identity: str | None = None

    def ack(self, user_seq: int | None = None) -> dict[str, Any]:
        return {"sender": self.sender, "seq": self.seq, "accepted": self.accepted, "error": self.error,
                "user_seq": user_seq, "identity": self.identity}


class CommandGate:
    """Decides on remote commands for one ``user`` segment. Not thread-safe: one command thread calls it."""

    def __init__(self, enabled: bool, deadline_s: float) -> None:
        if not deadline_s > 0:
            raise UserError(f"command deadline must be > 0 s, got {deadline_s!r}")
        self.enabled = enabled
        self.deadline_ns = int(deadline_s * 1e9)
        self.last_sender = ""
        self.last_identity: str | None = None
        self._replay: dict[tuple[str | None, str], tuple[int, int]] = {}  # -> (last seq, accept time mono ns)
        self.estop_latched = False
        self.active = False  # a remote command is in force (loss of the sender -> zero velocity)
        self.last_accept_mono_ns = 0
        self.accepted = 0
        self.rejected = 0
        self.timeouts = 0

    @property
    def last_seq(self) -> int:
        """The last accepted seq of the last accepted sender (-1 before any)."""
        e = self._replay.get((self.last_identity, self.last_sender))
        return -1 if e is None else e[0]

    def _reject(self, error: str, sender: str = "", seq: int = -1, identity: str | None = None) -> Verdict:
        self.rejected += 1
        return Verdict(False, error, None, sender, seq, identity)

    def _prune(self, now_mono_ns: int) -> None:
        keep_ns = REPLAY_WINDOWS * self.deadline_ns
        for k in [k for k, (_s, t) in self._replay.items() if now_mono_ns - t > keep_ns]:
            del self._replay[k]

    def decide(self, raw: bytes, base: np.void | None, now_wall_ns: int, now_mono_ns: int,
               identity: str | None = None) -> Verdict:
        """The verdict on command bytes ``raw``; ``base``: the current ``user`` record (None: schema defaults);
        ``identity``: who Zenoh says sent it (None: unknown). Never raises: anything wrong is a rejection."""
        try:
            return self._decide(raw, base, now_wall_ns, now_mono_ns, identity)
        except Exception as e:  # noqa: BLE001 - a message must never take the command path down
            return self._reject(f"command not understood ({type(e).__name__}: {str(e)[:80]})", identity=identity)

    def _decide(self, raw: bytes, base: np.void | None, now_wall_ns: int, now_mono_ns: int,
                identity: str | None) -> Verdict:
        try:
            cmd = wire.decode_command(raw)
        except wire.WireError as e:
            return self._reject(str(e), identity=identity)
        rej = partial(self._reject, sender=cmd.sender, seq=cmd.seq, identity=identity)
        if not self.enabled:
            return rej("remote commands are disabled (bridge started without --allow-commands)")
        age = now_wall_ns - cmd.t_wall_ns
        if age > self.deadline_ns:
            return rej(f"command is {age / 1e6:.0f} ms old (deadline {self.deadline_ns / 1e6:.0f} ms)")
        if -age > self.deadline_ns:
            return rej(f"command is {-age / 1e6:.0f} ms in the future: clocks of sender and robot disagree "
                       "(synchronise them, e.g. NTP)")
        key = (identity, cmd.sender)
        self._prune(now_mono_ns)
        last = self._replay.get(key)
        if last is not None and cmd.seq <= last[0]:
            return rej(f"command {cmd.seq} arrived after {last[0]} (out of order or replayed, dropped)")
        if last is None and len(self._replay) >= MAX_SENDERS:
            return rej(f"more than {MAX_SENDERS} senders within {REPLAY_WINDOWS} deadlines: new sender refused")
        try:
            rec = validate_user_update(cmd.fields, base)
        except UserError as e:
            return rej(str(e))
        if self.estop_latched and int(rec["estop"]) == 0:
            return rej("remote e-stop is latched: only a local reset on the robot clears it")
        rec["t_ns"] = now_mono_ns
        rec["source"] = int(Source.BRIDGE)
        if int(rec["estop"]) == 1:
            self.estop_latched = True
        self._replay[key] = (cmd.seq, now_mono_ns)
        self.last_sender, self.last_identity = cmd.sender, identity
        self.active = True
        self.last_accept_mono_ns = now_mono_ns
        self.accepted += 1
        return Verdict(True, "", rec, cmd.sender, cmd.seq, identity)

    def reset_estop(self, base: np.void | None, now_mono_ns: int) -> np.void:
        """A local reset: clears the latch and returns the record to write (estop = 0, zero velocity, standing)."""
        self.estop_latched = False
        self.active = False
        rec = validate_user_update({**ZERO_VELOCITY, "estop": 0}, base)
        rec["t_ns"] = now_mono_ns
        rec["source"] = int(Source.BRIDGE)
        return rec

    def check_timeout(self, base: np.void | None, now_mono_ns: int) -> np.void | None:
        """The zero-velocity record to write if the remote sender went silent for the deadline, else None."""
        if not self.active or now_mono_ns - self.last_accept_mono_ns <= self.deadline_ns:
            return None
        self.active = False
        self.timeouts += 1
        rec = validate_user_update(ZERO_VELOCITY, base)
        rec["t_ns"] = now_mono_ns
        rec["source"] = int(Source.BRIDGE)
        return rec

    def stats(self) -> dict[str, Any]:
        return {"enabled": self.enabled, "deadline_s": self.deadline_ns / 1e9, "accepted": self.accepted,
                "rejected": self.rejected, "timeouts": self.timeouts, "active": self.active,
                "estop_latched": self.estop_latched, "senders": len(self._replay)}


class CommandSender:
    """Sends ``user`` commands to a bridge over an open Zenoh session and collects the bridge's verdicts.

    >>> s = CommandSender(session, "bruce")
    >>> s.send({"mode": "stand", "walk": 1, "vx": 0.2}, wait=1.0)   # -> the ack dict; UserError if rejected
    A teleop sends at >= 1 / deadline (e.g. 10 Hz for the default 0.5 s): when it stops, the robot stands.
    """

    def __init__(self, session: Any, robot: str, sender: str | None = None,
                 clock: Callable[[], int] = time.time_ns) -> None:
        import queue

        import zenoh

        self._session = session
        self.robot = robot
        self.sender = sender or f"{uuid.uuid4().hex[:12]}"
        self._clock = clock
        self._seq = 0
        self._acks: "queue.Queue[dict[str, Any]]" = queue.Queue()
        self._pub = session.declare_publisher(wire.data_key(robot, "user"), encoding=zenoh.Encoding(wire.ENCODING_JSON),
                                              priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
        self._sub = session.declare_subscriber(wire.ack_key(robot), callback(self._on_ack))

    def wait_ready(self, timeout: float = 3.0) -> bool:
        """Wait until a bridge's command subscriber is known to this session (a command put before that reaches
        nobody); True if one is."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self._pub.matching_status:
                time.sleep(0.05)  # our ack subscription travels the same way
                return True
            time.sleep(0.02)
        return False

    def _on_ack(self, sample: Any) -> None:
        import json

        try:
            doc = json.loads(bytes(sample.payload.to_bytes()))
        except ValueError:
            return
        if isinstance(doc, dict) and doc.get("sender") in (self.sender, "*"):
            self._acks.put(doc)

    def send(self, fields: dict[str, Any], wait: float = 0.0, t_wall_ns: int | None = None) -> dict[str, Any] | None:
        """Send one command; with ``wait`` > 0 s return the bridge's ack (UserError if rejected or none came)."""
        import queue

        self._seq += 1
        seq = self._seq
        import zenoh

        # source info: the bridge names the command by the authenticated link to this session (docs/bridge.md)
        self._pub.put(wire.encode_command(fields, self.sender, seq, self._clock() if t_wall_ns is None else t_wall_ns),
                      source_info=zenoh.SourceInfo(self._pub.id, seq))
        if wait <= 0:
            return None
        deadline = time.monotonic() + wait
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise UserError(f"no answer from a bridge of robot {self.robot!r} within {wait:g} s (is "
                                "`bruce bridge zenoh` running and reachable?)")
            try:
                ack = self._acks.get(timeout=left)
            except queue.Empty:
                continue
            if ack.get("seq") == seq and ack.get("sender") == self.sender:
                if not ack.get("accepted"):
                    raise UserError(f"command rejected by the bridge: {ack.get('error')}")
                return ack

    def acks(self) -> list[dict[str, Any]]:
        """Verdicts received and not yet consumed by :meth:`send` (including time-out notices)."""
        out = []
        while not self._acks.empty():
            out.append(self._acks.get_nowait())
        return out

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
