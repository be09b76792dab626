"""The controllers' locked arms moved to a posture in place (bruce.control.locked_arms, #25)."""

from __future__ import annotations

import dataclasses

import numpy as np

from bruce.control.locked_arms import LockedArms
from bruce.model.arms import load_arms
from bruce.model.pin_model import build_model, locked_arms_model


def test_the_locked_arms_follow_a_posture_as_the_model_builder_would(robot):
    bodies = dataclasses.replace(robot, arms={**robot.arms, "model": "bodies"})
    arms = load_arms(bodies)
    model = build_model(bodies)
    locked = LockedArms(bodies, arms, tol=0.01)
    q = arms.hold + np.array([0.3, -0.2, 0.4, -0.25, 0.1, -0.3])
    assert locked.apply(model, q)
    ref = locked_arms_model(bodies, q).inertias[1]
    assert np.abs(model.inertias[1].matrix() - ref.matrix()).max() < 1e-12
    assert not locked.apply(model, q + 0.005) and locked.updates == 1        # within tol: not rewritten
    assert locked.apply(model, q + 0.02) and locked.updates == 2
