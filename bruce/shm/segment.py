"""A blackboard segment: one fixed-dtype record in POSIX shared memory, one writer, many readers.

Frames/units are those of the record's schema (:mod:`bruce.shm.schemas`). Time stamps are integer nanoseconds:
``t_ns`` is what the writer stamped (``time.monotonic_ns()`` by default, simulated time in a lockstep run), while the
header also keeps the monotonic time of every write for ages and rates.

Guarantees (see docs/blackboard.md for what was verified where):

* ``read()`` returns a copy taken between two equal even sequence numbers (seqlock): never torn, never a live view.
* ``write()`` is wait-free for the writer; readers never block the writer.
* ``wait_newer(k)`` blocks in the kernel (futex on a word of the header) until a record with sequence > k is
  published; every blocked reader is woken by every write (FUTEX_WAKE of all waiters).
* One writer per segment: the writer holds an exclusive ``flock`` on the segment for its lifetime and stores its
  pid and process start time in the header, so a dead writer (even with its pid reused) is reported as stale and a
  new writer can reclaim the segment in place (readers that stay attached carry on seeing its records).
* Segments are created with mode 0600 and never touched by CPython's resource tracker (posix_ipc + mmap).
* Ownership: a segment file owned by another user, or whose mode lets another user in, is refused with one line
  naming the file and its owner (:class:`ForeignSegment`), at create and attach; a change of owner or mode of a
  live segment is noticed by its writer and readers (a write/read raises within ``CHECK_EVERY`` accesses once
  ``CHECK_NS`` passed; :meth:`Segment.verify` at once).
* Readers never hang: a sequence left odd for ``STALL_NS`` raises :class:`StaleWriter` (dead or stopped writer); a
  sequence that goes backwards raises :class:`SegmentCorrupt` (``read``) or fails ``wait_newer`` at once.
* A file shrunk under its mapping never kills the process with SIGBUS: the compiled helper guards every access
  (the fallback checks the size first) and the call raises :class:`SegmentCorrupt`; :meth:`Segment.verify` also
  reports a segment whose name now refers to another file (replaced).
"""

from __future__ import annotations

import fcntl
import mmap
import os
import time
import weakref
from dataclasses import dataclass
from typing import Any, Mapping, cast

import numpy as np
import posix_ipc

from bruce.shm import layout as L
from bruce.shm.backend import seqlock_class
from bruce.shm.errors import (ForeignSegment, SchemaMismatch, SegmentCorrupt, SegmentNotFound, ShmError, StaleWriter,
                              WriterExists)
from bruce.shm.names import resolve_namespace, shm_name, shm_path
from bruce.shm.proc import is_alive, self_identity

GIVE_UP_NS = 20_000  # a read spins this long on an odd sequence, then sleeps between retries (a writer of lower
#                      SCHED_FIFO priority preempted on the reader's CPU must get the CPU back: issue 18)
STALL_NS = 100_000_000   # ... and gives up (StaleWriter) once the sequence stayed odd this long, writer alive or not:
                         # a write takes microseconds, so 100 ms odd is a writer stopped mid-write (SIGSTOP, a
                         # debugger), and a control loop must not freeze behind it
CHECK_NS = 100_000_000   # owner, mode and size of the file are re-checked (fstat) at most this often per segment,
CHECK_EVERY = 16         # looking at the clock every this many reads/writes (the C helper guards SIGBUS meanwhile)

# The writer mappings of this process, for fork hygiene only: a forked child must not inherit the writer's lock or
# role (it would otherwise keep the segment locked after the writer died, or unlink it at its own exit).
_WRITERS: "weakref.WeakSet[_Mapping]" = weakref.WeakSet()


def _after_fork_in_child() -> None:
    for m in list(_WRITERS):
        m.forked()


os.register_at_fork(after_in_child=_after_fork_in_child)


