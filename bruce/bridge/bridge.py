"""The Zenoh bridge process: blackboard segments -> Zenoh samples, and (only if allowed) remote commands -> ``user``.

Per published segment, one thread blocks in ``Segment.wait_newer`` (futex, no polling) and copies each new record
(or at most ``rate_hz`` records a second, the latest one) into a bounded queue; a second thread puts them on
``bruce/<robot>/<segment>`` (wire format: :mod:`bruce.bridge.wire`), so that the blackboard side never waits on
Zenoh. It only reads the blackboard, so it never slows a control loop; a record it misses (the bridge was
not scheduled for a whole writer period) shows up as a sequence gap at the receiver and in :meth:`stats`.

Remote commands (``allow_commands=True``): the bridge becomes the ``user`` segment's writer while it runs (like
``bruce shm set`` it creates/reclaims it and closes it without unlinking) and applies
:class:`bruce.bridge.commands.CommandGate`'s verdicts; every verdict is answered on ``bruce/<robot>/user/ack``.
Without it, commands are answered "disabled" and nothing is written.
"""

from __future__ import annotations

import atexit
import json
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from typing import Any

from bruce.bridge import wire
from bruce.bridge.commands import CommandGate
from bruce.bridge.session import (
    SessionSpec,
    authentication_gaps,
    bridge_spec,
    callback,
    open_session,
)
from bruce.errors import UserError
from bruce.shm import Segment, ShmError, estop
from bruce.shm import layout as L
from bruce.shm.admin import scan
from bruce.shm.estop import EstopMonitor
from bruce.shm.schemas import SCHEMAS

ATTACH_RETRY_S = 0.5  # a segment that does not exist yet is looked for again this often
WAIT_S = 0.25          # wait_newer timeout: how quickly a pump notices stop / a replaced segment
MAX_BACKLOG = 2000     # records of one segment waiting for Zenoh (4 s at 500 Hz) before the bridge drops them
CMD_QUEUE = 256        # commands waiting for the command thread; more are answered "queue full" (negative ack)
MAX_ZIDS = 4096        # source zids remembered (with their link's identity); beyond that the memory starts afresh


@dataclass
class PumpStats:
    """Per published segment: records published, records the bridge missed (blackboard seq skipped), errors."""

    published: int = 0
    missed: int = 0  # records not published: missed at the blackboard (not scheduled in time) + backlog_dropped
    backlog_dropped: int = 0
    last_seq: int = 0
    attached: bool = False
    schema: str = ""
    errors: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class BridgeOptions:
    """What ``bruce bridge zenoh`` was asked for. ``segments``: None = every schema of the stack."""

    robot: str
    segments: tuple[str, ...] | None = None
    rate_hz: float | None = None  # None: full rate
    allow_commands: bool = False
    deadline_s: float = 0.5
    session: SessionSpec = field(default_factory=bridge_spec)
    rt_priority: int = 0  # > 0: the segment threads (only them) run SCHED_FIFO at this priority (see docs/bridge.md)


