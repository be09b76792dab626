"""The vocabulary of the stack, defined once, below every layer: the blackboard's schemas, the controllers and the
tools all take their enums and ids from here (legs, foot points, contacts, gait phases, the modes of the ``user``,
``plan`` and ``command_joints`` segments, process states, command sources, gaits).

Gait ids are the ``gait`` byte of the ``user`` and ``plan`` segments: 0 = the gait the stack was started with, then
:data:`GAIT_NAMES` in order (the gait sets ``[bruce.<name>]`` of ``config/gait.toml``).
"""

from __future__ import annotations

from enum import IntEnum

from bruce.errors import ConfigError

LEGS = ("r", "l")
"""Leg names, right first: index 0 is the right leg, 1 the left, in every array of the stack."""


class Leg(IntEnum):
    """Leg index (the order of :data:`LEGS`)."""

    R = 0
    L = 1


FOOT_POINTS = ("toe", "mid", "heel", "ankle")
"""Named points of a line foot, in the row order of the kinematics (:data:`bruce.model.kinematics.POINT_INDEX`)."""

CONTACTS = ("toe_r", "heel_r", "toe_l", "heel_l")
"""The four contact switches / contact points, in the order of the ``contact`` fields and the WBC's forces."""


class Phase(IntEnum):
    """Gait phase (``state.phase``, ``plan.phase``; vendor numbering 0..2, plus flight)."""

    DOUBLE = 0        # double support
    RIGHT_STANCE = 1  # right foot stance, left swing
    LEFT_STANCE = 2   # left foot stance, right swing
    FLIGHT = 3        # no foot in contact (running, hopping)


class CommandMode(IntEnum):
    """Mode of ``command_joints``. 0 is the safe default: a zero record (or a stale one) means damping."""

    DAMPING = 0    # tau = -kd_damp * dq (driver's own damping gains); ignores the references
    TORQUE = 1     # tau = tau_ff
    PD_TORQUE = 2  # tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)


class UserMode(IntEnum):
    """Operator's requested mode in ``user``."""

    DAMPING = 0  # joints damped, no balance
    STAND = 1    # stand and balance (walks while ``walk`` = 1)


class WalkMode(IntEnum):
    """The planner's mode (``plan.mode``): what the walking state machine is doing."""

    DAMPING = 0   # the operator (or a fault) asked for damping: the low level commands damping
    BALANCE = 1   # standing, balancing over both feet
    SHIFT = 2     # moving the CoM toward the first stance foot before the first step
    WALK = 3      # stepping (walking, running, hopping)


class ProcState(IntEnum):
    """State of a supervised process (``supervisor.state``)."""

    EMPTY = 0     # slot unused
    STARTING = 1
    RUNNING = 2
    STOPPED = 3
    FAULT = 4


class Source(IntEnum):
    """Who wrote a ``user`` record."""

    UNKNOWN = 0
    CLI = 1      # bruce shm set
    TELEOP = 2   # bruce teleop
    BRIDGE = 3   # network bridge
    SCRIPT = 4

GAIT_NAMES = ("walk", "run", "hop1", "hop2", "dance")
"""Gait set names under ``[bruce.*]``; the id of ``GAIT_NAMES[k]`` is ``k + 1`` (0 = the launch default)."""

Gait = IntEnum("Gait", [("DEFAULT", 0)] + [(n.upper(), k + 1) for k, n in enumerate(GAIT_NAMES)])
"""Gait ids as an enum (``Gait.RUN == gait_id("run")``; ``DEFAULT`` = the launch gait): the ``gait`` field of the
``user`` segment takes these names, e.g. ``bruce shm set user gait=run``."""


def gait_id(name: str) -> int:
    """The id of a gait name (``"bruce."`` prefix allowed); 0 for an empty name."""
    n = name.removeprefix("bruce.")
    if not n:
        return 0
    if n not in GAIT_NAMES:
        raise ConfigError(f"unknown gait {name!r} (known: {', '.join(GAIT_NAMES)})")
    return GAIT_NAMES.index(n) + 1


def gait_name(gid: int) -> str:
    """Inverse of :func:`gait_id` (``""`` for 0 or an unknown id)."""
    return GAIT_NAMES[gid - 1] if 1 <= gid <= len(GAIT_NAMES) else ""
