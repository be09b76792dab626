"""A device emulated on the far end of a real pseudo-terminal.

The driver opens :attr:`PtyDevice.port` (``/dev/pts/N``) with pyserial exactly as it opens a USB serial adapter;
the emulator reads and writes the master side in a background thread. Subclasses implement :meth:`on_bytes` (bytes
the host sent) and :meth:`on_idle` (called at least every :attr:`idle_s` seconds, e.g. to stream data or run a
watchdog).

``rt_priority`` runs the device thread SCHED_FIFO at that priority (a device answers when bytes arrive, not when the
scheduler gets round to it, as firmware does); when the OS refuses, the thread runs normally and
:attr:`PtyDevice.rt_error` says why. The thread blocks in ``poll`` between packets, so it never starves the
machine.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty


class PtyDevice:
    idle_s = 0.01

    def __init__(self, rt_priority: int | None = None) -> None:
        self.rt_priority = rt_priority
        self.rt_error: str | None = None
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.RLock()
        self.tx_dropped = 0
        # set both to [] to log CLOCK_MONOTONIC ns of each read from / write to the host (benchmarks)
        self.tx_log: list[int] | None = None
        self.rx_log: list[int] | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "PtyDevice":
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ I/O
    def send(self, data: bytes) -> None:
        """Write to the host side; bytes that do not fit in the pty buffer are dropped (counted), as a UART would."""
        # the log entry exists before the bytes leave (a client that has read the reply sees it counted, however
        # late this thread runs again); its time is set right after the write
        log = self.tx_log
        if log is not None:
            log.append(0)
            k = len(log) - 1
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        except OSError as e:
            if e.errno in (errno.EIO, errno.EBADF):
                if log is not None:  # nothing left: not logged
                    del log[k]
                return
            raise
        if log is not None:
            log[k] = time.monotonic_ns()
        if n < len(data):
            self.tx_dropped += len(data) - n

    def _set_rt(self) -> None:
        if self.rt_priority is None:
            return
        try:  # Linux applies sched_setscheduler(0) to the calling thread only
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.rt_priority))
        except (PermissionError, OSError) as e:
            self.rt_error = f"SCHED_FIFO {self.rt_priority} refused: {e}"

    def _run(self) -> None:
        self._set_rt()
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        try:
            while not self._stop.is_set():
                ev = poller.poll(self.idle_timeout_ms())
                if ev:
                    try:
                        data = os.read(self._master, 65536)
                    except BlockingIOError:
                        data = b""
                    except OSError as e:
                        if e.errno == errno.EIO:  # no slave open right now
                            time.sleep(self.idle_s)
                            data = b""
                        else:
                            raise
                    if data:
                        t_rx = time.monotonic_ns()
                        if self.rx_log is not None:
                            self.rx_log.append(t_rx)
                        with self._lock:
                            self.on_bytes(data, t_rx)
                with self._lock:
                    self.on_idle(time.monotonic_ns())
        except BaseException as e:  # noqa: BLE001 - surfaced to tests through .error
            if not self._stop.is_set():
                self.error = e

    def idle_timeout_ms(self) -> float:
        return self.idle_s * 1e3

    # ------------------------------------------------------------------ to implement
    def on_bytes(self, data: bytes, t_ns: int) -> None:
        raise NotImplementedError

    def on_idle(self, t_ns: int) -> None:
        pass