@dataclass(frozen=True)
class SegmentStatus:
    """A snapshot of a segment's header, as ``bruce shm ls`` shows it."""

    namespace: str
    name: str
    schema: str
    schema_version: int
    schema_hash: str
    payload_bytes: int
    total_bytes: int
    writer_pid: int
    writer_state: str  # "live", "stale" (writer died), "closed" (writer closed cleanly), "none" (never written)
    seq: int
    write_count: int
    t_stamp_ns: int
    t_mono_ns: int
    heartbeat_ns: int
    waiters: int
    orphaned: bool

    def age_ms(self, now_ns: int | None = None) -> float | None:
        """Milliseconds since the last write (monotonic), None if never written."""
        if self.write_count == 0:
            return None
        return ((time.monotonic_ns() if now_ns is None else now_ns) - self.t_mono_ns) / 1e6

    def heartbeat_age_ms(self, now_ns: int | None = None) -> float | None:
        """Milliseconds since the writer's last heartbeat or write (monotonic), None if neither happened."""
        if self.heartbeat_ns == 0:
            return None
        return ((time.monotonic_ns() if now_ns is None else now_ns) - self.heartbeat_ns) / 1e6


def _owner_name(uid: int) -> str:
    try:
        import pwd

        return pwd.getpwuid(uid).pw_name
    except (KeyError, ImportError):
        return "?"


def _check_owner(st: os.stat_result, path: str) -> None:
    """ForeignSegment unless the file is this user's and closed to every other user (no group/other bits)."""
    me = os.geteuid()
    if st.st_uid != me:
        raise ForeignSegment(f"{path} is owned by uid {st.st_uid} ({_owner_name(st.st_uid)}), not by this user "
                             f"(uid {me}): refusing to use it (its owner or root must remove it)")
    if st.st_mode & 0o077:
        raise ForeignSegment(f"{path} has mode {stat_mode(st)}, which lets other users read or write it: refusing "
                             f"to use it (`bruce shm reset` or `rm {path}` removes it)")


def stat_mode(st: os.stat_result) -> str:
    return f"{st.st_mode & 0o7777:04o}"


def _denied(path: str, pname: str, e: Exception) -> ShmError:
    """The error for a permission denied on open: name the owner when the file can be stat'ed."""
    try:
        st = os.stat(path)
    except OSError:
        return ShmError(f"{pname}: permission denied ({e})")
    return ForeignSegment(f"{path} is owned by uid {st.st_uid} ({_owner_name(st.st_uid)}), mode {stat_mode(st)}: "
                          "permission denied (it is not this user's segment)")


def _ring_args(mv: memoryview, payload_off: int, payload_size: int) -> tuple[int, ...]:
    """The history-ring arguments of the seqlock (ring offset, slots, slot size) from a header; () if none."""
    n, size = L.read_u32(mv, L.OFF_RING_N), L.read_u32(mv, L.OFF_SLOT_SIZE)
    return (L.ring_offset(payload_off, payload_size), n, size) if n else ()


def _split_schema(dtype: Any) -> tuple[np.dtype, str, int]:
    """``(dtype, schema name, schema version)`` from a numpy dtype or a schema object (``.dtype .name .version``)."""
    if isinstance(dtype, np.dtype):
        return dtype, "", 0
    inner = getattr(dtype, "dtype", None)
    if isinstance(inner, np.dtype) and hasattr(dtype, "name"):
        return inner, str(dtype.name), int(getattr(dtype, "version", 0))
    return np.dtype(dtype), "", 0


class _Mapping:
    """The OS resources of an open segment; closed explicitly or by a finalizer (never by a resource tracker)."""

    def __init__(self, path: str, posix_name: str, fd: int | None, mm: mmap.mmap, seqlock: Any, writer: bool,
                 ino: int, sfd: int | None = None):
        self.path = path
        self.posix_name = posix_name
        self.fd = fd  # kept open (with its flock) by the writer only
        self.sfd = sfd  # an open file description without the lock, for fstat (size, owner, mode) by everyone
        self.mm = mm
        self.mv = memoryview(mm)
        self.seqlock = seqlock
        self.writer = writer
        self.ino = ino  # inode of the shm file, to tell whether the name still refers to this segment
        self.closed = False

    def forked(self) -> None:
        """In a child forked from the writer: drop the inherited lock and writer role (the parent stays the writer;
        the child may still read, and never clears the pid or unlinks on exit)."""
        if self.writer and self.fd is not None:
            os.close(self.fd)
            self.fd = None
        self.writer = False

    def size_ok(self) -> bool:
        """Whether the file still covers the whole mapping (False: shrunk; touching the end would SIGBUS)."""
        if self.sfd is None:
            return True
        try:
            return os.fstat(self.sfd).st_size >= len(self.mm)
        except OSError:
            return False

    def close(self, unlink: bool) -> None:
        if self.closed:
            return
        self.closed = True
        if self.writer and self.size_ok():
            L.write_fmt(self.mv, "<i", L.OFF_PID, 0)
            L.write_fmt(self.mv, "<Q", L.OFF_START, 0)
            L.write_fmt(self.mv, "<I", L.OFF_FLAGS, L.FLAG_CLOSED)
            self.seqlock.wake()
            if unlink:
                try:
                    if os.stat(self.path).st_ino == self.ino:  # never unlink a successor's segment
                        posix_ipc.unlink_shared_memory(self.posix_name)
                except (FileNotFoundError, posix_ipc.ExistentialError):
                    pass
        self.seqlock.release()
        self.mv.release()
        self.mm.close()
        if self.fd is not None:
            os.close(self.fd)  # releases the writer's flock
            self.fd = None
        if self.sfd is not None:
            os.close(self.sfd)
            self.sfd = None


