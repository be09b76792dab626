"""One joint command and its one interpretation, used by every driver (MuJoCo, hardware, hardware-in-the-loop).

Pure: no I/O, no clock, no shared memory. A driver hands each ``command_joints`` record it receives to
:meth:`CommandInterpreter.receive` together with the time the **blackboard layer** recorded at the write, and asks
:meth:`CommandInterpreter.decide` once per actuator cycle what the actuators do now (an :class:`Action`). All
joint quantities are DH joint space, 10 joints, right leg first (package docstring); times are integer ns.

The rule (one place, one test: ``tests/control/test_joint_command.py``; every driver:
``tests/hw/test_driver_contract.py``):

- **Clock.** A command's age is the receiver's clock minus the write time recorded by the blackboard layer
  (``Segment`` header: the stack's tick time in lockstep and inline, monotonic time in real time; the runner picks
  one clock for both), never a stamp the sender put inside the record (``t_ns``, ``deadline_ns`` of the record are
  ignored here: a stopped low level whose last record claims ``t_ns = 2**62`` still ages).
- **Validity.** A record is rejected (and counted per cause, :class:`Reject`) when any of ``tau_ff``, ``q_ref``,
  ``dq_ref``, ``kp``, ``kd`` is not finite, a gain is negative, the mode is not a :class:`CommandMode`, or it was
  written in the receiver's future. A rejected record is never applied: the driver keeps the last valid command,
  which keeps ageing from its own write time, so at most ``deadline`` later the driver damps (the documented
  choice: one corrupt tick of a 500 Hz controller does not drop the robot into damping, a corrupt stream does
  within the deadline).
- **Freshness.** Past ``deadline_ns`` (``age > deadline``) the command is stale: damping.
- **Damping** (stale, no valid command yet, ``MODE_DAMPING``, or ``force_damping`` from the supervisor verdict /
  latched e-stop): ``tau = -damping_kd dq``.
- **Modes.** ``TORQUE``: ``tau = tau_ff``; ``PD_TORQUE``: ``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)``.
- **Limits.** Every torque is clamped to ``+-tau_max`` [N m] per joint (``robot.toml`` ``actuators.torque_max``),
  and an accepted command's ``q_ref`` is clipped into the joints' box ``[q_min, q_max]`` (``robot.toml`` ``joints``
  ``lower``/``upper``, the same for both legs; counted in ``q_ref_clipped``): a PD reference past a mechanical stop
  would drive the joint into it. The stack's controllers keep their references inside (measured on the walk, push,
  backward, demo, hop1 and run scenarios: never clipped), so the clip is the receiver's guard, not a control law.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from bruce.enums import CommandMode  # the one numbering of command modes

N_JOINTS = 10
MODE_DAMPING = int(CommandMode.DAMPING)
"""Joint damping only (``tau = -damping_kd dq``, the driver's own gain)."""
MODE_TORQUE = int(CommandMode.TORQUE)
"""Feed-forward torque only."""
MODE_PD = int(CommandMode.PD_TORQUE)
"""``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` evaluated at the actuator rate (BEAR "force" mode)."""
_MODES = frozenset(int(m) for m in CommandMode)
_ARRAYS = ("tau_ff", "q_ref", "dq_ref", "kp", "kd")


def _z() -> np.ndarray:
    return np.zeros(N_JOINTS)


@dataclass
class JointCommand:
    """The one joint-command type: what a controller asks of the actuators (joint space, 10 joints).

    ``tau_ff`` [N m], ``q_ref`` [rad], ``dq_ref`` [rad/s], ``kp`` [N m/rad], ``kd`` [N m s/rad] per joint; ``mode``
    a :class:`~bruce.shm.schemas.CommandMode`; ``t`` [s] the state time it was computed for (informational: the
    receiver never judges freshness from it).
    """

    mode: int = MODE_DAMPING
    tau_ff: np.ndarray = field(default_factory=_z)
    q_ref: np.ndarray = field(default_factory=_z)
    dq_ref: np.ndarray = field(default_factory=_z)
    kp: np.ndarray = field(default_factory=_z)
    kd: np.ndarray = field(default_factory=_z)
    t: float = 0.0

    @classmethod
    def from_record(cls, rec: Any) -> "JointCommand":
        """A new command from a ``command_joints`` record (copies)."""
        return cls().load(rec)

    def load(self, rec: Any) -> "JointCommand":
        """Overwrite this command in place from a ``command_joints`` record (or another :class:`JointCommand`)."""
        get = rec.__getitem__ if not isinstance(rec, JointCommand) else rec.__getattribute__
        self.mode = int(get("mode"))
        for k in _ARRAYS:
            getattr(self, k)[:] = get(k)
        return self

    def to_record(self, rec: np.void) -> np.void:
        """Write the command's fields into a ``command_joints`` record (the others are left as they are)."""
        rec["mode"] = self.mode
        for k in _ARRAYS:
            rec[k] = getattr(self, k)
        return rec

    def copy(self) -> "JointCommand":
        return JointCommand(self.mode, *(getattr(self, k).copy() for k in _ARRAYS), t=self.t)


class Reject(IntEnum):
    """Why a received record was not accepted (counted in :attr:`CommandCounters.rejected`)."""

    NONFINITE = 1   # NaN or inf in tau_ff, q_ref, dq_ref, kp or kd
    NEGATIVE_GAIN = 2
    BAD_MODE = 3
    FUTURE = 4      # written after the receiver's now: the clocks disagree or the header is forged


class Reason(IntEnum):
    """Why the actuators do what :class:`Action` says."""

    COMMANDED = 0     # a valid, fresh TORQUE / PD_TORQUE command is applied
    NO_COMMAND = 1    # no valid command received yet: damping
    DAMPING_MODE = 2  # the command itself asks for damping
    STALE = 3         # the last valid command is older than the deadline: damping
    FORCED = 4        # supervisor verdict / latched e-stop: damping


@dataclass(frozen=True)
class CommandRules:
    """The receiver's parameters: ``deadline_ns`` (config ``command_deadline_s``), ``damping_kd`` [N m s/rad]
    (config ``damping_kd``), ``tau_max`` [N m] per joint (``robot.toml`` ``actuators.torque_max``), ``q_min``,
    ``q_max`` [rad] (10,) the joint box (``robot.toml`` ``joints.lower/upper``, right leg then left)."""

    deadline_ns: int
    damping_kd: float
    tau_max: float
    q_min: np.ndarray
    q_max: np.ndarray

    @classmethod
    def from_settings(cls, command_deadline_s: float, damping_kd: float, tau_max: float, joint_lower: np.ndarray,
                      joint_upper: np.ndarray) -> "CommandRules":
        """``joint_lower``/``joint_upper``: one leg's five limits (both legs have the same)."""
        lo, hi = np.asarray(joint_lower, float), np.asarray(joint_upper, float)
        return cls(int(round(command_deadline_s * 1e9)), float(damping_kd), float(tau_max), np.r_[lo, lo],
                   np.r_[hi, hi])


@dataclass
class Action:
    """What the actuators do in one cycle (joint space). ``damping``: ``tau = -damping_kd dq``; otherwise ``mode``
    with the references (views of the interpreter's last valid command, valid until its next ``receive``).
    ``age_ns``: age of the applied command (-1 if none)."""

    damping: bool
    reason: Reason
    mode: int
    tau_ff: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    damping_kd: float
    tau_max: float
    age_ns: int = -1

    def torque(self, q: np.ndarray, dq: np.ndarray, out: np.ndarray | None = None,
               tmp: np.ndarray | None = None) -> np.ndarray:
        """Joint torque [N m] for measured ``q`` [rad], ``dq`` [rad/s], clamped to ``+-tau_max``: the law the
        actuators run (the MuJoCo driver evaluates it every physics step, the hardware driver every bus cycle).
        ``out``/``tmp``: preallocated (10,) buffers (the result is written into ``out``); new arrays when ``None``.

        The in-place ufuncs are the operations of ``tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` in the same order,
        and ``minimum(maximum(tau, -tau_max), tau_max)`` equals ``np.clip`` for ``tau_max > 0`` (NaN propagates in
        both): the torques are bit-identical to the expression, without its ~6 temporaries and ``np.clip``'s
        Python wrapper (~5 us) per physics step."""
        out = np.empty(np.shape(dq)) if out is None else out
        if self.damping:
            np.multiply(-self.damping_kd, dq, out=out)
        elif self.mode == MODE_PD:
            tmp = np.empty(np.shape(dq)) if tmp is None else tmp
            np.subtract(self.q_ref, q, out=tmp)
            np.multiply(self.kp, tmp, out=tmp)
            np.add(self.tau_ff, tmp, out=out)
            np.subtract(self.dq_ref, dq, out=tmp)
            np.multiply(self.kd, tmp, out=tmp)
            np.add(out, tmp, out=out)
        else:
            out[:] = self.tau_ff
        np.maximum(out, -self.tau_max, out=out)
        return np.minimum(out, self.tau_max, out=out)

    def key(self) -> tuple:
        """A comparable summary (tests: two drivers given the same records and clock take the same actions)."""
        if self.damping:
            return (True, int(self.reason))
        return (False, int(self.reason), self.mode, *(tuple(np.asarray(getattr(self, k)).tolist())
                                                      for k in (*_ARRAYS,)))


@dataclass
class CommandCounters:
    received: int = 0                 # new records seen
    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=dict)   # Reject name -> count
    cycles: int = 0                   # decide() calls
    commanded_cycles: int = 0
    damping_cycles: int = 0
    stale_cycles: int = 0
    forced_cycles: int = 0
    q_ref_clipped: int = 0            # accepted records whose q_ref was clipped into the joint box

    def as_dict(self) -> dict[str, Any]:
        return {"received": self.received, "accepted": self.accepted, "rejected": dict(self.rejected),
                "cycles": self.cycles, "commanded_cycles": self.commanded_cycles,
                "damping_cycles": self.damping_cycles, "stale_cycles": self.stale_cycles,
                "forced_cycles": self.forced_cycles, "q_ref_clipped": self.q_ref_clipped}


