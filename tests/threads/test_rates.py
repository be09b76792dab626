"""``--wbc-rate`` (issue 22): the low level at 1 kHz beside estimation and the high level at 500 Hz, the rates of
``config/runtime.toml [rates]``; the default stack is left exactly as it was."""

from __future__ import annotations

import json
import os

import pytest

from bruce.cli.main import main
from bruce.config import load_toml, parse_runtime
from bruce.errors import ConfigError, UserError
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.threads.inline import run_inline
from bruce.threads.sim_driver import SimDriverComponent
from bruce.threads.simrun import run_inline_scenario
from bruce.threads.stack import PIPELINE, Rates, driver_settings, make_component, stack_rates
from bruce.threads.supervisor import StackSpec, Supervisor


@pytest.mark.parametrize("argv", [
    ("launch", "sim", "--duration", "1", "--wbc-rate", "700"),
    ("launch", "robot", "--wbc-rate", "2000"),
    ("launch", "robot", "--emulated", "--wbc-rate", "250"),
    ("launch", "sim", "--wbc-rate", "fast"),
    ("bench", "realtime", "--wbc-rate", "750"),
], ids=lambda a: " ".join(a))
def test_an_unsupported_wbc_rate_is_one_line_and_exit_2(argv, capsys):
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse's errors
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--wbc-rate" in err, err
    if argv[-1].isdigit():
        assert "500, 1000" in err          # the rates the stack supports, from config/runtime.toml


def test_the_rates_table_is_checked():
    d = load_toml("runtime")
    d["rates"]["wbc_hz"] = [500, 750]      # not a multiple of state_hz: no integer number of ticks per state tick
    with pytest.raises(ConfigError, match="wbc_hz"):
        parse_runtime(d)
    d = load_toml("runtime")
    d["rates"]["cpus"]["low_level"] = []
    with pytest.raises(ConfigError, match="rates.cpus.low_level"):
        parse_runtime(d)
    d = load_toml("runtime")
    d["rates"]["rate"] = 3
    with pytest.raises(ConfigError, match="rate"):
        parse_runtime(d)
    with pytest.raises(UserError, match="timestep"):   # the simulated driver must tick at the WBC rate
        driver_settings(Rates(500, 1000), load_sim_settings(timestep=0.0008))


def test_the_default_rate_changes_nothing_and_1khz_schedules_the_low_level_on_every_driver_tick(robot):
    default = stack_rates(None)
    assert default.argv() == [] and default.every == 1
    given = load_sim_settings()
    assert driver_settings(default, given) is given                 # nothing overridden
    for n in PIPELINE:
        c = make_component(n, robot, rates=default)
        assert (c.every, c.sync, c.rate_hz) == (1, None, 500.0)
    assert make_component("low_level", robot, rates=stack_rates(500)).trigger == "plan"
    fast = stack_rates(1000)
    assert fast.argv() == ["--wbc-rate", "1000"] and fast.every == 2
    assert driver_settings(fast).substeps == load_sim_settings().substeps // 2   # the same physics timestep
    ll = make_component("low_level", robot, rates=fast)
    assert (ll.rate_hz, ll.trigger, ll.sync, ll.every) == (1000.0, "joints", ("plan", 2), 1)
    assert "joints" in ll.inputs
    for n in ("estimation", "high_level"):
        c = make_component(n, robot, rates=fast, corrupt=[(9.0, 0.1)])     # through the fault injector too
        assert (c.rate_hz, c.every) == (500.0, 2)


def test_inline_at_1khz_steps_estimation_and_the_high_level_every_second_tick(robot):
    fast = stack_rates(1000)
    sc = with_overrides(scenario("walk"), duration=0.1)
    drv = SimDriverComponent(robot, driver_settings(fast), sc)
    comps = [make_component(n, robot, rates=fast) for n in PIPELINE]
    ticks: dict[str, list[int]] = {c.name: [] for c in comps}

    class Seen:
        def __init__(self, inner):
            self.inner, self.name, self.inputs, self.every = inner, inner.name, inner.inputs, inner.every

        def step(self, tick, t, inputs):
            ticks[self.name].append(tick)
            return self.inner.step(tick, t, inputs)

    bb = run_inline(drv, [Seen(c) for c in comps], 20)
    assert ticks["estimation"] == ticks["high_level"] == list(range(0, 20, 2))
    assert ticks["low_level"] == list(range(20))
    assert drv.t == pytest.approx(0.020) and int(bb["command_joints"]["tick"]) == 19


def test_lockstep_at_1khz_equals_inline_at_1khz(robot):
    """The lockstep processes (low level every driver tick, waiting at even ticks for that tick's plan) give the
    inline runner's outcome bit for bit: the 1 kHz stack is deterministic."""
    sc = with_overrides(scenario("walk"), duration=0.5)
    res = Supervisor.run(StackSpec(f"rates{os.getpid()}", sc, "lockstep", "sim", wbc_rate=1000))
    _, inline = run_inline_scenario(robot, sc, rates=stack_rates(1000))
    strip = lambda d: json.dumps({k: v for k, v in d.items() if k != "timing"}, sort_keys=True)  # noqa: E731
    assert strip(res.summary) == strip(inline)
    procs = res.summary["timing"]["processes"]
    assert procs["low_level"]["nominal_period_us"] == 1000.0 and procs["estimation"]["nominal_period_us"] == 2000.0
    assert procs["low_level"]["ticks"] == 2 * procs["estimation"]["ticks"] - 1
    assert not inline["fell"]
