"""The whole stack as separate processes over the blackboard (lockstep runner) walking BRUCE in MuJoCo (issue 6).

Each scenario is also runnable as ``bruce sim --scenario NAME`` (same code path: bruce.threads.supervisor).
"""

from __future__ import annotations

import json
import os

import pytest

from bruce.sim.scenario import parse_push, scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario
from bruce.threads.supervisor import run_process_scenario


def _lockstep(robot, sc):
    _, summary = run_process_scenario(robot, sc, runner="lockstep")
    return summary


def _no_leak():
    return [f for f in os.listdir("/dev/shm") if f.startswith(f"bruce.sim{os.getpid()}.")]


def test_stand_10s(robot):
    s = _lockstep(robot, scenario("stand"))
    assert not s["fell"] and s["duration_s"] == pytest.approx(10.0)
    assert s["max_tilt_deg"] < 5.0 and s["distance_m"] < 0.05
    assert _no_leak() == []


def test_walk_forward_0p3_for_10s(robot):
    s = _lockstep(robot, scenario("walk"))
    assert not s["fell"]
    assert s["mean_velocity"][0] == pytest.approx(0.3, rel=0.2)
    assert abs(s["mean_velocity"][1]) < 0.05
    assert s["steps"] > 30


def test_dissertation_push_test(robot):
    """Section 4.5.1: walking at 0.3 m/s, 12 N for 0.1 s at t = 2, 4, 6, 8 s left, right, forward, backward."""
    s = _lockstep(robot, scenario("push"))
    assert not s["fell"]
    assert [p["angle"] for p in s["pushes"]] == [90.0, -90.0, 0.0, 180.0]
    assert all(p["applied"] and p["survived"] for p in s["pushes"])


@pytest.mark.parametrize("name,axis,sign", [("backward", 0, -1), ("sideways", 1, 1), ("turn", 2, 1)])
def test_omnidirectional(robot, name, axis, sign):
    s = _lockstep(robot, with_overrides(scenario(name), duration=4.5))
    assert not s["fell"]
    assert sign * s["mean_velocity"][axis] > 0.03     # moves the commanded way


def test_walk_over_random_slats(robot):
    s = _lockstep(robot, with_overrides(scenario("slats"), duration=6.0))
    assert not s["fell"]
    assert s["distance_m"] > 1.0      # walked onto and over the first slats (they start 0.4 m ahead)


def test_lockstep_is_deterministic_and_equals_inline(robot):
    sc = with_overrides(scenario("walk"), duration=3.0, pushes=[parse_push("1.5:8:90")])
    a = _lockstep(robot, sc)
    b = _lockstep(robot, sc)
    _, c = run_inline_scenario(robot, sc)
    strip = lambda d: json.dumps({k: v for k, v in d.items() if k != "timing"}, sort_keys=True)  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a) == strip(c)
    assert a["steps"] > 5 and not a["fell"]
