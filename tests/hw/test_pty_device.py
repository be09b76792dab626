"""bruce.hw.pty_device: a device emulated on the far end of a real pseudo-terminal, driven through the driver's own
SerialLink (echo device: bytes both ways, the idle hook, errors surfaced, stop closes the device)."""

from __future__ import annotations

import threading
import time

from bruce.hw.link import SerialLink
from bruce.hw.pty_device import PtyDevice


class Echo(PtyDevice):
    idle_s = 0.002

    def __init__(self) -> None:
        super().__init__()
        self.idles = 0
        self.seen = b""
        self.idle_event = threading.Event()

    def on_bytes(self, data: bytes, t_ns: int) -> None:
        self.seen += data
        if data == b"boom":
            raise ValueError("bad packet")
        self.send(data.upper())

    def on_idle(self, t_ns: int) -> None:
        self.idles += 1
        if self.idles >= 3:
            self.idle_event.set()


def _read(link: SerialLink, n: int) -> bytes:
    got = b""
    deadline = time.monotonic_ns() + 5_000_000_000          # hang guard only
    while len(got) < n and time.monotonic_ns() < deadline:
        got += link.read_until(deadline)
    return got


def test_bytes_both_ways_through_the_serial_link_and_the_tx_log():
    with Echo() as dev:
        dev.tx_log, dev.rx_log = [], []
        assert dev.port.startswith("/dev/pts/")
        with SerialLink(dev.port, 1_000_000) as link:
            link.write(b"ping")
            assert _read(link, 4) == b"PING"
        assert dev.seen == b"ping" and dev.tx_dropped == 0
        assert len(dev.tx_log) == 1 and dev.tx_log[0] > 0 and len(dev.rx_log) >= 1
        assert dev.error is None


def test_the_idle_hook_runs_while_the_host_is_silent():
    with Echo() as dev:
        assert dev.idle_event.wait(5.0)                       # hang guard only: no rate is asserted


def test_an_exception_in_the_device_thread_is_kept_in_error():
    with Echo() as dev, SerialLink(dev.port, 1_000_000) as link:
        link.write(b"boom")
        deadline = time.monotonic() + 5.0
        while dev.error is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert isinstance(dev.error, ValueError) and str(dev.error) == "bad packet"


def test_stop_closes_the_device_and_a_late_send_is_quiet():
    dev = Echo().start()
    dev.stop()
    assert dev._thread is None and dev._master == -1
    dev.send(b"late")                                          # EBADF: nothing left to write to, no exception
    dev.stop()                                                 # twice: fine
