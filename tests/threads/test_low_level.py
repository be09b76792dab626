"""The low-level component (bruce.threads.low_level): with arm bodies and the arm swing on (#25) the WBC's locked
arms follow the swing posture the servos are asked for; with lumped arms the model is never touched."""

from __future__ import annotations

import dataclasses

import numpy as np

from bruce.control.arm_swing import ArmSwing, load_arm_behaviour
from bruce.control.locked_arms import LockedArms
from bruce.model.arms import load_arms
from bruce.model.pin_model import locked_arms_model
from bruce.shm.schemas import PLAN
from bruce.threads.low_level import LowLevelComponent


def test_the_wbc_model_follows_the_arm_swing_only_with_arm_bodies_and_the_swing_on(robot):
    plan = PLAN.zeros()
    plan["stance_leg"], plan["p_w_stance"][:2], plan["p_w_swing_ref"][:2] = 1, (0.0, 0.08), (0.03, -0.08)
    lumped = LowLevelComponent(robot)
    before = lumped.wbc.dyn.model.inertias[1].matrix().copy()
    lumped.follow_arms(0.0, plan)
    assert lumped.arm_swing is None and np.array_equal(lumped.wbc.dyn.model.inertias[1].matrix(), before)

    bodies = dataclasses.replace(robot, arms={**robot.arms, "model": "bodies"})
    arms = load_arms(bodies)
    comp = LowLevelComponent(bodies)
    swing = dataclasses.replace(load_arm_behaviour().swing, enabled=True, rate_limit_rad_s=1e3)
    comp.arm_swing, comp.locked_arms = ArmSwing(swing, arms), LockedArms(bodies, arms, 0.0)
    comp.follow_arms(0.0, plan)
    comp.follow_arms(0.002, plan)                  # dt from the tick times: the offset has reached its target
    q = arms.hold + comp.arm_swing.offsets
    assert q[0] != arms.hold[0]
    ref = locked_arms_model(bodies, q).inertias[1].matrix()
    assert np.abs(comp.wbc.dyn.model.inertias[1].matrix() - ref).max() < 1e-12