class Segment:
    """One segment of the blackboard. Make it with :meth:`create` (writer) or :meth:`attach` (reader)."""

    def __init__(self, namespace: str, name: str, dtype: np.dtype, schema_name: str, schema_version: int,
                 res: _Mapping, payload_off: int, unlink_on_exit: bool) -> None:
        self.namespace = namespace
        self.name = name
        self.dtype = dtype
        self.schema_name = schema_name
        self.schema_version = schema_version
        self.payload_offset = payload_off
        self._res = res
        self._sl = res.seqlock
        self._mv = res.mv
        self._fin = weakref.finalize(self, res.close, unlink_on_exit)
        self._next_check = 0     # monotonic ns of the next fstat check (owner, mode, size)
        self._countdown = 0      # accesses left before the clock is looked at again (keeps read/write cheap)
        self._last_seq = 0       # highest sequence this object has read: a lower one means a rewound segment
        self._guarded = not type(res.seqlock).__module__.endswith("_pyseqlock")  # C helper: SIGBUS is caught
        self.history = L.read_u32(res.mv, L.OFF_RING_N)  # slots of past records kept for late readers (0: none)

    # ------------------------------------------------------------------ opening
    @classmethod
    def create(cls, name: str, dtype: Any = None, namespace: str | None = None, *,
               unlink_on_exit: bool = True, history: int | None = None) -> "Segment":
        """Open segment ``name`` for writing (creating it, owner-only 0600).

        ``dtype``: a structured numpy dtype, or a schema of :mod:`bruce.shm.schemas` (None: the schema registered
        under ``name``). ``namespace``: robot name (default ``load_robot().name``). Raises :class:`WriterExists` if
        a live process writes it. A stale segment (writer dead, or closed) of the same schema is reclaimed in place
        (its sequence continues, attached readers keep working); one of another schema is replaced.
        ``unlink_on_exit``: remove the segment when this object is garbage-collected or the interpreter exits
        without an explicit :meth:`close`. ``history``: slots of the ring of past records that late readers drain
        (:meth:`read_since`); None: the schema's ``history`` (0 for a plain dtype).
        """
        if dtype is None:
            from bruce.shm.schemas import get_schema

            dtype = get_schema(name)
        dt, sname, sver = _split_schema(dtype)
        ns = resolve_namespace(namespace)
        pname, path = shm_name(ns, name), shm_path(ns, name)
        text = L.dtype_text(dt)
        hist = int(getattr(dtype, "history", 0) if history is None else history)
        if not 0 <= hist <= 65536:
            raise ShmError(f"{name}: history must be 0..65536 slots, got {hist}")
        size = L.segment_size(dt, hist)
        want_hash = L.dtype_hash(dt)
        for attempt in range(10):
            fresh = True
            try:
                shm = posix_ipc.SharedMemory(pname, posix_ipc.O_CREX, mode=0o600, size=size)
            except posix_ipc.ExistentialError:
                fresh = False
                try:
                    shm = posix_ipc.SharedMemory(pname, 0)
                except posix_ipc.ExistentialError:
                    continue  # removed meanwhile: try to create again
                except posix_ipc.PermissionsError as e:  # another user's file
                    raise _denied(path, pname, e) from None
            except posix_ipc.PermissionsError as e:
                raise _denied(path, pname, e) from None
            fd = os.dup(shm.fd)
            shm.close_fd()
            try:  # before the lock: never write into a file another user owns or may have mapped (loose mode)
                _check_owner(os.fstat(fd), path)
            except ForeignSegment:
                os.close(fd)
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid, start = _peek_pid(fd)
                os.close(fd)
                if pid and not is_alive(pid, start):
                    raise WriterExists(f"{pname} is locked by another process although its writer pid {pid} is "
                                       "dead (a child forked by that writer may still hold it)") from None
                raise WriterExists(f"{pname} is already written by live pid {pid} (one writer per segment)") from None
            st = os.fstat(fd)
            if not fresh:
                if _linked_ino(path) != st.st_ino:  # replaced between our open and our lock: start again
                    os.close(fd)
                    continue
                if not _peek_magic(fd) and attempt < 5:  # maybe a creator between O_EXCL and its lock: wait
                    os.close(fd)
                    time.sleep(0.02)
                    continue
                ok = st.st_size == size and _peek_hash(fd) == want_hash
                if not ok:  # stale segment of another schema/size: replace it (old readers see orphaned=True)
                    try:
                        if os.stat(path).st_ino == st.st_ino:
                            posix_ipc.unlink_shared_memory(pname)
                    except (FileNotFoundError, posix_ipc.ExistentialError):
                        pass
                    os.close(fd)
                    continue
            os.fchmod(fd, 0o600)
            mm = _map_separately(fd, size)
            if fresh:
                L.write_static(memoryview(mm), dt, sname, sver, time.time_ns(), hist)
            else:  # reclaim in place: keep seq, refresh schema label (same dtype, maybe a new name/version)
                mv = memoryview(mm)
                mv[L.OFF_SCHEMA_VERSION:L.OFF_SCHEMA_VERSION + 4] = int(sver).to_bytes(4, "little")
                mv[L.OFF_SCHEMA_NAME:L.OFF_SCHEMA_NAME + L.SCHEMA_NAME_LEN] = \
                    sname.encode()[:L.SCHEMA_NAME_LEN].ljust(L.SCHEMA_NAME_LEN, b"\0")
                mv.release()
            off = L.payload_offset(len(text.encode()))
            if fresh and callable(getattr(dtype, "zeros", None)):  # a schema: seq 0 holds its default record
                mm[off:off + dt.itemsize] = np.asarray(dtype.zeros(), dtype=dt).tobytes()
            ring = (L.ring_offset(off, dt.itemsize), hist, L.slot_size(dt.itemsize)) if hist else ()
            sl = seqlock_class()(mm, off, dt.itemsize, *ring)
            res = _Mapping(path, pname, fd, mm, sl, writer=True, ino=st.st_ino, sfd=_separate_fd(fd))
            _WRITERS.add(res)
            pid, start = self_identity()
            L.write_fmt(res.mv, "<Q", L.OFF_START, start)
            L.write_fmt(res.mv, "<I", L.OFF_FLAGS, 0)
            L.write_fmt(res.mv, "<i", L.OFF_PID, pid)
            return cls(ns, name, dt, sname, sver, res, off, unlink_on_exit)
        raise ShmError(f"{pname}: could not create the segment (it keeps being replaced by another process)")

    @classmethod
    def attach(cls, name: str, dtype: Any = None, namespace: str | None = None, *,
               timeout: float = 0.0) -> "Segment":
        """Open segment ``name`` for reading.

        ``dtype``: the dtype or schema the caller expects; :class:`SchemaMismatch` (naming both schemas) if the
        segment holds another. None: take the dtype stored in the segment (tools such as ``bruce shm show``).
        ``timeout``: seconds to wait for the segment to appear (default: fail at once with
        :class:`SegmentNotFound`). Attaching to a stale segment succeeds: check :attr:`stale`.
        """
        ns = resolve_namespace(namespace)
        pname, path = shm_name(ns, name), shm_path(ns, name)
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            try:
                shm = posix_ipc.SharedMemory(pname, 0)
                break
            except posix_ipc.ExistentialError:
                if time.monotonic() >= deadline:
                    raise SegmentNotFound(f"no segment {pname} (namespace {ns!r}; `bruce shm ls --robot {ns}` "
                                          "lists it)") from None
                time.sleep(0.005)
            except posix_ipc.PermissionsError as e:
                raise _denied(path, pname, e) from None
        t_size = time.monotonic() + 0.2
        try:
            st = os.fstat(shm.fd)
            _check_owner(st, path)  # never read another user's records as the stack's
            size = st.st_size
            while size < L.HEADER_SIZE and time.monotonic() < t_size:
                time.sleep(0.002)         # a writer has just created it and not yet sized it (shm_open, ftruncate)
                size = os.fstat(shm.fd).st_size
            if size < L.HEADER_SIZE:
                raise SegmentCorrupt(f"{pname} is not a bruce segment ({size} bytes); `bruce shm reset` removes it")
            mm = mmap.mmap(shm.fd, size)
            sfd = os.dup(shm.fd)
        finally:
            shm.close_fd()
        mv = memoryview(mm)
        hdr = L.HeaderInfo(mv)
        t_init = time.monotonic() + 0.2
        while not hdr.magic_ok and time.monotonic() < t_init:  # a writer may be initialising it right now
            time.sleep(0.002)
            hdr = L.HeaderInfo(mv)
        try:
            if not hdr.magic_ok:
                raise SegmentCorrupt(f"{pname} is not an initialised bruce segment (bad magic or layout); "
                                     "`bruce shm reset` removes it")
            if hdr.payload_off < L.HEADER_SIZE or hdr.payload_off + hdr.payload_size > size:
                raise SegmentCorrupt(f"{pname} is truncated or its header is corrupt ({size} bytes, payload "
                                     f"{hdr.payload_size} B at {hdr.payload_off}); `bruce shm reset` removes it")
            try:
                stored = hdr.dtype()
                if stored.itemsize != hdr.payload_size:
                    raise ValueError(f"dtype of {stored.itemsize} B for a payload of {hdr.payload_size} B")
            except (ValueError, KeyError, TypeError, IndexError) as e:  # JSONDecodeError is a ValueError
                raise SegmentCorrupt(f"{pname} has a corrupt header (its record type cannot be read: "
                                     f"{str(e).splitlines()[0][:80]}); `bruce shm reset` removes it") from None
            if dtype is not None:
                dt, sname, sver = _split_schema(dtype)
                mismatch = L.dtype_hash(dt) != hdr.schema_hash or (sname and hdr.schema_name and (
                    sname != hdr.schema_name or sver != hdr.schema_version))
                if mismatch:
                    raise SchemaMismatch(f"{pname} holds schema {hdr.label()}, expected "
                                         f"{L.schema_label(sname, sver, dt)}")
            else:
                dt, sname, sver = stored, hdr.schema_name, hdr.schema_version
            try:
                sl = seqlock_class()(mm, hdr.payload_off, hdr.payload_size,
                                     *_ring_args(mv, hdr.payload_off, hdr.payload_size))
            except ValueError as e:
                raise SegmentCorrupt(f"{pname}: {e}") from None
        except BaseException:
            mv.release()
            mm.close()
            os.close(sfd)
            raise
        mv.release()
        res = _Mapping(path, pname, None, mm, sl, writer=False, ino=st.st_ino, sfd=sfd)
        return cls(ns, name, dt, sname, sver, res, hdr.payload_off, False)

    # ------------------------------------------------------------------ records
    def zeros(self) -> np.void:
        """A zero record of this segment's dtype (a fresh copy)."""
        return cast(np.void, np.zeros((), self.dtype)[()])  # a structured 0-d array's item (stubs: ndarray)

    def write(self, record: Any, t_ns: int | None = None) -> int:
        """Publish ``record`` (structured scalar/0-d or 1-element array of this dtype, or a mapping of fields).

        ``t_ns``: the record's time stamp (int ns): default ``time.monotonic_ns()``; a lockstep simulator passes
        its simulated time. Returns the new sequence number (even, +2 per write).
        """
        if not self._res.writer:
            raise ShmError(f"{self._res.posix_name}: this Segment is not the writer (attached for reading, or "
                           "inherited by a forked child)")
        mono = time.monotonic_ns()
        self._countdown -= 1
        if self._countdown <= 0:
            self._maybe_check()
        dt = getattr(record, "dtype", None)
        if dt is not self.dtype and dt != self.dtype:
            record = self._coerce(record)
        try:
            return self._sl.write(record, mono if t_ns is None else int(t_ns), mono)
        except OSError as e:  # the helper's Truncated: the file shrank under the mapping (SIGBUS caught)
            raise self._truncated(e) from None

    def _truncated(self, e: BaseException) -> SegmentCorrupt:
        return SegmentCorrupt(f"{self._res.path} was truncated under its mapping ({e}); its records are gone")

    def _maybe_check(self) -> None:
        """Every ``CHECK_EVERY`` accesses (every access without the SIGBUS guard): fstat if ``CHECK_NS`` passed."""
        self._countdown = CHECK_EVERY if self._guarded else 1
        now = time.monotonic_ns()
        if now >= self._next_check or not self._guarded:
            self._check_file(now)

    def _check_file(self, now_ns: int) -> None:
        """fstat the file: SegmentCorrupt if it shrank, ForeignSegment if its owner or mode changed."""
        self._next_check = now_ns + CHECK_NS
        sfd = self._res.sfd
        if sfd is None:
            return
        try:
            st = os.fstat(sfd)
        except OSError as e:
            raise SegmentCorrupt(f"{self._res.path}: cannot stat ({e})") from None
        if st.st_size < len(self._res.mm):
            raise SegmentCorrupt(f"{self._res.path} was truncated under its mapping ({st.st_size} of "
                                 f"{len(self._res.mm)} bytes left); its records are gone")
        _check_owner(st, self._res.path)

    def _header_ok(self) -> None:
        """Before a Python-level access of the header: the file must still cover it (else SegmentCorrupt)."""
        if not self._res.closed and not self._res.size_ok():
            raise SegmentCorrupt(f"{self._res.path} was truncated under its mapping; its records are gone")

    def verify(self) -> None:
        """Raise unless this segment is intact and still the blackboard's: ForeignSegment (owner/mode changed),
        SegmentCorrupt (truncated, or the name now refers to another file: replaced or removed)."""
        self._check_file(time.monotonic_ns())
        if self.is_orphaned():
            raise SegmentCorrupt(f"{self._res.path} was replaced or removed since it was opened (this mapping is "
                                 "no longer on the blackboard)")

    def _coerce(self, record: Any) -> np.ndarray:
        if isinstance(record, Mapping):
            out = np.zeros((), self.dtype)
            for k, v in record.items():
                if k not in self.dtype.names:
                    raise ShmError(f"{self.name}: unknown field {k!r}")
                out[k] = v
            return out
        dt = getattr(record, "dtype", None)
        if dt is not None:
            raise SchemaMismatch(f"{self.name}: record dtype {dt} is not the segment's dtype {self.dtype}")
        raise TypeError(f"{self.name}: cannot write a {type(record).__name__} (want a record of {self.dtype})")

    def read(self) -> tuple[np.void, int, int]:
        """``(record, seq, t_ns)``: a consistent copy, its sequence (0: nothing written yet) and its time stamp."""
        out = np.empty((), self.dtype)
        seq, t = self.read_into(out)
        return cast(np.void, out[()]), seq, t

    def read_into(self, out: np.ndarray) -> tuple[int, int]:
        """Copy the current record into ``out`` (a contiguous 0-d/1-element array of this dtype): ``(seq, t_ns)``."""
        self._countdown -= 1
        if self._countdown <= 0:
            self._maybe_check()
        try:
            r = self._sl.read_into(out, GIVE_UP_NS)
        except OSError as e:  # the helper's Truncated (SIGBUS caught)
            raise self._truncated(e) from None
        if r is not None and r[0] >= self._last_seq:
            self._last_seq = r[0]
            return r
        return self._read_slow(out, r)

    def _read_slow(self, out: np.ndarray, r: tuple[int, int] | None) -> tuple[int, int]:
        """The rare cases of a read: the sequence went backwards, or stayed odd. Bounded by ``STALL_NS`` of one
        odd value that does not move (a writer stopped mid-write); a writer that keeps writing (the value moves)
        only delays the read, as before."""
        t0 = 0
        stuck = -1
        while True:
            if r is not None:
                if r[0] < self._last_seq:
                    raise SegmentCorrupt(f"{self._res.path}: sequence went backwards ({self._last_seq} -> {r[0]}): "
                                         "the segment was rewritten by something other than its writer")
                self._last_seq = r[0]
                return r
            self._header_ok()
            if not self.writer_alive():
                raise StaleWriter(f"{self._res.posix_name}: writer pid {self.writer_pid} died during a write; "
                                  "no consistent record until a new writer reclaims the segment")
            now = time.monotonic_ns()
            cur = self.seq()
            if cur != stuck:  # the writer made progress since the last attempt: not stalled
                stuck, t0 = cur, now - GIVE_UP_NS
            if now - t0 >= STALL_NS:
                raise StaleWriter(f"{self._res.posix_name}: writer pid {self.writer_pid} is alive but has been in "
                                  f"the middle of a write for over {STALL_NS / 1e6:.0f} ms (stopped?): stale")
            # sleep, not spin: under SCHED_FIFO a writer of lower priority preempted mid-write on this CPU only
            # finishes its write when this reader leaves the CPU (priority inversion, issue 18)
            time.sleep(50e-6)
            try:
                r = self._sl.read_into(out, GIVE_UP_NS)
            except OSError as e:
                raise self._truncated(e) from None

    def read_since(self, seq: int, until: int | None = None) -> list[tuple[np.void, int, int]]:
        """The records published after ``seq`` (up to ``until``, default: the latest), oldest first, as
        ``(record, seq, t_ns)``, from the history ring: what a reader that woke late missed. Records already
        overwritten in the ring are absent (the caller sees the jump in ``seq``); empty without a ring."""
        if self.history == 0:
            return []
        top = self.seq() if until is None else int(until)
        top -= top & 1  # odd: a write in progress; the last complete record is the one before
        lo = max(int(seq) - (int(seq) & 1) + 2, top - 2 * (self.history - 1), 2)
        out = []
        for k in range(lo, top + 1, 2):
            buf = np.empty((), self.dtype)
            try:
                t = self._sl.read_slot(k, buf)
            except OSError as e:
                raise self._truncated(e) from None
            if t is not None:
                out.append((buf[()], k, t))
        return out

    def seq(self) -> int:
        """The current sequence number (no copy; odd while a write is in progress)."""
        if not self._guarded:
            self._header_ok()
        try:
            return self._sl.seq()
        except OSError as e:
            raise self._truncated(e) from None

    def wait_newer(self, seq: int, timeout: float) -> tuple[np.void, int, int]:
        """Block (futex, no polling) until a record newer than ``seq`` is published, then :meth:`read` it.

        Raises TimeoutError after ``timeout`` seconds. Returns at once if a newer record is already there.
        """
        if not self._guarded:
            self._check_file(time.monotonic_ns())
        try:
            ok = self._sl.wait(int(seq), int(timeout * 1e9))
        except OSError as e:
            raise self._truncated(e) from None
        if ok == "rewound":
            raise SegmentCorrupt(f"{self._res.path}: sequence {self.seq()} is below {seq}, which was asked for: "
                                 "the segment was rewound or rewritten (it will never reach that record)")
        if not ok:
            self._header_ok()
            state = "alive" if self.writer_alive() else "not alive"
            raise TimeoutError(f"{self._res.posix_name}: no record newer than seq {seq} within {timeout:g} s "
                               f"(writer pid {self.writer_pid} {state})")
        return self.read()

    def heartbeat(self, t_ns: int | None = None) -> None:
        """Writer: mark itself alive without publishing a record (monotonic ns, default now)."""
        if not self._guarded:
            self._header_ok()
        try:
            self._sl.heartbeat(time.monotonic_ns() if t_ns is None else int(t_ns))
        except OSError as e:
            raise self._truncated(e) from None

    # ------------------------------------------------------------------ writer / health
    @property
    def is_writer(self) -> bool:
        return self._res.writer

    @property
    def writer_pid(self) -> int:
        """Pid stored by the current (or last, if stale) writer; 0 if none."""
        self._header_ok()
        return L.read_i32(self._mv, L.OFF_PID)

    def writer_alive(self) -> bool:
        """Whether the writer recorded in the header runs (pid alive with the recorded start time)."""
        self._header_ok()
        return is_alive(L.read_i32(self._mv, L.OFF_PID), L.read_u64(self._mv, L.OFF_START))

    @property
    def stale(self) -> bool:
        """True if a writer was recorded and is dead (crashed or killed without closing)."""
        return self.writer_pid != 0 and not self.writer_alive()

    def is_orphaned(self) -> bool:
        """True if the name now refers to another segment (or none): this mapping is no longer on the blackboard."""
        try:
            return os.stat(self._res.path).st_ino != self._res.ino
        except FileNotFoundError:
            return True

    def last_write_ns(self) -> int:
        """Monotonic ns of the last write (0 if none)."""
        self._header_ok()
        return L.read_i64(self._mv, L.OFF_T_MONO)

    def heartbeat_ns(self) -> int:
        self._header_ok()
        return L.read_i64(self._mv, L.OFF_HEARTBEAT)

    def status(self) -> SegmentStatus:
        self._header_ok()
        mv = self._mv
        hdr = L.HeaderInfo(mv)
        pid, start = L.read_i32(mv, L.OFF_PID), L.read_u64(mv, L.OFF_START)
        count = L.read_u64(mv, L.OFF_WRITE_COUNT)
        if pid != 0:
            state = "live" if is_alive(pid, start) else "stale"
        else:
            state = "closed" if L.read_u32(mv, L.OFF_FLAGS) & L.FLAG_CLOSED else "none"
        return SegmentStatus(self.namespace, self.name, hdr.schema_name, hdr.schema_version, hdr.schema_hash.hex(),
                             hdr.payload_size, len(mv), pid, state, self.seq(), count,
                             L.read_i64(mv, L.OFF_T_STAMP), L.read_i64(mv, L.OFF_T_MONO),
                             L.read_i64(mv, L.OFF_HEARTBEAT), L.read_u32(mv, L.OFF_WAITERS), self.is_orphaned())

    # ------------------------------------------------------------------ closing
    def close(self, unlink: bool = False) -> None:
        """Unmap. A writer also clears its pid (state "closed"); ``unlink=True`` removes the segment's name."""
        self._fin.detach()
        self._res.close(unlink and self._res.writer)

    @property
    def closed(self) -> bool:
        return self._res.closed

    def __enter__(self) -> "Segment":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close(unlink=self._res.writer)

    def __repr__(self) -> str:
        role = "writer" if self._res.writer else "reader"
        return f"<Segment {self._res.posix_name} {role} {self.schema_name or self.dtype}>"


