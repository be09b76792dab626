"""Pure-Python fallback of :mod:`bruce.shm._seqlock` (used only if the C helper was not built).

Same protocol and interface as the C version (see its header comment). Correct on x86-64 only: x86's total store
order keeps the writer's stores and the reader's loads in program order, every 8-byte aligned numpy scalar access
is a single instruction, and the copies are opaque C calls the interpreter cannot reorder. On any other CPU
(aarch64 has a weak memory model) there are no barriers here, so :func:`bruce.shm.backend.seqlock_class` refuses to
use this module there unless ``BRUCE_SHM_ALLOW_UNSAFE=1`` is set. The blocking wait uses the Linux futex syscall
through ctypes (the waiter counter is not atomic here, so the writer always issues FUTEX_WAKE: ~1 us more per write).
"""

from __future__ import annotations

import ctypes
import os
import time

import numpy as np

from bruce.shm import layout as L

_SYS_FUTEX = {"x86_64": 202, "aarch64": 98}
_FUTEX_WAIT = 0
_FUTEX_WAKE = 1
_EINTR = 4


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc():
    lib = ctypes.CDLL(None, use_errno=True)
    lib.syscall.restype = ctypes.c_long
    return lib


class Truncated(OSError):
    """Same name as the C helper's exception (this fallback cannot catch SIGBUS: the Segment checks the file size
    before each access instead)."""


class Seqlock:
    """Seqlock(mapping, payload_offset, payload_size) over a writable mapping (mmap)."""

    def __init__(self, mem, payload_off: int, payload_size: int, ring_off: int = 0, ring_n: int = 0,
                 slot_size: int = 0) -> None:
        # The views are declared non-optional: release() drops them (to None) only when the mapping goes, and the
        # Segment makes no call after that.
        self._arr: np.ndarray = np.frombuffer(mem, dtype=np.uint8)
        if ring_n and (ring_off < payload_off + payload_size or ring_off % 64 or slot_size < 16 + payload_size
                       or slot_size % 64 or ring_off + ring_n * slot_size > self._arr.size):
            raise ValueError(f"bad history ring {ring_n} x {slot_size} B at {ring_off}")
        self._ring_n = int(ring_n)
        self._slots: np.ndarray | None = None
        if ring_n:
            self._slots = self._arr[ring_off:ring_off + ring_n * slot_size].reshape(ring_n, slot_size)
        if payload_off < L.HEADER_SIZE or payload_off + payload_size > self._arr.size:
            raise ValueError(f"bad payload offset/size {payload_off}/{payload_size}")
        self._seq: np.ndarray = self._arr[L.OFF_SEQ:L.OFF_SEQ + 8].view(np.uint64)
        self._futex: np.ndarray = self._arr[L.OFF_FUTEX:L.OFF_FUTEX + 4].view(np.uint32)
        self._t: np.ndarray = self._arr[L.OFF_T_STAMP:L.OFF_T_STAMP + 32].view(np.int64)  # t_stamp, t_mono, count, hb
        self._waiters: np.ndarray = self._arr[L.OFF_WAITERS:L.OFF_WAITERS + 4].view(np.uint32)
        self._payload: np.ndarray = self._arr[payload_off:payload_off + payload_size]
        self._size = payload_size
        self._lib = _libc()
        self._nr = _SYS_FUTEX.get(os.uname().machine, 202)
        self._addr = ctypes.c_void_p(self._futex.ctypes.data)
        self._inwait = 0
        self._closing = False

    def write(self, src, t_stamp: int, t_mono: int) -> int:
        data = np.frombuffer(src, dtype=np.uint8)
        if data.size != self._size:
            raise ValueError(f"record has {data.size} bytes, segment payload has {self._size}")
        s = int(self._seq[0])
        if s % 2 == 0:
            s += 1
        self._seq[0] = s
        self._payload[:] = data
        if self._slots is not None:  # a history ring (ring_n > 0)
            slot = self._slots[((s + 1) // 2 - 1) % self._ring_n]
            head = slot[:16].view(np.int64)
            head[0] = s
            slot[16:16 + self._size] = data
            head[1] = t_stamp
            head[0] = s + 1
        self._t[0] = t_stamp
        self._t[1] = t_mono
        self._t[2] += 1
        self._t[3] = t_mono
        self._seq[0] = s + 1
        self._futex[0] = (s + 1) & 0xFFFFFFFF
        self.wake()
        return s + 1

    def read_into(self, dst, give_up_ns: int):
        out = np.frombuffer(dst, dtype=np.uint8)
        if out.size != self._size:
            raise ValueError(f"buffer has {out.size} bytes, segment payload has {self._size}")
        t0 = time.monotonic_ns()
        tries = 0
        while True:
            s1 = int(self._seq[0])
            if s1 % 2 == 0:
                out[:] = self._payload
                ts = int(self._t[0])
                if int(self._seq[0]) == s1:
                    return s1, ts
            tries += 1
            if tries > 64:
                if time.monotonic_ns() - t0 > give_up_ns:
                    return None
                os.sched_yield()

    def read_slot(self, want: int, dst):
        if self._slots is None or want < 2 or want % 2:  # no history ring
            return None
        out = np.frombuffer(dst, dtype=np.uint8)
        if out.size != self._size:
            raise ValueError(f"buffer has {out.size} bytes, segment payload has {self._size}")
        slot = self._slots[(want // 2 - 1) % self._ring_n]
        head = slot[:16].view(np.int64)
        if int(head[0]) != want:
            return None
        out[:] = slot[16:16 + self._size]
        ts = int(head[1])
        return ts if int(head[0]) == want else None

    def seq(self) -> int:
        return int(self._seq[0])

    def heartbeat(self, t: int) -> None:
        self._t[3] = t

    def wake(self) -> None:
        self._lib.syscall(self._nr, self._addr, _FUTEX_WAKE, 0x7FFFFFFF, None, None, 0)

    def wait(self, k: int, timeout_ns: int) -> bool:
        deadline = time.monotonic_ns() + max(timeout_ns, 0)
        if self._closing:
            raise ValueError("segment closed")
        self._inwait += 1
        self._waiters[0] += 1
        try:
            while True:
                if self._closing:
                    raise ValueError("segment closed while waiting")
                f = int(self._futex[0])
                s = int(self._seq[0])
                if s > k and s % 2 == 0:
                    return True
                if s < k and s % 2 == 0:
                    return "rewound"  # type: ignore[return-value]
                rem = deadline - time.monotonic_ns()
                if rem <= 0:
                    return False
                ts = _Timespec(rem // 1_000_000_000, rem % 1_000_000_000)
                self._lib.syscall(self._nr, self._addr, _FUTEX_WAIT, ctypes.c_uint32(f), ctypes.byref(ts), None, 0)
        finally:
            self._waiters[0] -= 1  # release() keeps the mapping until _inwait is back to 0
            self._inwait -= 1

    def release(self) -> None:
        self._closing = True
        while self._inwait:  # let threads waiting in wait() leave before the mapping goes (the GIL is released
            self.wake()      # during their futex syscall, so they can run)
            time.sleep(0.0001)
        self._seq = self._futex = self._t = self._waiters = self._payload = self._arr = None  # type: ignore
        self._slots = None

