"""bruce.enums: the vocabulary of the stack, defined once (orders, safe zero values, gait ids)."""

from __future__ import annotations

import pytest

from bruce import enums as E
from bruce.errors import ConfigError


def test_leg_indices_follow_the_legs_tuple_right_first():
    assert E.LEGS == ("r", "l")
    assert [E.Leg[n.upper()] for n in E.LEGS] == [0, 1]
    assert E.CONTACTS[:2] == ("toe_r", "heel_r") and E.CONTACTS[2:] == ("toe_l", "heel_l")  # right leg first too


def test_zero_is_the_safe_value_of_every_mode():
    """A zero (or stale, cleared) record must mean damping in the segments that command the robot."""
    assert E.CommandMode(0) is E.CommandMode.DAMPING
    assert E.UserMode(0) is E.UserMode.DAMPING
    assert E.WalkMode(0) is E.WalkMode.DAMPING
    assert E.Phase(0) is E.Phase.DOUBLE and E.ProcState(0) is E.ProcState.EMPTY


def test_walk_mode_and_phase_numbering():
    assert (E.WalkMode.BALANCE, E.WalkMode.SHIFT, E.WalkMode.WALK) == (1, 2, 3)
    assert (E.Phase.RIGHT_STANCE, E.Phase.LEFT_STANCE, E.Phase.FLIGHT) == (1, 2, 3)  # vendor 0..2, plus flight


def test_gait_enum_ids_and_names_round_trip():
    assert E.Gait.DEFAULT == 0
    for k, n in enumerate(E.GAIT_NAMES):
        assert E.Gait[n.upper()] == E.gait_id(n) == E.gait_id(f"bruce.{n}") == k + 1
        assert E.gait_name(E.gait_id(n)) == n
    assert E.gait_id("") == E.gait_id("bruce.") == 0
    assert E.gait_name(0) == E.gait_name(-1) == E.gait_name(len(E.GAIT_NAMES) + 1) == ""


def test_unknown_gait_is_a_one_line_config_error_naming_the_known():
    with pytest.raises(ConfigError) as e:
        E.gait_id("bruce.moonwalk")
    msg = str(e.value)
    assert "\n" not in msg and "'bruce.moonwalk'" in msg
    assert all(n in msg for n in E.GAIT_NAMES)