def _map_separately(fd: int, size: int) -> mmap.mmap:
    """Map the file of ``fd`` through a second open file description.

    CPython's mmap keeps a dup of the fd it maps; mapping the locked fd would tie the writer's flock to the mapping
    and keep it held in forked children (whose fork hook can only close the lock fd it knows).
    """
    try:
        fd2 = os.open(f"/proc/self/fd/{fd}", os.O_RDWR)
    except OSError:
        return mmap.mmap(fd, size)
    try:
        return mmap.mmap(fd2, size)
    finally:
        os.close(fd2)


def _separate_fd(fd: int) -> int | None:
    """A read-only open file description of the file of ``fd`` (without ``fd``'s flock, so a forked child that
    inherits it does not keep the writer's lock)."""
    try:
        return os.open(f"/proc/self/fd/{fd}", os.O_RDONLY)
    except OSError:
        return None


def _peek(fd: int, n: int) -> bytes:
    try:
        return os.pread(fd, n, 0)
    except OSError:
        return b""


def _peek_pid(fd: int) -> tuple[int, int]:
    """``(writer pid, writer start time)`` from a segment's header, (0, 0) if unreadable."""
    b = _peek(fd, L.OFF_START + 8)
    if len(b) < L.OFF_START + 8:
        return 0, 0
    return L.read_i32(memoryview(b), L.OFF_PID), L.read_u64(memoryview(b), L.OFF_START)


def _linked_ino(path: str) -> int:
    """Inode the name refers to now (0: none)."""
    try:
        return os.stat(path).st_ino
    except FileNotFoundError:
        return 0


def _peek_magic(fd: int) -> bool:
    return _peek(fd, 8) == L.MAGIC


def _peek_hash(fd: int) -> bytes:
    b = _peek(fd, L.OFF_SCHEMA_HASH + 16)
    if b[:8] != L.MAGIC:
        return b""
    return b[L.OFF_SCHEMA_HASH:L.OFF_SCHEMA_HASH + 16]
