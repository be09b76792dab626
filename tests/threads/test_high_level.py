"""High-level component: an invalid ``user`` record (NaN, out of range) never reaches the planner (#19)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.shm.schemas import STATE, USER
from bruce.threads.high_level import HighLevelComponent


@pytest.fixture(scope="module")
def component(robot):
    return HighLevelComponent(robot)


def standing_state() -> np.void:
    st = STATE.zeros()
    st["p_wcom"] = [0.0, 0.0, 0.5]
    st["omega"] = 4.4
    st["valid"] = 1
    return st


@pytest.mark.parametrize("field,value", [("pitch", np.nan), ("roll", np.inf), ("vx", 7.0), ("mode", 9)])
def test_invalid_user_record_is_rejected_counted_and_the_last_valid_kept(component, field, value):
    """Attack: a NaN pitch written into `user` through the API crashed the WBC (ZeroDivisionError)."""
    st = standing_state()
    good = USER.zeros()
    good["mode"] = 1
    good["pitch"] = 0.1
    before = component.user_guard.faults
    plan = component.step(0, 0.0, {"state": st, "user": good})["plan"].copy()
    assert np.allclose(plan["torso_rpy_ref"][1], 0.1) and plan["input_faults"] == before
    bad = good.copy()
    bad[field] = value
    plan2 = component.step(1, 0.002, {"state": st, "user": bad})["plan"]
    assert np.all(np.isfinite(plan2["torso_rpy_ref"])) and np.allclose(plan2["torso_rpy_ref"][1], 0.1)
    assert plan2["input_faults"] == before + 1 and field in component.user_guard.last_error


def test_a_scripted_velocity_beyond_the_user_bounds_is_refused_up_front():
    """The planner rejects such user records (above): `bruce sim/launch --vx 0.8` must be one line, not a robot that
    never gets a valid command."""
    from bruce.errors import UserError
    from bruce.sim.scenario import scenario, with_overrides

    with pytest.raises(UserError, match="--vx 0.8 m/s is out of range"):
        with_overrides(scenario("walk"), vx=0.8)
    with pytest.raises(UserError, match="--yaw-rate"):
        with_overrides(scenario("walk"), yaw_rate=-9.0)
    assert with_overrides(scenario("walk"), vx=0.5).commands
