"""The locomotion state machine of the walking controller as a table: states, events, transitions.

Pure data (no numbers of the controllers): :class:`~bruce.control.walking.WalkingController` asks
:func:`next_state` for every transition it makes, so the table below is the whole set of moves the robot can make
while it walks; a move that is not in it is a bug (:class:`ValueError`).

States (:class:`WalkState`)
    ``DOUBLE_SUPPORT``: not walking (the controller's modes DAMPING, BALANCE and SHIFT): both feet down, the CoM over
    them (or shifting toward the first stance foot).
    ``STANCE``: one stance of the gait: one foot down (biped, hop1) or both (hop2), the other foot swinging (biped) or
    held up (hop1).
    ``FLIGHT``: no foot down between a lift-off and the next touchdown (gaits with ``T_f_max > 0``).
    ``LANDING``: the last flight of a stop that lands on both feet (hop1 with ``style.stop_both_feet``).
    ``STOPPING``: hop1 stopping after a one-legged landing: the held foot is being put down.

Events (:class:`Event`)
    ``START``: the CoM shift is over, the first stance begins. ``LIFT_OFF``: the planned stance is over.
    ``LIFT_OFF_LAST``: the same while a stop is requested and the gait lands its stop on both feet.
    ``TOUCHDOWN``: the landing foot (feet) closed its switch, walking goes on (or, from LANDING/STOPPING, the stop is
    complete). ``TOUCHDOWN_STOP``: the same while a stop is requested: back to double support.
    ``TOUCHDOWN_HOLD``: hop1's one-legged touchdown while a stop is requested: put the held foot down next.
    ``HALT``: the operator asks for damping or stops walking before the first step (any state -> double support).
"""

from __future__ import annotations

from enum import IntEnum


class WalkState(IntEnum):
    DOUBLE_SUPPORT = 0
    STANCE = 1
    FLIGHT = 2
    LANDING = 3
    STOPPING = 4


class Event(IntEnum):
    START = 0
    LIFT_OFF = 1
    LIFT_OFF_LAST = 2
    TOUCHDOWN = 3
    TOUCHDOWN_STOP = 4
    TOUCHDOWN_HOLD = 5
    HALT = 6


S, E = WalkState, Event

TRANSITIONS: dict[tuple[WalkState, Event], WalkState] = {
    (S.DOUBLE_SUPPORT, E.START): S.STANCE,
    (S.STANCE, E.TOUCHDOWN): S.STANCE,             # biped: the swing foot lands, the other leg becomes the stance leg
    (S.STANCE, E.TOUCHDOWN_STOP): S.DOUBLE_SUPPORT,
    (S.STANCE, E.LIFT_OFF): S.FLIGHT,
    (S.STANCE, E.LIFT_OFF_LAST): S.LANDING,
    (S.FLIGHT, E.TOUCHDOWN): S.STANCE,
    (S.FLIGHT, E.TOUCHDOWN_STOP): S.DOUBLE_SUPPORT,
    (S.FLIGHT, E.TOUCHDOWN_HOLD): S.STOPPING,
    (S.LANDING, E.TOUCHDOWN): S.DOUBLE_SUPPORT,
    (S.STOPPING, E.TOUCHDOWN): S.DOUBLE_SUPPORT,
    **{(s, E.HALT): S.DOUBLE_SUPPORT for s in S},
}
"""``(state, event) -> next state``: every transition of locomotion."""

FLIGHT_STATES = frozenset((S.FLIGHT, S.LANDING))
"""States with no foot on the ground."""


def next_state(state: WalkState, event: Event) -> WalkState:
    """The state after ``event`` in ``state`` (:data:`TRANSITIONS`); :class:`ValueError` for a move not in the table."""
    try:
        return TRANSITIONS[(state, event)]
    except KeyError:
        raise ValueError(f"no transition from {state.name} on {event.name}") from None
