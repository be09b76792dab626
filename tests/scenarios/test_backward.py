"""Backward walking tracks its command (issue 23; docs/dev/issue-23-backward.md).

Before the fix BRUCE reached -0.08 m/s of a -0.2 m/s command: after each backward touchdown the estimated CoM velocity
was 0.1-0.3 m/s off for ~60 ms and the planner moved the next foothold 10-20 cm forward and back within the step.
"""

from __future__ import annotations

import pytest

from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario


def test_backward_walking_tracks_minus_0p2_within_20_percent_over_8s(robot):
    _, s = run_inline_scenario(robot, with_overrides(scenario("backward"), duration=8.0))
    assert not s["fell"]
    assert s["mean_velocity"][0] == pytest.approx(-0.2, rel=0.2)
    assert abs(s["mean_velocity"][1]) < 0.05
    assert abs(s["mean_velocity"][2]) < 0.05
