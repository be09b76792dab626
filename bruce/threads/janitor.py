"""The stack's janitor: ``python -I -m bruce.threads.janitor --parent PID --robot NS [--workdir DIR]``.

The supervisor starts it before it creates anything. It sleeps until its parent is gone, then removes what that
parent left behind: the namespace's segments whose writer is the dead parent (never a live writer's, never another
process's) and the run folder. The children already clean up after a supervisor that dies while they run; the
janitor covers the window before the first child exists, where a SIGKILL of the supervisor left its ``supervisor``
and ``user`` segments and its ``/tmp/bruce-run-*`` folder behind. On SIGTERM (the supervisor's normal stop) it exits
without touching anything.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import time

from bruce.shm.admin import remove, scan

POLL_S = 0.1  # how often the parent is checked: the janitor's whole cost


def clean_after(parent: int, namespace: str, workdir: str | None) -> list[str]:
    """Remove the segments of ``namespace`` written by the dead process ``parent`` and ``workdir``; returns the
    names removed."""
    gone = []
    for e in scan(namespace):
        st = e.status
        # the dead parent's segments, and those no live process writes (``user`` is created and closed by the
        # supervisor before any child exists): never a live writer's
        if st is not None and (int(getattr(st, "writer_pid", 0) or 0) == parent or e.state != "live"):
            try:
                remove(namespace, e.name)
                gone.append(e.name)
            except Exception:  # noqa: BLE001 - already removed by a child, or foreign: nothing of ours to do
                pass
    if workdir and os.path.isdir(workdir):
        shutil.rmtree(workdir, ignore_errors=True)
    return gone


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bruce.threads.janitor")
    p.add_argument("--parent", type=int, required=True)
    p.add_argument("--robot", required=True)
    p.add_argument("--workdir")
    a = p.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the supervisor's to handle; SIGTERM stops us
    while os.getppid() == a.parent:
        time.sleep(POLL_S)
    clean_after(a.parent, a.robot, a.workdir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
