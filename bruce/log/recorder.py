"""Record every segment of a blackboard namespace to MCAP, at the full rate of each writer.

>>> from bruce.log.recorder import start_recorder
>>> rec = start_recorder("bruce", "run.mcap")          # a recorder subprocess; returns once it is attached
>>> ...                                                 # run the stack
>>> stats = rec.stop()  # {"messages": 15000, "gaps": 0, "segments": {"sense": {"messages":..., "gaps": 0,...}}}

How it keeps up without polling: one thread per segment blocks in ``Segment.wait_newer`` (a futex wait that
releases the GIL) and copies each new record as soon as it is published, so every write of every segment wakes
exactly the thread that records it, whatever the segment's rate. The records go through a queue to one writer
thread that appends them to the MCAP file. The recorder only ever reads the blackboard (readers cannot block or slow
a writer: seqlock). A *gap* is a write the recorder missed: two consecutive recorded sequence numbers of a segment
that differ by more than 2 (one write = +2); ``gaps`` counts the missed writes.

Crash safety: the file is written through an unbuffered descriptor, one ``write`` per MCAP record, in chunks of at
most ``chunk_size`` bytes or ``flush_interval`` seconds. A recorder killed with SIGKILL leaves a file whose every
completed chunk reads back (:func:`bruce.log.reader.read_log`, or mcap's ``NonSeekingReader``); at most the last
``flush_interval`` seconds are lost. A clean stop (``stop()``, Ctrl-C, SIGTERM) writes the MCAP summary and footer.

Run as a separate process (:func:`start_recorder`, ``bruce shm record``) the recorder has its own GIL and lowers
the interpreter's switch interval so that a waking segment thread gets the GIL within ~0.2 ms.

The file layout (topics, encodings, what ``sequence``/``log_time``/``publish_time`` hold) is in :mod:`bruce.log.format`.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from typing import Any, Sequence

from bruce.errors import UserError
from bruce.log import format as fmt
from bruce.shm import Segment
from bruce.shm import layout as L
from bruce.shm.errors import ShmError, StaleWriter
from bruce.shm.names import check_part, list_segments, resolve_namespace

SWITCH_INTERVAL_S = 0.0002  # GIL hand-over latency in a recorder process (CPython default: 5 ms > a 2 ms tick)
WAIT_S = 0.1                # a segment thread wakes at least this often to check for stop / a replaced segment
SCAN_S = 0.05               # how often the namespace is scanned for new segments
DRAIN_S = 0.01              # the writer thread appends the queued records this often
RT_PRIORITY = 1             # SCHED_FIFO priority of a recorder process: the lowest real-time one (below any
                            # real-time control process, above every normal process)


@dataclass
class SegmentStats:
    """What was recorded of one segment. ``gaps``: writes missed (sequence jumps); ``restarts``: the segment was
    replaced (re-created) and its sequence restarted."""

    messages: int = 0
    gaps: int = 0
    gap_events: int = 0
    restarts: int = 0
    first_seq: int = -1
    last_seq: int = -1
    bytes: int = 0

    def to_json(self) -> dict[str, int]:
        return asdict(self)


class _RawFile:
    """A write-through file for mcap.Writer: every ``write`` goes straight to the kernel (survives SIGKILL)."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o644)
        self.pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        mv = memoryview(data)
        n = len(mv)
        while mv:
            k = os.write(self.fd, mv)
            mv = mv[k:]
        self.pos += n
        return n

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class Recorder:
    """Records the segments of ``namespace`` to the MCAP file ``path`` from threads of the calling process.

    ``segments``: names to record (default: every segment of the namespace, including ones that appear later).
    ``compression``: "zstd", "lz4" or "none". ``chunk_size``: bytes per MCAP chunk; ``flush_interval``: seconds
    after which a partial chunk is written anyway (bounds what a crash loses). ``metadata``: extra strings stored
    in the file's ``bruce.recorder`` metadata record. ``encoding``: "both" (the raw ``bruce.numpy`` channel and a
    protobuf channel per segment), "raw" or "protobuf" (:mod:`bruce.log.format`).
    """

    def __init__(self, namespace: str | None, path: str, segments: Sequence[str] | None = None, *,
                 compression: str = "zstd", chunk_size: int = 1 << 20, flush_interval: float = 1.0,
                 metadata: dict[str, str] | None = None, encoding: str = "both") -> None:
        self.namespace = resolve_namespace(namespace)
        self.path = path
        self.wanted = None if segments is None else [check_part("segment", s) for s in segments]
        if compression not in ("zstd", "lz4", "none"):
            raise UserError(f"compression must be zstd, lz4 or none, got {compression!r}")
        self.compression = compression
        if encoding not in fmt.ENCODINGS:
            raise UserError(f"encoding must be one of {', '.join(fmt.ENCODINGS)}, got {encoding!r}")
        self.encoding = encoding
        self._enc: dict[int, Any] = {}  # channel id -> protobuf encoder of its messages (absent: raw bytes)
        self._also: dict[int, list[tuple[int, Any]]] = {}  # channel id -> further (channel id, encoder) per record
        self.chunk_size = int(chunk_size)
        self.flush_interval = float(flush_interval)
        self.metadata = dict(metadata or {})
        self.stats: dict[str, SegmentStats] = {}
        self.priority = "normal"  # scheduling of the recorder's threads (set by the process that runs it)
        self.started_ns = 0
        self.stopped_ns = 0
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._lock = threading.Lock()  # guards the mcap writer (channels are registered from segment threads)
        self._threads: dict[str, threading.Thread] = {}
        self._attached: set[str] = set()
        self._initial: list[str] = []
        self._channels: dict[tuple[str, str], int] = {}
        self._writer: Any = None
        self._file: _RawFile | None = None
        self._wthread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._result: dict[str, Any] | None = None
        self.failed = ""  # why recording stopped early (the file could not be written: disk full, size limit)

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "Recorder":
        """Open the file, write the MCAP header and metadata, attach to the segments present and start recording."""
        from mcap.writer import CompressionType, Writer


        d = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(d):
            raise UserError(f"{self.path}: directory {d} does not exist")
        try:
            self._file = _RawFile(self.path)
        except OSError as e:
            raise UserError(f"{self.path}: cannot write ({e.strerror})") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        # data CRCs: the DataEnd record carries the CRC-32 of the data section (readers can check the whole file)
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=comp[self.compression],
                              enable_data_crcs=True)
        self._writer.start(profile=fmt.PROFILE, library="bruce.log.recorder")
        self.started_ns = time.time_ns()
        meta = {"namespace": self.namespace, "host": socket.gethostname(), "pid": str(os.getpid()),
                "start_unix_ns": str(self.started_ns), "format": f"{fmt.SCHEMA_ENCODING}/{fmt.FORMAT_VERSION}",
                "encoding": self.encoding,
                "segments": ",".join(self.wanted) if self.wanted is not None else "*", **self.metadata}
        self._writer.add_metadata(fmt.META_RECORDER, meta)
        self._initial = self._scan()
        self._wthread = threading.Thread(target=self._write_loop, name="bruce-rec-writer", daemon=True)
        self._wthread.start()
        return self

    def is_ready(self) -> bool:
        """Whether the requested segments (``segments=None``: those present at start) are attached."""
        need = set(self.wanted) if self.wanted is not None else set(self._initial)
        return need <= self._attached

    def wait_ready(self, timeout: float = 5.0) -> bool:
        """Wait until :meth:`is_ready` (False after ``timeout`` seconds or if the recorder failed)."""
        deadline = time.monotonic() + timeout
        while not self.is_ready():
            if time.monotonic() >= deadline or self._stop.is_set():
                return False
            time.sleep(0.005)
        return True

    def stop(self) -> dict[str, Any]:
        """Stop recording, write the summary and close the file. Returns :meth:`summary` (idempotent)."""
        if self._result is not None:
            return self._result
        self._stop.set()
        if self._wthread is not None:
            self._wthread.join()  # first: it starts the segment threads (scan)
        for t in list(self._threads.values()):
            t.join(timeout=2 * WAIT_S + 1.0)
        self.stopped_ns = time.time_ns()

        with self._lock:
            if self._writer is not None:
                try:
                    if not self.failed:
                        self._drain(limit=None)
                        res = self.summary()
                        self._writer.add_metadata(fmt.META_STATS, {"json": json.dumps(res)})
                        self._writer.finish()
                except OSError as e:  # the disk filled up at the very end: the chunks before it stay readable
                    self._fail(e)
                self._writer = None
        if self._file is not None:
            try:
                self._file.close()
            except OSError as e:
                self._fail(e)
        self._result = self.summary()
        if self._error is not None:
            raise self._error
        return self._result

    def _fail(self, e: OSError) -> None:
        """The file cannot be written any more (ENOSPC, EFBIG, EIO): stop recording, keep the summary (#19). What
        was written before stays readable (``bruce log repair`` completes the file)."""
        if not self.failed:
            n = sum(st.messages for st in self.stats.values())
            self.failed = f"{self.path}: {e.strerror or e} after {n} queued messages: recording stopped"
        self._stop.set()

    def summary(self) -> dict[str, Any]:
        """``{"namespace", "path", "messages", "gaps", "duration_s", "segments": {name: SegmentStats}}`` now."""
        end = self.stopped_ns or time.time_ns()
        segs = {k: v.to_json() for k, v in sorted(self.stats.items())}
        return {"namespace": self.namespace, "path": self.path, "priority": self.priority, "failed": self.failed,
                "messages": sum(s["messages"] for s in segs.values()),
                "gaps": sum(s["gaps"] for s in segs.values()),
                "bytes": sum(s["bytes"] for s in segs.values()),
                "duration_s": max(end - self.started_ns, 0) / 1e9 if self.started_ns else 0.0,
                "segments": segs}

    # ------------------------------------------------------------------ segment threads
    def _scan(self) -> list[str]:
        present = list_segments(self.namespace)
        names = present if self.wanted is None else [n for n in self.wanted if n in present]
        for n in names:
            if n not in self._threads:
                self.stats.setdefault(n, SegmentStats())
                t = threading.Thread(target=self._segment_loop, args=(n,), name=f"bruce-rec-{n}", daemon=True)
                self._threads[n] = t
                t.start()
        return names

    def _channel(self, seg: Any) -> int:
        """The MCAP channel of ``seg`` (its name and dtype), registering schema and channel on first use."""
        key = (seg.name, L.dtype_hash(seg.dtype).hex())
        with self._lock:
            cid = self._channels.get(key)
            if cid is None:
                cid = fmt.register_channels(self._writer, self.encoding, self.namespace, seg.name, seg.dtype,
                                            seg.schema_name, seg.schema_version, self._enc, self._also,
                                            {"log_time": "recorder wall clock, unix ns"})
                self._channels[key] = cid
        return cid

    def _attach(self, name: str) -> Any:
        while not self._stop.is_set():
            try:
                return Segment.attach(name, None, namespace=self.namespace)
            except ShmError:
                self._stop.wait(WAIT_S)
        return None

    def _emit(self, st: SegmentStats, cid: int, rec: Any, seq: int, t_ns: int, prev: int) -> int:
        """Queue one record (sequence ``seq``) and count the writes missed since ``prev`` (-1: first of this
        attachment). Returns ``seq``."""
        if prev >= 0:
            d = seq - prev
            if d > 2:
                st.gaps += d // 2 - 1
                st.gap_events += 1
        elif st.first_seq >= 0:
            st.restarts += 1
        if st.first_seq < 0:
            st.first_seq = seq
        data = rec.tobytes()
        self._q.put((cid, data, seq, t_ns, time.time_ns()))
        st.messages += 1
        st.bytes += len(data)
        st.last_seq = seq
        return seq

    def _catch_up(self, seg: Any, st: SegmentStats, cid: int, seq: int, prev: int) -> int:
        """Woke late (``seq`` more than one write after ``prev``): queue the missed records still in the segment's
        history ring (:meth:`bruce.shm.Segment.read_since`), oldest first; only those overwritten count as gaps."""
        if prev < 0 or seq - prev <= 2 or not seg.history:
            return prev
        for r, s, t in seg.read_since(prev, until=seq - 2):
            prev = self._emit(st, cid, r, s, t, prev)
        return prev

    def _segment_loop(self, name: str) -> None:
        st = self.stats[name]
        try:
            while not self._stop.is_set():
                seg = self._attach(name)
                if seg is None:
                    return
                try:
                    cid = self._channel(seg)
                    rec, seq, t_ns = seg.read()
                    # ready only after the first read: a write that follows start_recorder() is then newer than
                    # what this thread has seen, never silently replaced before it looked
                    self._attached.add(name)
                    prev = -1
                    fresh = seq > 0  # seq 0: nothing written yet
                    while True:
                        if fresh:
                            prev = self._catch_up(seg, st, cid, seq, prev)
                            prev = self._emit(st, cid, rec, seq, t_ns, prev)
                        if self._stop.is_set():
                            try:  # a write that came while this thread was busy
                                rec, seq, t_ns = seg.read()
                            except StaleWriter:
                                return
                            if seq > max(prev, 0):
                                prev = self._catch_up(seg, st, cid, seq, prev)
                                self._emit(st, cid, rec, seq, t_ns, prev)
                            return
                        try:
                            rec, seq, t_ns = seg.wait_newer(max(prev, 0), WAIT_S)
                            fresh = True
                        except (TimeoutError, StaleWriter):
                            fresh = False
                            if seg.is_orphaned():
                                break  # replaced or removed: attach to the new one
                finally:
                    seg.close()
        except BaseException as e:  # noqa: BLE001 - reported by stop()
            self._error = e
            self._stop.set()

    # ------------------------------------------------------------------ writer thread
    def _drain(self, limit: int | None = 256) -> int:
        """Append queued records to the file (caller holds the lock); at most ``limit`` (None: until empty)."""
        w = self._writer
        q = self._q
        n = 0
        while limit is None or n < limit:  # a limit lets segment threads register channels now and then
            try:
                cid, data, seq, t_ns, log_ns = q.get_nowait()
            except queue.Empty:
                break
            self._add(w, cid, log_ns, data, t_ns if t_ns > 0 else 0, seq % 4294967296)
            n += 1
        return n

    def _add(self, w: Any, cid: int, log_ns: int, data: bytes, t_ns: int, seq: int) -> None:
        """One record into its channel(s): raw bytes, or protobuf (encoded here, in the writer thread)."""
        enc = self._enc.get(cid)
        w.add_message(cid, log_ns, data if enc is None else enc.encode_bytes(data), t_ns, seq)
        for xcid, xenc in self._also.get(cid, ()):
            w.add_message(xcid, log_ns, xenc.encode_bytes(data), t_ns, seq)

    def _write_loop(self) -> None:
        last_flush = last_scan = time.monotonic()
        try:
            while not self._stop.is_set():
                # batch: one wake-up per DRAIN_S rather than one per record (fewer context switches on 2 cores)
                self._stop.wait(DRAIN_S)
                with self._lock:
                    self._drain(limit=None)
                    now = time.monotonic()
                    if now - last_flush >= self.flush_interval:
                        self._writer.flush()  # finishes the chunk in progress: what a crash can lose is bounded
                        last_flush = now
                if now - last_scan >= SCAN_S:
                    self._scan()
                    last_scan = now
        except OSError as e:  # the file cannot be written (disk full): a health fault, not a crash
            self._fail(e)
        except BaseException as e:  # noqa: BLE001 - reported by stop()
            self._error = e
            self._stop.set()


