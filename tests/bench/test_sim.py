"""bruce.bench.sim: the timed inline run steps the same stack and reports each component (what, never how fast)."""

from __future__ import annotations

import json

from bruce.bench.sim import TimedStep, run_inline_timed
from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario


class _Comp:
    name = "x"
    inputs = ("a",)

    def step(self, tick, t, inputs, **kw):
        return {"tick": tick, "kw": kw}


def test_timed_step_is_the_component_with_its_steps_counted():
    c = TimedStep(_Comp())
    assert c.inputs == ("a",) and c.name == "x"
    assert c.step(3, 0.5, {}, now_ns=7) == {"tick": 3, "kw": {"now_ns": 7}}
    c.step(4, 0.5, {})
    s = c.stats()
    assert s["n"] == 2 and set(s) >= {"p50_us", "p99_us", "cpu_p50_us", "cpu_p99_us"}


def test_timed_inline_run_equals_the_plain_one(robot):
    """Timing every step changes nothing in the outcome (the summary outside ``timing`` is the plain run's), and
    each component, the driver and its physics report one sample per tick."""
    sc = with_overrides(scenario("walk"), duration=0.3)
    _, plain = run_inline_scenario(robot, sc)
    res = run_inline_timed(robot, sc)
    assert res["fell"] == plain["fell"] is False
    assert set(res["work_us"]) == {"driver", "estimation", "high_level", "low_level"}
    assert all(w["n"] == 150 for w in res["work_us"].values()) and res["physics_us"]["n"] == 150
    assert res["driver_over_physics"]["p50"] > 0.0 and res["cpu_realtime_factor"] > 0.0

    _, again = run_inline_scenario(robot, sc, wrap=TimedStep)
    strip = [{k: v for k, v in s.items() if k != "timing"} for s in (plain, again)]
    assert json.dumps(strip[0], sort_keys=True) == json.dumps(strip[1], sort_keys=True)
