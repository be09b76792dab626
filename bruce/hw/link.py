"""A serial byte link with hard deadlines: every read returns by its deadline, whatever the device does.

The port is opened with pyserial (which configures baud and raw mode, also on a pseudo-terminal) in non-blocking
mode; reads wait on the file descriptor with ``poll`` until a monotonic deadline, so a silent, truncated or
babbling device can never hang the caller. Writes are bounded by ``write_timeout``.
"""

from __future__ import annotations

import os
import select
import time

import serial

from bruce.errors import UserError


class LinkError(IOError):
    """The port failed (unplugged, closed, hung up)."""


class SerialLink:
    """A raw serial port (or pseudo-terminal) with deadline-bounded I/O.

    ``read_until(deadline_ns)`` returns the bytes available as soon as there are any, or ``b""`` at the deadline.
    ``flush_input()`` discards what the OS has buffered (stale replies) without blocking.
    """

    def __init__(self, port: str, baud: int, write_timeout_s: float = 0.05, exclusive: bool = True) -> None:
        try:
            self._ser = serial.Serial(port=port, baudrate=baud, timeout=0, write_timeout=write_timeout_s,
                                      exclusive=exclusive)
        except (serial.SerialException, OSError, ValueError) as e:
            raise UserError(f"cannot open serial port {port}: {e}") from None
        self.port = port
        self.baud = baud
        self._write_timeout_s = write_timeout_s
        self._fd = self._ser.fileno()
        self._poll = select.poll()
        self._poll.register(self._fd, select.POLLIN | select.POLLERR | select.POLLHUP)
        self.bytes_out = 0
        self.bytes_in = 0

    def write(self, data: bytes) -> None:
        """Write all of ``data`` within ``write_timeout_s`` (non-blocking fd, polled for space)."""
        view = memoryview(data)
        deadline = 0
        while view:
            try:
                n = os.write(self._fd, view)
            except BlockingIOError:
                n = 0
            except OSError as e:
                raise LinkError(f"{self.port}: write failed: {e}") from None
            view = view[n:]
            if view:
                now = time.monotonic_ns()
                if not deadline:
                    deadline = now + int(self._write_timeout_s * 1e9)
                elif now >= deadline:
                    raise LinkError(f"{self.port}: write timed out ({len(view)} of {len(data)} bytes left)")
                select.select([], [self._fd], [], max(0.0, (deadline - now) / 1e9))
        self.bytes_out += len(data)

    def read_until(self, deadline_ns: int) -> bytes:
        """Bytes available now, or the first to arrive before ``deadline_ns``; ``b""`` when none arrived.
        LinkError when the device hung up: poll reports the hang-up and a read then finds nothing (a pty whose other
        end closed reads end-of-file with POLLIN set too; an empty read alone is not the test, a raw tty with
        VMIN = 0 reads empty whenever no byte is there)."""
        hung_up = False
        while True:
            try:
                data = os.read(self._fd, 4096)
            except BlockingIOError:
                data = b""
            except OSError as e:
                raise LinkError(f"{self.port}: read failed: {e}") from None
            if data:
                self.bytes_in += len(data)
                return data
            if hung_up:
                raise LinkError(f"{self.port}: device hung up")
            left_ms = (deadline_ns - time.monotonic_ns()) / 1e6
            if left_ms <= 0:
                return b""
            ev = self._poll.poll(max(left_ms, 0.05))
            if not ev:
                return b""
            if ev[0][1] & (select.POLLERR | select.POLLHUP | select.POLLNVAL):
                if not ev[0][1] & select.POLLIN:
                    raise LinkError(f"{self.port}: device hung up")
                hung_up = True       # read what is left; nothing left is the hang-up

    def flush_input(self) -> int:
        """Discard buffered input; returns the number of bytes discarded."""
        n = 0
        while True:
            try:
                data = os.read(self._fd, 4096)
            except (BlockingIOError, OSError):
                return n
            if not data:
                return n
            n += len(data)

    def close(self) -> None:
        try:
            self._ser.close()
        except Exception:  # noqa: BLE001 - closing must not raise
            pass

    def __enter__(self) -> "SerialLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
