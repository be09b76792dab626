"""A line on the terminal while numba compiles: the first run after an install (or an upgrade) compiles every kernel
of the stack (about 30 s of CPU on the robot's PC) and would otherwise look hung.

numba announces each compilation with a ``numba:compile`` event (a kernel loaded from its on-disk cache has none),
so nothing is printed on later runs. On a terminal the count of kernels compiled is rewritten in place; elsewhere
(a log file, CI) only the first line is written.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from numba.core import event as numba_event


class CompileNotice(numba_event.Listener):
    """Listener of numba's ``numba:compile`` events writing ``prog: compiling numba kernels ...`` once."""

    def __init__(self, prog: str, stream: TextIO) -> None:
        self.prog, self.stream = prog, stream
        self.started = 0
        self.done = 0
        self._t0 = 0.0
        self._tty = stream.isatty()

    def on_start(self, event: numba_event.Event) -> None:
        if self.started == 0:
            self._t0 = time.monotonic()
            self.stream.write(f"{self.prog}: compiling numba kernels (the first run after an install: about 30 s of "
                              "CPU, cached for later runs)\n")
            self.stream.flush()
        self.started += 1

    def on_end(self, event: numba_event.Event) -> None:
        self.done += 1
        if self._tty:
            self.stream.write(f"\r  {self.done} kernels compiled, {time.monotonic() - self._t0:.0f} s\x1b[K")
            self.stream.flush()

    def finish(self) -> None:
        """End the rewritten counter line (call once the command has done its work)."""
        if self._tty and self.done:
            self.stream.write("\n")
            self.stream.flush()


def install_compile_notice(prog: str, stream: TextIO | None = None) -> CompileNotice:
    """Register the notice for the rest of the process (commands that run the stack call it first)."""
    notice = CompileNotice(prog, stream or sys.stderr)
    numba_event.register("numba:compile", notice)
    return notice
