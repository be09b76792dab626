"""bruce.control.sensor_health: IMU stale and stuck-closed foot switches, latched until reset (pure)."""

from __future__ import annotations

import numpy as np

from bruce.control.sensor_health import IMU_STALE, SWITCH_STUCK, SensorHealth, SensorHealthParams, describe

P = SensorHealthParams(imu_timeout_s=0.02, imu_damp_s=0.5, stuck_height_m=0.015, stuck_time_s=0.1)
FLAT = np.zeros((4, 3))
ALL = np.ones(4, bool)
DT = 0.002


def _run(h, t0, t1, *, fresh=True, contacts=ALL, p_wc=FLAT, sample=None):
    t, flags = t0, 0
    while t < t1 - 1e-12:
        ts = (sample if sample is not None else int(round(t * 1e9)))
        flags = h.update(t, fresh, ts, contacts, p_wc)
        t += DT
    return flags


def test_fresh_imu_and_flat_feet_are_ok():
    h = SensorHealth(P)
    assert _run(h, 0.0, 1.0) == 0
    assert not h.imu_lost
    assert describe(h.flags) == "ok"


def test_imu_stale_after_timeout_by_flag_or_by_unchanged_sample_time():
    for kwargs in ({"fresh": False}, {"sample": 123}):  # imu_fresh 0, or fresh but the same sample time
        h = SensorHealth(P)
        h.update(0.0, True, 1, ALL, FLAT)
        assert _run(h, DT, 0.018, **kwargs) == 0          # within imu_timeout_s
        assert _run(h, 0.018, 0.03, **kwargs) & IMU_STALE  # beyond it
        assert not h.imu_lost                              # not yet imu_damp_s
        _run(h, 0.03, 0.52, **kwargs)
        assert h.imu_lost
        assert describe(h.flags) == "IMU frames stopped"


def test_flags_latch_until_reset():
    h = SensorHealth(P)
    h.update(0.0, True, 1, ALL, FLAT)
    _run(h, DT, 0.05, fresh=False)
    assert h.flags & IMU_STALE
    _run(h, 0.05, 0.1)  # fresh frames again: still latched
    assert h.flags & IMU_STALE
    h.reset()
    assert h.flags == 0 and h.imu_stale_s == 0.0
    assert h.p is P  # reset keeps the parameters


def test_switch_stuck_closed_when_high_above_stance_for_stuck_time():
    h = SensorHealth(P)
    p = FLAT.copy()
    p[2:, 2] = 0.05  # left foot 5 cm up, its switches read closed
    flags = _run(h, 0.0, 0.098, p_wc=p)
    assert flags == 0  # not yet stuck_time_s
    flags = _run(h, 0.098, 0.12, p_wc=p)
    assert flags == SWITCH_STUCK[2] | SWITCH_STUCK[3]
    assert describe(flags) == "switch toe_l stuck closed, switch heel_l stuck closed"


def test_switch_below_height_or_open_is_not_stuck_and_the_timer_restarts():
    h = SensorHealth(P)
    p = FLAT.copy()
    p[0, 2] = 0.01  # below stuck_height_m
    assert _run(h, 0.0, 0.5, p_wc=p) == 0
    p[0, 2] = 0.05
    open_toe = np.array([False, True, True, True])
    assert _run(h, 0.5, 1.0, p_wc=p, contacts=open_toe) == 0  # high but open: a swing foot
    # closed for 0.08 s, open once, closed 0.08 s again: the timer restarted
    _run(h, 1.0, 1.08, p_wc=p)
    h.update(1.08, True, 2_000_000_000, open_toe, p)
    assert _run(h, 1.082, 1.162, p_wc=p) == 0


def test_ground_is_the_lowest_closed_point_and_no_switch_verdict_while_imu_stale():
    h = SensorHealth(P)
    p = FLAT.copy()
    p[:, 2] = [0.0, 0.0, -0.2, -0.2]  # left foot (open) far below: the ground is the right foot's closed points
    c = np.array([True, True, False, False])
    assert _run(h, 0.0, 0.5, p_wc=p, contacts=c) == 0
    h2 = SensorHealth(P)
    p2 = FLAT.copy()
    p2[0, 2] = 0.05
    h2.update(0.0, True, 1, ALL, FLAT)
    assert _run(h2, DT, 0.5, fresh=False, p_wc=p2) == IMU_STALE  # heights from a held orientation: no verdict


def test_describe_lists_every_flag():
    assert describe(IMU_STALE | sum(SWITCH_STUCK)) == ("IMU frames stopped, switch toe_r stuck closed, "
                                                      "switch heel_r stuck closed, switch toe_l stuck closed, "
                                                      "switch heel_l stuck closed")
