"""The overload and fall rules (pure, deterministic: fed numbers, no clock) and the action they call for."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.config import load_runtime
from bruce.threads.overrun import Action, FallRule, FaultKind, OverrunRule, safe_action

P = 2_000_000   # 500 Hz [ns]


def _rule() -> OverrunRule:
    cfg = load_runtime()
    return OverrunRule(P, cfg.late_factor, cfg.window, cfg.late_ticks, cfg.stall_ticks)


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


def _on_time(r: OverrunRule, n: int) -> None:
    for _ in range(n):
        assert not r.tick(P, P // 4)


def test_one_stall_shorter_than_a_window_is_no_overrun():
    """The 20-minute soak's end: one 24 ms stall (12 periods) of the low level latched damping under a walking
    robot. A stall counts at most stall_ticks late ticks: the receivers' freshness rule covers the gap."""
    r = _rule()
    _on_time(r, 60)
    assert not r.tick(12 * P, P // 4)                          # 24 ms
    assert r.n_late == r.stall_ticks < r.late_ticks
    _on_time(r, 5 * r.window)
    assert not r.tick((r.window - 1) * P, P // 4)              # 98 ms: still one stall
    assert not r.fired


def test_two_stalls_in_a_window_are_an_overrun():
    r = _rule()
    _on_time(r, 60)
    assert not r.tick(12 * P, P // 4)
    _on_time(r, r.window // 2)
    assert r.tick(12 * P, P // 4)


def test_a_loop_away_for_a_whole_window_is_an_overrun():
    r = _rule()
    _on_time(r, 60)
    assert r.tick(r.window * P, P // 4)                        # 100 ms without a tick
    r2 = _rule()
    _on_time(r2, 60)
    assert r2.tick(100 * P, P // 4)                            # 200 ms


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
