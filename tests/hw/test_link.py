"""bruce.hw.link: a serial link whose every read returns by its deadline, on a real pseudo-terminal."""

from __future__ import annotations

import os
import time

import pytest

from bruce.errors import UserError
from bruce.hw.link import LinkError, SerialLink


@pytest.fixture
def pty():
    master, slave = os.openpty()
    name = os.ttyname(slave)
    yield master, name
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def _soon(ms: float = 200.0) -> int:
    """A deadline used as a hang guard only."""
    return time.monotonic_ns() + int(ms * 1e6)


def test_bytes_both_ways_and_the_counters(pty):
    master, name = pty
    with SerialLink(name, 115200) as link:
        link.write(b"\xff\xff\x01\x02")
        assert os.read(master, 100) == b"\xff\xff\x01\x02"
        os.write(master, b"reply")
        got = b""
        while len(got) < 5:
            chunk = link.read_until(_soon(2000))
            assert chunk, "the reply never arrived"
            got += chunk
        assert got == b"reply"
        assert (link.bytes_out, link.bytes_in) == (4, 5)
        assert (link.port, link.baud) == (name, 115200)


def test_a_silent_device_gives_empty_bytes_at_the_deadline(pty):
    _, name = pty
    with SerialLink(name, 115200) as link:
        assert link.read_until(time.monotonic_ns() + 20_000_000) == b""
        assert link.read_until(time.monotonic_ns() - 1) == b""          # a passed deadline: no wait at all
        assert link.bytes_in == 0


def test_flush_input_discards_stale_replies_without_blocking(pty):
    master, name = pty
    with SerialLink(name, 115200) as link:
        os.write(master, b"stale" * 10)
        deadline = _soon(2000)
        n = 0
        while n < 50 and time.monotonic_ns() < deadline:   # the pty may hand the bytes over in parts
            n += link.flush_input()
        assert n == 50
        assert link.flush_input() == 0
        assert link.read_until(time.monotonic_ns() + 5_000_000) == b""


def test_opening_a_missing_port_is_a_one_line_user_error(tmp_path):
    with pytest.raises(UserError) as e:
        SerialLink(str(tmp_path / "ttyNONE"), 115200)
    assert str(e.value).startswith(f"cannot open serial port {tmp_path / 'ttyNONE'}:") and "\n" not in str(e.value)


def test_exclusive_open_refuses_a_second_user(pty):
    _, name = pty
    with SerialLink(name, 115200):
        with pytest.raises(UserError, match="cannot open serial port"):
            SerialLink(name, 115200)


def test_a_hung_up_device_is_a_link_error(pty):
    master, name = pty
    link = SerialLink(name, 115200)
    os.close(master)
    try:
        with pytest.raises(LinkError):
            for _ in range(3):                             # hang guard: a few short polls at most
                link.read_until(_soon(20))
    finally:
        link.close()


def test_closing_twice_never_raises(pty):
    _, name = pty
    link = SerialLink(name, 115200)
    link.close()
    link.close()
