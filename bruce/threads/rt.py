"""Real-time hygiene of one process of the stack: scheduling class and priority, CPU affinity, locked memory, and
the garbage collector kept out of the loop, as ``config/runtime.toml`` says.

:func:`apply_realtime` asks the kernel for everything at once and never fails: what the OS refuses (no root, no
CAP_SYS_NICE, ``RLIMIT_RTPRIO`` 0, ``RLIMIT_MEMLOCK`` too small, a CPU the machine lacks) is named in ONE line on
stderr, and the process runs with what it got (under the normal scheduler a loop still works; it only misses more
deadlines under load, which the overrun rule reports). The robot PC grants the rights through the systemd unit
(``scripts/bruce.service.in``: ``LimitRTPRIO``, ``LimitMEMLOCK``) or by running as root.

:func:`freeze_gc` is called once start-up is over (components built, warmed up, segments open): every object alive
then is moved out of the collector's generations (``gc.freeze``) and the collector is disabled, so no collection
(milliseconds on a large heap) can land inside a tick. The loops allocate no reference cycles per tick, so nothing
accumulates while it is off; :func:`thaw_gc` restores it on the way out.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
from dataclasses import dataclass, field

from bruce.config import RuntimeConfig

_MCL_CURRENT, _MCL_FUTURE = 1, 2


@dataclass
class Hygiene:
    """What one process asked for and what it got. ``policy``: "fifo" or "other" (what the loop runs under);
    ``refused``: one short phrase per thing the OS refused."""

    name: str
    policy: str = "other"
    priority: int = 0
    cpus: tuple[int, ...] = ()
    mlocked: bool = False
    refused: list[str] = field(default_factory=list)

    def line(self) -> str:
        """The one line reporting the refusals (empty when everything was granted)."""
        if not self.refused:
            return ""
        return f"bruce {self.name}: running without " + "; ".join(self.refused)

    def to_json(self) -> dict:
        return {"policy": self.policy, "priority": self.priority, "cpus": list(self.cpus), "mlocked": self.mlocked,
                "refused": list(self.refused)}


def apply_realtime(name: str, cfg: RuntimeConfig, report: bool = True) -> Hygiene:
    """Set this process's scheduling for role ``name`` (a key of ``[scheduling.priority]``/``[scheduling.cpus]``;
    a role without an entry keeps the normal scheduler / every CPU). Prints :meth:`Hygiene.line` once to stderr
    when something was refused and ``report``."""
    h = Hygiene(name)
    cpus = cfg.cpus.get(name)
    if cpus:
        have = os.sched_getaffinity(0)
        want = tuple(c for c in cpus if c in have) or tuple(sorted(have))
        missing = [c for c in cpus if c not in have]
        try:
            os.sched_setaffinity(0, want)
            h.cpus = want
            if missing:
                h.refused.append(f"CPU {','.join(map(str, missing))} (not on this machine; on {','.join(map(str, want))})")
        except OSError as e:
            h.refused.append(f"CPU affinity {','.join(map(str, cpus))} ({e.strerror})")
    if not h.cpus:
        h.cpus = tuple(sorted(os.sched_getaffinity(0)))
    prio = cfg.priority.get(name)
    if cfg.policy == "fifo" and prio:
        try:
            # reset on fork: a process this one starts (the supervisor starts the stack) begins under the normal
            # scheduler and asks for its own priority after its start-up
            os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(prio))
            h.policy, h.priority = "fifo", prio
        except OSError as e:
            h.refused.append(f"SCHED_FIFO priority {prio} ({e.strerror}: needs root, CAP_SYS_NICE or "
                             f"LimitRTPRIO>={prio})")
    if cfg.mlockall:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            h.mlocked = True
        else:
            h.refused.append(f"locked memory (mlockall: {os.strerror(ctypes.get_errno())}; needs "
                             "CAP_IPC_LOCK or LimitMEMLOCK=infinity)")
    if report and h.refused:
        print(h.line(), file=sys.stderr, flush=True)
    return h


def freeze_gc(cfg: RuntimeConfig) -> None:
    """End of start-up: everything alive now leaves the collector's generations and the collector stops."""
    if cfg.gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()


def normal_scheduling() -> None:
    """Back to the normal scheduler (the supervisor's process after the run: plots and printing)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass


def thaw_gc() -> None:
    """On the way out of the loop: the collector back to normal."""
    gc.unfreeze()
    gc.enable()
