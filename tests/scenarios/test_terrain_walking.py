"""Walking on the section 4.5.2 terrains (issue 23; docs/dev/issue-23-backward.md): the soft yoga mat of
config/sim.toml [terrain.soft] at 0.2 m/s for 8 s, tracked within 20 %."""

from __future__ import annotations

import pytest

from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario


def test_walks_on_the_soft_mat_at_0p2_for_8s(robot):
    _, s = run_inline_scenario(robot, with_overrides(scenario("walk"), duration=8.0, vx=0.2, terrain="soft"))
    assert not s["fell"]
    assert s["mean_velocity"][0] == pytest.approx(0.2, rel=0.2)
    assert abs(s["mean_velocity"][1]) < 0.05
