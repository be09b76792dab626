"""bruce.threads.stack: the pipeline order and the loop rates of a stack (pure parts).

(``--wbc-rate`` checked against config/runtime.toml, the driver's settings per rate and the components' schedules
are asserted by tests/threads/test_rates.py.)"""

from __future__ import annotations

import pytest

from bruce.config import load_runtime
from bruce.errors import UserError
from bruce.threads.stack import PIPELINE, Rates, make_component, stack_rates


def test_pipeline_order():
    assert PIPELINE == ("estimation", "high_level", "low_level")


def test_default_rates_override_nothing():
    r = Rates(500)
    assert r.wbc_hz is None and r.every == 1 and r.argv() == []


def test_faster_wbc_steps_the_state_loops_every_n_driver_ticks():
    r = Rates(500, 1000)
    assert r.every == 2 and r.argv() == ["--wbc-rate", "1000"]
    assert Rates(500, 500).every == 1


def test_stack_rates_refuses_a_rate_the_config_does_not_list_in_one_line():
    cfg = load_runtime()
    assert stack_rates(None) == Rates(cfg.state_rate_hz)
    with pytest.raises(UserError) as e:
        stack_rates(750)
    msg = str(e.value)
    assert msg.startswith("--wbc-rate 750: the stack supports") and "\n" not in msg


def test_an_unknown_component_names_the_known(robot):
    with pytest.raises(ValueError, match="unknown component 'planner' \\(known: estimation, high_level, low_level\\)"):
        make_component("planner", robot)