class CommandInterpreter:
    """Holds the last valid command and its blackboard write time; decides each cycle (see module docstring)."""

    def __init__(self, rules: CommandRules) -> None:
        self.rules = rules
        self.counters = CommandCounters()
        self.last_reject: Reject | None = None
        # two commands whose five arrays are the rows of one (5, 10) block each: one finite check and one copy per
        # record (a command_joints record holds the five fields contiguously); no allocation per record
        self._blocks = np.zeros((2, len(_ARRAYS), N_JOINTS))
        self._slots = [JointCommand(MODE_DAMPING, *blk) for blk in self._blocks]
        self._ci = 0                         # slot of the candidate; the other holds the last valid command
        self._cmd = self._slots[1]
        self._written_ns: int | None = None  # its write time (None: no valid command yet)
        self._seen_ns: int | None = None     # write time of the newest record seen (valid or not)
        self._seen_key: object = None        # and its content
        self._offsets: dict[np.dtype, int | None] = {}   # record dtype -> byte offset of its contiguous block

    def _offset(self, dtype: np.dtype) -> int | None:
        """Byte offset of ``tau_ff .. kd`` when they are five consecutive float64[10] fields of ``dtype``."""
        if dtype not in self._offsets:
            f = dtype.fields                 # None for a dtype without fields: no block
            ok = f is not None and all(k in f and f[k][0] == np.dtype((np.float64, (N_JOINTS,))) and
                                       f[k][1] == f[_ARRAYS[0]][1] + 8 * N_JOINTS * i for i, k in enumerate(_ARRAYS))
            self._offsets[dtype] = f[_ARRAYS[0]][1] if f is not None and ok else None
        return self._offsets[dtype]

    @property
    def command(self) -> JointCommand | None:
        """The last valid command (None before the first)."""
        return None if self._written_ns is None else self._cmd

    @property
    def written_ns(self) -> int | None:
        return self._written_ns

    def _check(self, c: JointCommand, block: np.ndarray, written_ns: int, now_ns: int) -> Reject | None:
        if written_ns > now_ns:
            return Reject.FUTURE
        if c.mode not in _MODES:
            return Reject.BAD_MODE
        if not np.isfinite(block).all():
            return Reject.NONFINITE
        if (block[3:] < 0.0).any():      # kp, kd
            return Reject.NEGATIVE_GAIN
        return None

    def receive(self, rec: Any, written_ns: int, now_ns: int) -> Reject | None:
        """Offer the current record of ``command_joints`` (a record or a :class:`JointCommand`; ``None``: nothing
        published yet) with its blackboard write time ``written_ns`` on the receiver's clock at ``now_ns``.

        A record is new when its write time or its content differs from the last one seen (the same record offered
        again is a no-op; a record substituted under the same write time, e.g. the damping record of a loop's
        supervisor gate, is taken as new but keeps ageing from that write time). Returns the rejection cause of a
        new invalid record, else None."""
        if rec is None:
            return None
        c, block = self._slots[self._ci], self._blocks[self._ci]
        if isinstance(rec, np.void):
            raw = rec.tobytes()
            if written_ns == self._seen_ns and raw == self._seen_key:
                return None
            off = self._offset(rec.dtype)
            if off is not None:
                block[:] = np.frombuffer(raw, np.float64, block.size, off).reshape(block.shape)
                c.mode = int(rec["mode"])
            else:
                c.load(rec)
            key: object = raw
        else:
            c.load(rec)
            key = (c.mode, block.tobytes())
            if written_ns == self._seen_ns and key == self._seen_key:
                return None
        self._seen_ns, self._seen_key = int(written_ns), key
        self.counters.received += 1
        why = self._check(c, block, int(written_ns), int(now_ns))
        if why is not None:
            self.last_reject = why
            self.counters.rejected[why.name] = self.counters.rejected.get(why.name, 0) + 1
            return why
        r = self.rules
        if (c.q_ref < r.q_min).any() or (c.q_ref > r.q_max).any():   # the joint box (module docstring)
            np.minimum(np.maximum(c.q_ref, r.q_min, out=c.q_ref), r.q_max, out=c.q_ref)
            self.counters.q_ref_clipped += 1
        self._cmd = c
        self._ci ^= 1
        self._written_ns = int(written_ns)
        self.counters.accepted += 1
        return None

    def decide(self, now_ns: int, force_damping: bool = False) -> Action:
        """What the actuators do at ``now_ns`` (receiver's clock). ``force_damping``: the supervisor's fault verdict
        or a latched e-stop."""
        r, c, n = self.rules, self._cmd, self.counters
        n.cycles += 1
        age = -1 if self._written_ns is None else int(now_ns) - self._written_ns
        if force_damping:
            why = Reason.FORCED
        elif self._written_ns is None:
            why = Reason.NO_COMMAND
        elif age > r.deadline_ns:
            why = Reason.STALE
        elif c.mode == MODE_DAMPING:
            why = Reason.DAMPING_MODE
        else:
            why = Reason.COMMANDED
        damping = why != Reason.COMMANDED
        if damping:
            n.damping_cycles += 1
            n.stale_cycles += why == Reason.STALE
            n.forced_cycles += why == Reason.FORCED
        else:
            n.commanded_cycles += 1
        return Action(damping, why, MODE_DAMPING if damping else c.mode, c.tau_ff, c.q_ref, c.dq_ref, c.kp, c.kd,
                      r.damping_kd, r.tau_max, age)

    def step(self, rec: Any, written_ns: int, now_ns: int, force_damping: bool = False) -> Action:
        """:meth:`receive` then :meth:`decide` at the same ``now_ns``."""
        self.receive(rec, written_ns, now_ns)
        return self.decide(now_ns, force_damping)


__all__ = ["Action", "CommandCounters", "CommandInterpreter", "CommandRules", "JointCommand", "MODE_DAMPING",
           "MODE_PD", "MODE_TORQUE", "N_JOINTS", "Reason", "Reject"]
