"""Process identity for stale-writer detection: a pid plus its start time, so a reused pid is not taken as alive."""

from __future__ import annotations

import os


def start_time(pid: int) -> int:
    """Start time of ``pid`` in clock ticks since boot (``/proc/<pid>/stat`` field 22); 0 if unknown.

    Raises ProcessLookupError if the process does not exist.
    """
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read()
    except FileNotFoundError:
        raise ProcessLookupError(pid) from None
    except OSError:
        return 0
    # the command name (field 2) is in parentheses and may contain spaces: split after the last ')'
    rest = text[text.rfind(b")") + 2:].split()
    if rest and rest[0] in (b"Z", b"X"):  # zombie / dead: the writer has exited
        raise ProcessLookupError(pid)
    return int(rest[19]) if len(rest) > 19 else 0


def self_identity() -> tuple[int, int]:
    """``(pid, start_time)`` of this process."""
    pid = os.getpid()
    try:
        return pid, start_time(pid)
    except ProcessLookupError:  # no /proc (not Linux)
        return pid, 0


def is_alive(pid: int, start: int) -> bool:
    """Whether the process ``pid`` that started at ``start`` (0: unknown) still runs.

    A live process with the same pid but another start time is a reused pid: the original writer is dead.
    """
    if pid <= 0:
        return False
    if os.path.isdir("/proc/self"):
        try:
            st = start_time(pid)
        except ProcessLookupError:
            return False
        return start == 0 or st == 0 or st == start
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