# ---------------------------------------------------------------------------------------------------- handles
class RecorderProcess:
    """A recorder running in a child process (``python -m bruce.log.recorder``); see :func:`start_recorder`."""

    def __init__(self, proc: subprocess.Popen, path: str) -> None:
        self.proc = proc
        self.path = path
        self.ready_info: dict[str, Any] | None = None
        self._result: dict[str, Any] | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait_ready(self, timeout: float = 10.0) -> bool:
        """Wait for the child's "ready" line (its segments attached). False on timeout or if it died."""
        if self.ready_info is not None:
            return True
        assert self.proc.stdout is not None
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not r:
            return False
        line = self.proc.stdout.readline()
        if not line:
            return False
        self.ready_info = json.loads(line)
        return bool(self.ready_info.get("ready"))

    def stop(self, timeout: float = 10.0) -> dict[str, Any]:
        """Stop the recorder cleanly (SIGTERM), wait for it and return its stats (as :meth:`Recorder.summary`)."""
        if self._result is not None:
            return self._result
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        lines = [ln for ln in (out or "").splitlines() if ln.strip()]
        for ln in reversed(lines):
            d = json.loads(ln)
            if "segments" in d:
                self._result = d
                return d

        tail = (err or "").strip().splitlines()
        raise UserError(f"recorder pid {self.proc.pid} exited with code {self.proc.returncode} without stats"
                        + (f": {tail[-1]}" if tail else ""))

    def failure(self) -> str | None:
        """Live check (the supervisor's health loop): None while recording; the reason once the recorder stopped
        by itself (it could not write the file, or died). Never blocks for long."""
        if self.proc.poll() is None:
            return None
        try:
            res = self.stop(timeout=1.0)
        except Exception as e:  # noqa: BLE001 - died without stats
            return f"recorder died: {e}"
        return res.get("failed") or f"recorder exited (code {self.proc.returncode})"

    def kill(self) -> None:
        """SIGKILL the recorder (the file stays readable up to its last completed chunk)."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


class RecorderThread:
    """A :class:`Recorder` in the calling process (same interface as :class:`RecorderProcess`)."""

    def __init__(self, rec: Recorder) -> None:
        self.recorder = rec
        self.path = rec.path
        self.pid = os.getpid()

    def wait_ready(self, timeout: float = 10.0) -> bool:
        return self.recorder.wait_ready(timeout)

    def stop(self, timeout: float = 10.0) -> dict[str, Any]:
        return self.recorder.stop()

    def failure(self) -> str | None:
        """None while recording; why it stopped by itself otherwise (see :meth:`RecorderProcess.failure`)."""
        return self.recorder.failed or None


def start_recorder(namespace: str | None, path: str, segments: Sequence[str] | None = None, *,
                   process: bool = True, wait: bool = True, timeout: float = 10.0,
                   compression: str = "zstd", flush_interval: float = 1.0, priority: str = "rt",
                   metadata: dict[str, str] | None = None, encoding: str = "both") -> RecorderProcess | RecorderThread:
    """Start recording ``namespace`` to ``path``; returns a handle whose ``stop()`` returns the stats.

    ``segments``: the names to record (default: all, also those created later). ``process``: run the recorder in a
    child process (default; it then never competes for the caller's GIL and stops by itself if the caller dies)
    or in threads of this process. ``wait``: return only once the requested segments (default: those present now)
    are attached, so that nothing written after this call is missed; raises UserError if that takes longer than
    ``timeout`` seconds. Stats: ``{"messages", "gaps", "bytes", "duration_s", "segments": {name: {"messages",
    "gaps", "gap_events", "restarts", "first_seq", "last_seq", "bytes"}}}``.
    """
    ns = resolve_namespace(namespace)
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UserError(f"{path}: directory {d} does not exist")
    if not process:
        rec = Recorder(ns, path, segments, compression=compression, flush_interval=flush_interval,
                       metadata=metadata, encoding=encoding).start()
        h: RecorderProcess | RecorderThread = RecorderThread(rec)
    else:
        cmd = [sys.executable, "-m", "bruce.log.recorder", "--robot", ns, path, "--parent", str(os.getpid()),
               "--compression", compression, "--flush-interval", repr(flush_interval), "--priority", priority,
               "--encoding", encoding]
        if segments is not None:
            cmd += ["--segments", ",".join(segments)]
        for k, v in (metadata or {}).items():
            cmd += ["--meta", f"{k}={v}"]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        h = RecorderProcess(proc, path)
    if wait and not h.wait_ready(timeout):
        why = f"not ready within {timeout:g} s (segments {','.join(segments) if segments else 'present now'} " \
              "not attached)"
        try:
            h.stop(timeout=2.0)
        except UserError as e:  # it died: its own error says why
            why = str(e)
        raise UserError(f"recorder for namespace {ns!r}: {why}")
    return h


# ---------------------------------------------------------------------------------------------------- running
def _status_line(s: dict[str, Any]) -> str:
    return (f"recording {s['namespace']} -> {s['path']}  {s['duration_s']:6.1f} s  {len(s['segments'])} segments  "
            f"{s['messages']} msgs  {s['bytes'] / 1e6:.1f} MB raw  gaps {s['gaps']}")

def set_priority(priority: str) -> str:
    """Scheduling of the calling thread (and of threads it starts later): "rt" = SCHED_FIFO at the lowest real-time
    priority (1), "normal" = unchanged. Returns what was applied ("normal" if "rt" is not permitted)."""
    if priority == "rt":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
            return "rt"
        except (PermissionError, OSError, AttributeError):
            return "normal"
    return "normal"

def _install_signals(child: bool) -> None:
    """SIGTERM stops cleanly; SIGINT too, except in a child of start_recorder (the parent decides when to stop,
    so that a Ctrl-C meant for the stack still records its safe stop)."""

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, signal.SIG_IGN if child else signal.default_int_handler)

def run_recorder(rec: Recorder, duration: float | None, status: bool, parent: int = 0, on_ready: Any = None,
         priority: str = "rt") -> dict[str, Any]:
    """Record until ``duration``, Ctrl-C/SIGTERM, or the death of ``parent``; returns the stats."""
    import gc

    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.freeze()  # import-time objects out of the collector's way: collections only scan what recording allocates
    rec.priority = set_priority(priority)  # before start(): the recorder's threads inherit it
    _install_signals(child=bool(parent))
    tty = status and sys.stderr.isatty()
    rec.start()
    try:
        t_end = None if duration is None else time.monotonic() + duration
        next_status = time.monotonic()
        while t_end is None or time.monotonic() < t_end:
            if rec._stop.is_set() or (parent and os.getppid() != parent):
                break
            if on_ready is not None and rec.is_ready():
                on_ready(True)
                on_ready = None
            if tty and time.monotonic() >= next_status:
                sys.stderr.write("\r" + _status_line(rec.summary()) + "\x1b[K")
                sys.stderr.flush()
                next_status += 0.5
            time.sleep(0.05 if t_end is None else max(0.0, min(0.05, t_end - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the summary short
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            res = rec.stop()
        finally:
            signal.signal(signal.SIGINT, old)
        if tty:
            sys.stderr.write("\r" + _status_line(res) + "\x1b[K\n")
    return res



def _child_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of the recorder child (written by :func:`start_recorder`; ``bruce shm record`` has the user's)."""
    p.add_argument("file")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--segments", type=lambda t: [x for x in t.split(",") if x], default=None)
    p.add_argument("--compression", default="zstd")
    p.add_argument("--encoding", default="both")
    p.add_argument("--priority", default="rt")
    p.add_argument("--flush-interval", type=float, default=1.0)


def main(argv: list[str] | None = None) -> int:
    """``python -m bruce.log.recorder``: the child of :func:`start_recorder`. Prints one JSON line when its segments
    are attached (``{"ready": true}``) and one with the stats when it stops (SIGINT/SIGTERM/parent death)."""
    p = argparse.ArgumentParser(prog="python -m bruce.log.recorder")
    p.add_argument("--robot", default=None)
    p.add_argument("--parent", type=int, default=0, help="stop when this process is no longer the parent")
    p.add_argument("--meta", action="append", default=[], metavar="K=V")
    _child_arguments(p)
    args = p.parse_args(argv)
    meta = dict(m.partition("=")[::2] for m in args.meta)
    try:
        rec = Recorder(args.robot, args.file, args.segments, compression=args.compression,
                       flush_interval=args.flush_interval, metadata=meta, encoding=args.encoding)

        def ready(ok: bool) -> None:
            print(json.dumps({"ready": ok, "pid": os.getpid(), "segments": sorted(rec._attached)}), flush=True)

        res = run_recorder(rec, args.duration, status=False, parent=args.parent, on_ready=ready, priority=args.priority)
    except UserError as e:
        sys.stderr.write(f"bruce shm record: error: {e}\n")
        return 2
    print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
