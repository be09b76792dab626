"""The overload and fall rules (pure, deterministic: fed numbers, no clock) and the action they call for."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.config import load_runtime
from bruce.threads.overrun import Action, FallRule, FaultKind, OverrunRule, safe_action

P = 2_000_000   # 500 Hz [ns]


def _rule() -> OverrunRule:
    cfg = load_runtime()
    return OverrunRule(P, cfg.late_factor, cfg.window, cfg.late_ticks)


def test_a_tick_is_late_by_its_period_or_its_work():
    r = _rule()
    assert not r.is_late(None, P // 2) and not r.is_late(int(1.5 * P), P)
    assert r.is_late(int(1.5 * P) + 1, P // 2)       # started too late
    assert r.is_late(P, P + 1)                       # worked longer than the period


def test_isolated_late_ticks_are_no_overrun():
    r = _rule()
    fired = [r.tick(P, 5 * P if k % (r.window // (r.late_ticks - 1) + 1) == 0 else P // 4) for k in range(10_000)]
    assert not any(fired) and r.n_late < r.late_ticks


def test_sustained_overrun_fires_once_after_late_ticks_of_the_window():
    r = _rule()
    for _ in range(100):
        assert not r.tick(P, P // 4)
    fired = [r.tick(int(1.6 * P), int(1.2 * P)) for _ in range(3 * r.window)]   # late, but no deadline skipped
    assert fired.index(True) == r.late_ticks - 1 and sum(fired) == 1     # the 10th late tick, latched
    assert r.fired


def test_missed_deadlines_count_as_late_ticks():
    r = _rule()
    for _ in range(100):
        r.tick(P, P // 4)
    fired = [r.tick(int(2.5 * P), int(2.4 * P)) for _ in range(3 * r.window)]   # --slow 3 ms: 2 periods a tick
    assert fired.index(True) == -(-r.late_ticks // 2) - 1


def test_a_loop_that_stops_for_late_ticks_periods_is_an_overrun():
    r = _rule()
    for _ in range(60):
        r.tick(P, P // 4)
    assert not r.tick((r.late_ticks - 1) * P, P // 4)      # 9 periods without a tick: not yet
    r2 = _rule()
    for _ in range(60):
        r2.tick(P, P // 4)
    assert r2.tick(100 * P, P // 4)                           # 200 ms without a tick


def test_actions():
    assert safe_action([]) == Action.RUN
    assert safe_action([("high_level", FaultKind.OVERRUN)]) == Action.STOP_WALKING
    assert safe_action([("estimation", FaultKind.OVERRUN)]) == Action.STOP_WALKING
    assert safe_action([("low_level", FaultKind.OVERRUN)]) == Action.DAMP
    assert safe_action([("driver", FaultKind.OVERRUN)]) == Action.DAMP
    assert safe_action([("high_level", FaultKind.OVERRUN), ("driver", FaultKind.FELL)]) == Action.DAMP
    assert safe_action([("low_level", FaultKind.EXITED)]) == Action.RUN   # stale commands damp by themselves


def _R(tilt_deg: float) -> np.ndarray:
    a = np.deg2rad(tilt_deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


@pytest.mark.parametrize("tilt,z,fires,word", [(50.0, 0.36, True, "tilt"), (10.0, 0.20, True, "CoM"),
                                               (30.0, 0.30, False, "")])
def test_fall_rule(tilt, z, fires, word):
    cfg = load_runtime()
    f = FallRule(cfg.tilt_deg, cfg.com_height_fraction, 0.365, cfg.confirm_ticks)
    out = [f.tick(_R(tilt), z, True) for _ in range(3 * cfg.confirm_ticks)]
    assert any(out) == fires
    if fires:
        assert out.index(True) == cfg.confirm_ticks - 1 and sum(out) == 1 and word in f.cause


def test_fall_rule_ignores_an_unconverged_or_non_finite_estimate():
    cfg = load_runtime()
    f = FallRule(cfg.tilt_deg, cfg.com_height_fraction, 0.365, cfg.confirm_ticks)
    assert not any(f.tick(_R(90.0), 0.0, False) for _ in range(50))
    assert not any(f.tick(np.full((3, 3), np.nan), 0.3, True) for _ in range(50))
