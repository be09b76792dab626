"""Issue 25's walking scenario with the arms as separate bodies (``[arms] model = "bodies"``): the 16-joint model for
the controllers, MuJoCo's arm joints held by the simulated Dynamixel servos. The walk stays up and the arms track
their held posture within 0.05 rad (the summary's ``arms.max_tracking_error_rad``)."""

from __future__ import annotations

import dataclasses

from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario


def test_walking_with_arm_bodies_tracks_the_held_arms(robot):
    bodies = dataclasses.replace(robot, arms={**robot.arms, "model": "bodies"})
    _, s = run_inline_scenario(bodies, with_overrides(scenario("walk"), duration=4.0))
    assert not s["fell"] and s["failure"] is None
    assert s["mean_velocity"][0] > 0.2                        # walking forward at its 0.3 m/s command
    assert 0 < s["arms"]["max_tracking_error_rad"] <= 0.05
