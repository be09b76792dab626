"""The overload and fall rules (pure, deterministic: a test feeds them numbers) and the faults they name.

Overrun (``config/runtime.toml [overrun]``): a tick of a loop with nominal period P is *late* when its period (start
to start) exceeds ``late_factor`` x P or its work time (start of the step to the end of the publication) exceeds P.
The fault ``overrun`` is raised when ``late_ticks`` of the last ``window`` ticks were late (10 of 50 at 500 Hz: a
loop that is late 20 % of the time over 100 ms is overloaded; an isolated late tick, e.g. a page fault, is not).

A *stall* (one period of n nominal periods: the loop was off its CPU and skipped the deadlines it missed) counts as
min(n, ``stall_ticks``) late ticks, and as a whole window when n reaches ``window``:
- one stall shorter than a window (under 100 ms) is not an overrun on its own. While the loop is away its receivers
  judge its outputs stale and damp (the driver's command deadline is 10 ms), and they take them again once fresh.
  A robot the stall dropped is a fall (:class:`FallRule`). Latching damping on such a stall is what ended the
  20-minute soak at 817 s: one 24 ms stall of the low level (host steal time), 10 of 50 late, a walking robot damped
  to the floor;
- two stalls in a window, or one stall plus a few late ticks, are (``stall_ticks`` = 5 of ``late_ticks`` = 10);
- a loop away for a whole window has been uncontrolled for longer than the robot can recover from: overrun.

The rule latches: once raised it stays raised until the loop restarts.

Fall (``[fall]``): the estimated torso tilts more than ``tilt_deg`` from upright, or the estimated CoM drops below
``com_height_fraction`` of its nominal height, for ``confirm_ticks`` consecutive ticks of a converged estimate.

What the stack does (:func:`safe_action`): an overrun of the driver or the low level, or a fall, damps the joints
(the torque path cannot be trusted, or balancing a robot on the floor would only drive it into the ground); an
overrun of any other loop stops walking and balances in place (the low level keeps running on the last plan).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class FaultKind(IntEnum):
    """``supervisor.fault_code`` per process slot."""

    NONE = 0
    EXITED = 1      # ended with a non-zero exit code or a signal
    STOPPED = 2     # SIGSTOP
    OVERRUN = 3     # sustained overrun (OverrunRule)
    FELL = 4        # the robot fell (FallRule)
    RECORDER = 5    # the stack's recorder stopped by itself (disk full, write error, died): reported, not acted on
    SEGMENT = 6     # a segment of the stack was replaced, truncated, or its owner/mode changed (Segment.verify)
    DEVICE = 7      # a device driver's own latched fault (an arm servo's hardware error: its torque is off): reported


class Action(IntEnum):
    """What the stack must do after the faults it has seen (ordered: a larger one includes the smaller)."""

    RUN = 0
    STOP_WALKING = 1   # user.walk forced to 0: stand and balance
    DAMP = 2           # command_joints replaced by damping


TORQUE_PATH = ("driver", "low_level")
"""Loops whose overrun makes the commands themselves untrustworthy (damping)."""


def safe_action(faults: list[tuple[str, FaultKind]]) -> Action:
    """The action the faults ``(process, kind)`` call for (only overruns and falls act here; a dead or stopped
    process is handled by the receivers' freshness rule: its outputs go stale)."""
    act = Action.RUN
    for proc, kind in faults:
        # a segment that is no longer the stack's own (replaced, chmod-ed, truncated): nothing read through the
        # blackboard can be trusted any more, whoever noticed it
        if kind in (FaultKind.FELL, FaultKind.SEGMENT) or (kind == FaultKind.OVERRUN and proc in TORQUE_PATH):
            return Action.DAMP
        if kind == FaultKind.OVERRUN:
            act = Action.STOP_WALKING
    return act


@dataclass
class OverrunRule:
    """N (``late_ticks``) of the last M (``window``) ticks late -> overrun; a stall counts at most ``stall_ticks``
    late ticks unless it lasts a whole window. Feed it every tick with :meth:`tick`."""

    period_ns: int
    late_factor: float
    window: int
    late_ticks: int
    stall_ticks: int

    def __post_init__(self) -> None:
        self._late: deque[bool] = deque(maxlen=self.window)
        self.n_late = 0                # late ticks in the current window
        self.fired = False

    def is_late(self, period_ns: int | None, work_ns: int) -> bool:
        """Whether one tick is late (``period_ns`` None for the first tick: no period yet)."""
        return work_ns > self.period_ns or (period_ns is not None and period_ns > self.late_factor * self.period_ns)

    def missed(self, period_ns: int | None, work_ns: int) -> int:
        """How many late ticks one tick stands for: 0 on time, 1 late; a period of n nominal periods (a stall that
        skipped n - 1 deadlines) min(n, ``stall_ticks``), or the whole window once n reaches it."""
        if not self.is_late(period_ns, work_ns):
            return 0
        n = max(1, int(period_ns // self.period_ns)) if period_ns is not None else 1
        return self.window if n >= self.window else min(n, self.stall_ticks)

    def tick(self, period_ns: int | None, work_ns: int) -> bool:
        """Account one tick; True on the tick that raises the fault (once)."""
        for _ in range(min(self.missed(period_ns, work_ns), self.window)):
            self._push(True)
        if not self.is_late(period_ns, work_ns):
            self._push(False)
        if not self.fired and self.n_late >= self.late_ticks:
            self.fired = True
            return True
        return False

    def _push(self, late: bool) -> None:
        if len(self._late) == self.window and self._late[0]:
            self.n_late -= 1
        self._late.append(late)
        self.n_late += late


@dataclass
class FallRule:
    """Tilt or CoM height out of bounds for ``confirm_ticks`` consecutive ticks -> fell (latched)."""

    tilt_deg: float
    com_height_fraction: float
    com_height: float              # nominal CoM height above the ground [m]
    confirm_ticks: int

    def __post_init__(self) -> None:
        self._cos_max = float(np.cos(np.deg2rad(self.tilt_deg)))
        self.count = 0
        self.fired = False
        self.cause = ""

    def tick(self, R_wb: np.ndarray, com_z: float, valid: bool) -> bool:
        """``R_wb``: estimated base orientation (world), ``com_z``: estimated CoM height [m] above the stance
        ground (world z; flat ground at 0), ``valid``: the estimate has converged. True on the tick it fires."""
        if self.fired or not valid:
            return False
        up = float(R_wb[2, 2])         # cos of the angle between the torso's z axis and world z
        if not (np.isfinite(up) and np.isfinite(com_z)):
            self.count = 0
            return False
        low = com_z < self.com_height_fraction * self.com_height
        if up < self._cos_max or low:
            self.count += 1
        else:
            self.count = 0
        if self.count >= self.confirm_ticks:
            self.fired = True
            tilt = float(np.rad2deg(np.arccos(np.clip(up, -1.0, 1.0))))
            self.cause = (f"torso tilt {tilt:.0f} deg > {self.tilt_deg:.0f}" if up < self._cos_max else
                          f"CoM height {com_z:.3f} m < {self.com_height_fraction:.0%} of {self.com_height:.3f} m")
            return True
        return False
