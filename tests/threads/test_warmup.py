"""The real-time runner's warm-up (bruce.threads.warmup): it exercises the controllers without changing them."""

from __future__ import annotations

from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario
from bruce.threads.warmup import warm_up_controllers


def test_warm_up_runs_the_gait_and_leaves_no_trace(robot):
    sc = with_overrides(scenario("march"), duration=1.5, gait="hop2")
    before = run_inline_scenario(robot, sc, gait="hop2")[1]
    assert warm_up_controllers(robot, "hop2") > 0.0
    after = run_inline_scenario(robot, sc, gait="hop2")[1]
    for k in ("fell", "distance_m", "max_tilt_deg", "flight_fraction", "steps", "mean_velocity"):
        assert after[k] == before[k], k                 # bit-identical: the warm-up used throwaway components
    assert before["flight_fraction"] > 0.0                # the warmed-up window reaches the gait's first flights
