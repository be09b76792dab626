"""Starting the bridge as a process of the stack (for ``bruce launch`` and the supervisor).

>>> argv = bridge_argv("bruce", allow_commands=False)          # ["python", "-m", "bruce.cli.main", "bridge", ...]
>>> p = subprocess.Popen(argv + ["--ready-fd", str(wfd)], pass_fds=(wfd,))   # "ready" on wfd once publishing
>>> p.terminate()                                                # SIGTERM: clean stop (user left at zero velocity)
"""

from __future__ import annotations

import sys
from typing import Sequence


def bridge_argv(robot: str, *, segments: Sequence[str] | None = None, rate_hz: float | None = None,
                allow_commands: bool = False, listen: Sequence[str] = (), connect: Sequence[str] = (),
                mode: str = "peer", deadline_s: float = 0.5, rt_priority: int = 0) -> list[str]:
    """The command line of ``bruce bridge zenoh`` for these options (defaults: loopback, full rate, no commands)."""
    argv = [sys.executable, "-m", "bruce.cli.main", "bridge", "zenoh", "--robot", robot, "--mode", mode,
            "--deadline", repr(float(deadline_s))]
    for e in listen:
        argv += ["--listen", e]
    for e in connect:
        argv += ["--connect", e]
    if segments is not None:
        argv += ["--segments", ",".join(segments)]
    if rate_hz is not None:
        argv += ["--rate", repr(float(rate_hz))]
    if allow_commands:
        argv.append("--allow-commands")
    if rt_priority:
        argv += ["--rt-priority", str(int(rt_priority))]
    return argv