class ZenohBridge:
    """Run with :meth:`start` / :meth:`stop` (or as a context manager); :meth:`stats` reports counters."""

    def __init__(self, opts: BridgeOptions) -> None:
        self.opts = opts
        wire.data_key(opts.robot, "user")  # validates the robot name
        segs = tuple(SCHEMAS) if opts.segments is None else opts.segments
        for s in segs:
            wire.data_key(opts.robot, s)
        if opts.rate_hz is not None and not opts.rate_hz > 0:
            raise UserError(f"--rate must be > 0 Hz or 'full', got {opts.rate_hz!r}")
        if opts.allow_commands:
            gaps = authentication_gaps(opts.session)
            if gaps:
                raise UserError(f"--allow-commands on {', '.join(gaps)} (not loopback) needs authentication: set "
                                "user/password or mutual TLS in --zenoh-config (docs/bridge.md)")
        self.segments = segs
        self.gate = CommandGate(opts.allow_commands, opts.deadline_s)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._stats = {s: PumpStats() for s in segs}
        self._schemas: dict[str, bytes] = {}  # segment -> schema JSON (for queries)
        self._current: dict[str, Any] = {}    # segment -> attached reader Segment (for queries)
        self._lock = threading.Lock()
        self._session: Any = None
        self._user: Any = None  # the user Segment we write (allow_commands only)
        self._cmd_q: "queue.Queue[tuple[bytes, str | None] | None]" = queue.Queue(maxsize=CMD_QUEUE)
        self._gate_lock = threading.Lock()  # the gate and the user segment: command thread, watchdog, reset
        self._cmd_thread: threading.Thread | None = None
        self._link_auth: dict[str, str] = {}  # remote zid -> authenticated id of its link ("" if none)
        self._estop_shm = False  # a remote e-stop latched the blackboard's e-stop (bruce.shm.estop) too
        self._estop_monitor: Any = None
        self._decls: list[Any] = []
        self.command_errors: list[str] = []

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "ZenohBridge":
        import zenoh

        if self._session is not None or self._stop.is_set():
            raise RuntimeError("a ZenohBridge starts once")
        if self.opts.rt_priority > 0:
            _probe_fifo(self.opts.rt_priority)
        if self.opts.allow_commands:
            from bruce.shm import Segment, WriterExists
            from bruce.shm.schemas import USER

            try:
                self._user = Segment.create("user", USER, namespace=self.opts.robot, unlink_on_exit=False)
            except WriterExists as e:
                raise UserError(f"--allow-commands: cannot become the writer of `user`: {e}") from None
        try:
            self._session = open_session(self.opts.session)
        except BaseException:
            self._close_user()
            raise
        atexit.register(self.stop)  # threads blocked in wait_newer and the session must not outlive the interpreter
        try:
            self._declare()
        except BaseException:
            self.stop()
            raise
        return self

    def _declare(self) -> None:
        import zenoh

        s = self._session
        r = self.opts.robot
        self._decls.append(s.declare_queryable(wire.ls_key(r), callback(self._on_ls_query)))
        for seg in self.segments:
            self._decls.append(s.declare_queryable(wire.data_key(r, seg),
                                                   callback(partial(self._on_record_query, seg))))
            self._decls.append(s.declare_queryable(wire.schema_key(r, seg),
                                                   callback(partial(self._on_schema_query, seg))))
        self._ack_pub = s.declare_publisher(wire.ack_key(r), encoding=zenoh.Encoding(wire.ENCODING_JSON),
                                            priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
        self._decls.append(s.declare_subscriber(wire.data_key(r, "user"), callback(self._on_command),
                                                allowed_origin=zenoh.Locality.REMOTE))
        for seg in self.segments:
            t = threading.Thread(target=self._pump, args=(seg,), name=f"bridge-{seg}", daemon=True)
            t.start()
            self._threads.append(t)
        self._start_command_thread()
        if self._user is not None:
            t = threading.Thread(target=self._watchdog, name="bridge-watchdog", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        """Stop the threads; with commands allowed and a remote command in force, leave ``user`` at zero velocity."""
        atexit.unregister(self.stop)
        self._stop.set()
        try:
            self._cmd_q.put_nowait(None)  # wakes the command thread
        except queue.Full:
            pass
        for t in list(self._threads):
            t.join(timeout=2.0)
        self._threads.clear()
        if self._user is not None and self.gate.active:
            with self._gate_lock:
                self._write_user(self.gate.check_timeout(self._user_base(),
                                                         time.monotonic_ns() + self.gate.deadline_ns + 1))
        for d in self._decls:
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be closed
                pass
        self._decls.clear()
        if self._estop_monitor is not None:
            self._estop_monitor.close()
            self._estop_monitor = None
        if self._session is not None:
            self._session.close()
            self._session = None
        with self._lock:
            for seg in self._current.values():
                seg.close()
            self._current.clear()
        self._close_user()

    def _close_user(self) -> None:
        if self._user is not None:
            self._user.close(unlink=False)  # like `bruce shm set`: the last command stays on the blackboard
            self._user = None

    def __enter__(self) -> "ZenohBridge":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until :meth:`stop` is called from another thread (or ``timeout``); True if stopped."""
        return self._stop.wait(timeout)

    def stats(self) -> dict[str, Any]:
        with self._lock:
            segs = {k: {"published": v.published, "missed": v.missed, "backlog_dropped": v.backlog_dropped,
                        "last_seq": v.last_seq,
                        "attached": v.attached, "schema": v.schema, "errors": list(v.errors[-5:])}
                    for k, v in self._stats.items()}
        return {"robot": self.opts.robot, "pid": os.getpid(), "rate_hz": self.opts.rate_hz,
                "segments": segs, "commands": self.gate.stats()}

    # ------------------------------------------------------------------ telemetry
    def _note(self, seg: str, msg: str) -> None:
        with self._lock:
            errs = self._stats[seg].errors
            if not errs or errs[-1] != msg:
                errs.append(msg)
                del errs[:-20]

    def _attach(self, seg: str) -> Any:
        """Attach to ``seg`` (retrying until it exists or stop); put its schema once; None if stopped."""
        while not self._stop.is_set():
            try:
                reader = Segment.attach(seg, None, namespace=self.opts.robot)
            except ShmError as e:
                self._note(seg, str(e))
                self._stop.wait(ATTACH_RETRY_S)
                continue
            doc = wire.schema_json(self.opts.robot, seg, reader.dtype, reader.schema_name, reader.schema_version,
                                   self.opts.rate_hz)
            with self._lock:
                old = self._current.pop(seg, None)
                self._current[seg] = reader
                self._schemas[seg] = doc
                st = self._stats[seg]
                st.attached = True
                st.schema = L.schema_label(reader.schema_name, reader.schema_version, reader.dtype)
            if old is not None:
                old.close()
            self._session.put(wire.schema_key(self.opts.robot, seg), doc, encoding=wire.ENCODING_JSON)
            return reader
        return None

    def _pump(self, seg: str) -> None:
        """Blackboard side of one segment: wait for each record, copy it, hand it to the segment's sender thread.

        Zenoh is called only by the sender thread, so that this thread never waits on Zenoh's internal locks
        (held by its normally scheduled I/O threads) and is back in wait_newer within microseconds.
        """
        if self.opts.rt_priority > 0:
            _set_fifo(self.opts.rt_priority)
        out: "queue.SimpleQueue[tuple[bytes, bytes] | None]" = queue.SimpleQueue()
        sender = threading.Thread(target=self._send, args=(seg, out), name=f"bridge-{seg}-send", daemon=True)
        sender.start()
        period_ns = None if self.opts.rate_hz is None else int(1e9 / self.opts.rate_hz)
        st = self._stats[seg]
        try:
            while not self._stop.is_set():
                reader = self._attach(seg)
                if reader is None:
                    return
                h = L.dtype_hash(reader.dtype)
                last = reader.seq() & ~1
                if last > 0:  # publish the current record at once (a slow segment is visible immediately)
                    last -= 2
                first = True
                next_ns = 0
                while not self._stop.is_set():
                    try:
                        rec, seq, t_ns = reader.wait_newer(last, WAIT_S)
                    except TimeoutError:
                        if reader.is_orphaned():
                            self._note(seg, "segment replaced: re-attaching")
                            break
                        continue
                    except ShmError as e:  # a writer died mid-write: wait for a new one
                        self._note(seg, str(e))
                        self._stop.wait(WAIT_S)
                        continue
                    if out.qsize() < MAX_BACKLOG:
                        out.put((rec.tobytes(), wire.pack_attachment(seq, t_ns, h)))
                    else:  # Zenoh has not taken the last MAX_BACKLOG records (link down or far too slow)
                        st.backlog_dropped += 1
                        st.missed += 1
                    if not first and seq > last + 2 and period_ns is None:
                        st.missed += (seq - last) // 2 - 1  # counters: plain ints (GIL), no lock in this loop
                    first = False
                    st.last_seq = seq
                    last = seq
                    if period_ns is not None:
                        now = time.monotonic_ns()
                        next_ns = max(next_ns + period_ns, now)
                        self._stop.wait((next_ns - now) / 1e9)
        finally:
            out.put(None)
            sender.join(timeout=2.0)

    def _send(self, seg: str, q: "queue.SimpleQueue[tuple[bytes, bytes] | None]") -> None:
        """Zenoh side of one segment: put every record handed over by :meth:`_pump`, in order."""
        import zenoh

        if self.opts.rt_priority > 0:
            _set_fifo(self.opts.rt_priority)
        # not express: Zenoh batches samples when its I/O thread lags. BLOCK: when Zenoh's queue is full this
        # thread waits instead of Zenoh dropping the sample; the blackboard side keeps reading meanwhile, into a
        # backlog bounded by MAX_BACKLOG (a dead link is closed by Zenoh after its block timeout)
        pub = self._session.declare_publisher(wire.data_key(self.opts.robot, seg),
                                              encoding=zenoh.Encoding(wire.ENCODING_RECORD),
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        st = self._stats[seg]
        try:
            while True:
                item = q.get()
                if item is None:
                    return
                pub.put(item[0], attachment=item[1])  # releases the GIL while in Zenoh
                st.published += 1
        finally:
            pub.undeclare()

    def _reader(self, seg: str) -> Any:
        with self._lock:
            return self._current.get(seg)

    def _on_record_query(self, seg: str, query: Any) -> None:
        """A ``get`` on ``bruce/<robot>/<seg>``: reply with the current record (same format as a sample)."""
        with self._lock:
            reader = self._current.get(seg)
            if reader is None:
                return
            try:
                rec, seq, t_ns = reader.read()
            except ShmError:
                return
            h = L.dtype_hash(reader.dtype)
        query.reply(wire.data_key(self.opts.robot, seg), rec.tobytes(), encoding=wire.ENCODING_RECORD,
                    attachment=wire.pack_attachment(seq, t_ns, h))

    def _on_schema_query(self, seg: str, query: Any) -> None:
        with self._lock:
            doc = self._schemas.get(seg)
        if doc is not None:
            query.reply(wire.schema_key(self.opts.robot, seg), doc, encoding=wire.ENCODING_JSON)

    def _on_ls_query(self, query: Any) -> None:
        entries = [e.to_json() for e in scan(self.opts.robot, window=0.0)]
        published = set(self.segments)
        for e in entries:
            e["published"] = e["name"] in published
        doc = {"robot": self.opts.robot, "bridge": self.stats(), "segments": entries}
        query.reply(wire.ls_key(self.opts.robot), json.dumps(doc, separators=(",", ":")).encode(),
                    encoding=wire.ENCODING_JSON)

    # ------------------------------------------------------------------ commands
    def _identity(self, sample: Any) -> str | None:
        """Who Zenoh says sent ``sample``: the authenticated id of the link to the sample's source node (the
        client certificate's common name with mutual TLS), else ``zid:<source Zenoh id>``; None without source
        info. The source id is the publishing session's (set by :class:`CommandSender`); a node it reaches us
        through (a router) has the link, so a routed command is named by its zid (the router authenticated it)."""
        si = sample.source_info
        if si is None:
            return None
        zid = str(si.source_id.zid)
        auth = self._link_auth.get(zid)
        if auth is None:  # a zid not seen yet: a new link, or a sender behind a router (remembered as "")
            if len(self._link_auth) >= MAX_ZIDS:
                self._link_auth.clear()
            try:
                for ln in self._session.info.links():
                    self._link_auth[str(ln.zid)] = ln.auth_identifier or ""
            except Exception:  # noqa: BLE001 - the session is closing
                pass
            auth = self._link_auth.setdefault(zid, "")
        return auth or f"zid:{zid}"

    def _on_command(self, sample: Any) -> None:
        if str(sample.encoding) != wire.ENCODING_JSON:
            return  # a record sample of the user segment (another bridge's telemetry), not a command
        try:
            raw = bytes(sample.payload.to_bytes())
            ident = self._identity(sample)
        except Exception as e:  # noqa: BLE001 - Zenoh's thread must survive any sample
            self._command_error(f"unreadable command sample: {e}")
            return
        try:
            self._cmd_q.put_nowait((raw, ident))
        except queue.Full:  # answered, not dropped silently: the sender learns its command was not applied
            self.gate.rejected += 1
            try:
                cmd = wire.decode_command(raw)
                who: tuple[str, int] = (cmd.sender, cmd.seq)
            except wire.WireError:
                who = ("", -1)
            self._ack({"sender": who[0], "seq": who[1], "accepted": False, "identity": ident, "user_seq": None,
                       "error": f"command queue full ({self._cmd_q.maxsize} waiting): dropped"})

    def _command_error(self, msg: str) -> None:
        self.command_errors.append(msg)
        del self.command_errors[:-20]

    def _user_base(self) -> Any:
        if self._user is None:
            return None
        rec, seq, _t = self._user.read()
        return rec if seq > 0 else None

    def _write_user(self, rec: Any) -> int | None:
        if rec is None or self._user is None:
            return None
        return self._user.write(rec, t_ns=int(rec["t_ns"]))

    def _ack(self, doc: dict[str, Any]) -> None:
        try:
            self._ack_pub.put(json.dumps(doc, separators=(",", ":")).encode())
        except Exception:  # noqa: BLE001 - session closing
            pass

    def _command_loop(self) -> None:
        """Decide on each queued command (under the gate lock) and answer it; one bad message is one rejection."""
        if self.opts.rt_priority > 0:  # a normally scheduled thread holding the GIL would delay the segment threads
            _set_fifo(self.opts.rt_priority)
        while not self._stop.is_set():
            item = self._cmd_q.get()
            if item is None:
                continue  # the wake-up of stop()
            raw, ident = item
            try:
                with self._gate_lock:
                    was_latched = self.gate.estop_latched
                    v = self.gate.decide(raw, self._user_base(), time.time_ns(), time.monotonic_ns(), ident)
                    user_seq = self._write_user(v.record) if v.accepted else None
                if not v.accepted:
                    self._command_error(v.error)
                elif self.gate.estop_latched and not was_latched:
                    self._latch_blackboard_estop(v.identity or v.sender)
                self._ack(v.ack(user_seq))
            except Exception as e:  # noqa: BLE001 - e.g. the user segment failed: answer and go on
                self._command_error(f"command failed: {type(e).__name__}: {e}")
                self._ack({"sender": "", "seq": -1, "accepted": False, "identity": ident, "user_seq": None,
                           "error": f"command failed on the robot ({type(e).__name__})"})

    def _latch_blackboard_estop(self, who: str) -> None:
        """A remote e-stop also latches the blackboard's e-stop (drivers damp every joint until ``bruce shm estop
        --reset``, a local reset). Without a running stack there is no latch to set: the gate's latch alone holds."""
        try:
            estop.trigger(self.opts.robot, reason=f"remote e-stop via bridge ({who})"[:48],
                          source=estop.Source.BRIDGE)
        except (ShmError, OSError) as e:
            self._command_error(f"remote e-stop kept in the bridge only: {e}")
            return
        self._estop_shm = True

    def _estop_released_locally(self) -> bool:
        """Whether the blackboard latch this bridge set has since been released (``bruce shm estop --reset``)."""
        if not self._estop_shm:
            return False
        if self._estop_monitor is None:
            self._estop_monitor = EstopMonitor(self.opts.robot)
        return not self._estop_monitor.active()

    def _watchdog(self) -> None:
        """Loss of the sender, independent of the command thread: zero velocity after ``deadline_s`` without an
        accepted command, and at once if the command thread has died (it is then started again)."""
        poll = self.gate.deadline_ns / 1e9 / 5  # wake-ups only as often as the deadline check needs (GIL)
        while not self._stop.wait(poll):
            try:
                now = time.monotonic_ns()
                dead = self._cmd_thread is not None and not self._cmd_thread.is_alive()
                if not self._gate_lock.acquire(timeout=self.gate.deadline_ns / 1e9):
                    self._command_error("command thread holds the gate past the deadline")
                    continue
                try:
                    if dead and self.gate.active:
                        self.gate.last_accept_mono_ns = now - self.gate.deadline_ns - 1
                    rec = self.gate.check_timeout(self._user_base(), now)
                    user_seq = self._write_user(rec)
                finally:
                    self._gate_lock.release()
                if rec is not None:
                    why = "command thread died" if dead else f"no command for {self.gate.deadline_ns / 1e6:.0f} ms"
                    self._ack({"sender": self.gate.last_sender, "seq": None, "accepted": True, "event": "timeout",
                               "identity": self.gate.last_identity, "error": f"{why}: zero velocity",
                               "user_seq": user_seq})
                if dead and not self._stop.is_set():
                    self._command_error("command thread died: restarted")
                    self._start_command_thread()
                if self.gate.estop_latched and self._estop_released_locally():
                    self._estop_shm = False
                    user_seq = self.reset_estop()
                    self._ack({"sender": "*", "seq": None, "accepted": True, "event": "estop_reset",
                               "identity": None, "error": "e-stop reset locally", "user_seq": user_seq})
            except Exception as e:  # noqa: BLE001 - the watchdog itself must not die
                self._command_error(f"watchdog: {type(e).__name__}: {e}")

    def _start_command_thread(self) -> None:
        t = threading.Thread(target=self._command_loop, name="bridge-commands", daemon=True)
        t.start()
        self._cmd_thread = t
        self._threads.append(t)

    def reset_estop(self) -> int | None:
        """The local e-stop reset: clears the bridge's remote e-stop latch and writes estop = 0 at zero velocity
        (and releases the blackboard latch if this bridge set it and it is still set). Called when ``bruce shm
        estop --reset`` released the blackboard latch, or on SIGUSR1 to ``bruce bridge zenoh``. Returns the user
        seq written (None without --allow-commands)."""
        if self._user is None:
            return None
        if self._estop_shm:
            self._estop_shm = False
            try:
                estop.release(self.opts.robot, reason="reset (bridge SIGUSR1)", source=estop.Source.BRIDGE)
            except (ShmError, OSError) as e:
                self._command_error(f"e-stop release: {e}")
        with self._gate_lock:
            return self._write_user(self.gate.reset_estop(self._user_base(), time.monotonic_ns()))


def _probe_fifo(priority: int) -> None:
    """UserError now (not later in a segment thread) if SCHED_FIFO at ``priority`` is not permitted."""
    err: list[BaseException] = []

    def probe() -> None:
        try:
            _set_fifo(priority)
        except UserError as e:
            err.append(e)

    t = threading.Thread(target=probe, name="bridge-rt-probe")
    t.start()
    t.join()
    if err:
        raise err[0]


def fifo_permitted(priority: int = 1) -> bool:
    """Whether this process may run a thread SCHED_FIFO at ``priority`` (probed in a throwaway thread)."""
    try:
        _probe_fifo(priority)
    except UserError:
        return False
    return True


def _set_fifo(priority: int) -> None:
    """SCHED_FIFO for the calling thread only (Linux applies sched_setscheduler(0) to the thread)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as e:
        raise UserError(f"--rt-priority {priority}: cannot set SCHED_FIFO ({e}); needs root or CAP_SYS_NICE") from None
