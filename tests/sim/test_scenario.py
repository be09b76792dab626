"""Scenario options: push specs with a body, random push sequences (bruce.sim.scenario)."""

from __future__ import annotations

import pytest

from bruce.config import load_toml
from bruce.errors import UserError
from bruce.sim.push import PUSH_BODIES, Push
from bruce.sim.scenario import (RandomPushes, parse_push, parse_random_pushes, random_pushes, scenario,
                                scenario_from_json, scenario_to_json, with_overrides)


def test_parse_push_with_and_without_body():
    assert parse_push("2:12:90") == Push(2.0, 12.0, 90.0, 0.1, "torso")
    assert parse_push("2:12:90:0.2") == Push(2.0, 12.0, 90.0, 0.2, "torso")
    assert parse_push("2:12:-45:0.15:shank_l") == Push(2.0, 12.0, -45.0, 0.15, "shank_l")
    for bad in ("2:12", "2:12:90:0.1:arm", "2:x:90", "2:12:90:0", "-1:12:90", "1:2:3:0.1:foot_r:x", "1:nan:3"):
        with pytest.raises(UserError, match="--push"):
            parse_push(bad)


def test_parse_random_pushes():
    assert parse_random_pushes("5:10-15:0.1-0.2") == RandomPushes(5, 10.0, 15.0, 0.1, 0.2)
    assert parse_random_pushes("1:15-15:0.1-0.1") == RandomPushes(1, 15.0, 15.0, 0.1, 0.1)
    for bad in ("5", "5:10-15", "0:10-15:0.1-0.2", "5:15-10:0.1-0.2", "5:10-15:0-0.2", "x:1-2:0.1-0.2",
                "5:10:0.1-0.2", "5:10-15:0.1-0.2:9", "5:-1-2:0.1-0.2"):
        with pytest.raises(UserError, match="--random-pushes"):
            parse_random_pushes(bad)


def test_random_pushes_are_seeded_and_within_the_spec():
    spec = RandomPushes(40, 10.0, 15.0, 0.1, 0.2)
    a, b, c = random_pushes(spec, 20.0, 3), random_pushes(spec, 20.0, 3), random_pushes(spec, 20.0, 4)
    assert a == b and a != c and len(a) == 40
    cfg = load_toml("sim")["pushes"]
    assert [p.t for p in a] == sorted(p.t for p in a)
    assert all(cfg["random_t_start"] <= p.t <= 20.0 - cfg["random_end_margin"] for p in a)
    assert all(10.0 <= p.force <= 15.0 and 0.1 <= p.duration <= 0.2 and -180 <= p.angle_deg <= 180 for p in a)
    assert {p.body for p in a} == set(PUSH_BODIES)                       # 40 draws hit all seven links
    with pytest.raises(UserError, match="too short"):
        random_pushes(spec, 2.0, 0)


def test_random_pushes_join_explicit_ones_and_survive_serialisation():
    s = with_overrides(scenario("walk"), duration=8.0, pushes=[parse_push("7:1:0")],
                       random=parse_random_pushes("3:15-15:0.1-0.1"), seed=1)
    assert len(s.pushes) == 4 and [p.t for p in s.pushes] == sorted(p.t for p in s.pushes)
    assert Push(7.0, 1.0, 0.0) in s.pushes
    assert scenario_from_json(scenario_to_json(s)) == s
