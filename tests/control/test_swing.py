"""Quintic swing trajectories re-generated every tick (dissertation 4.33-4.42)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.swing import SwingTrajectory, quintic_coeffs, quintic_eval


def test_quintic_matches_the_absolute_time_system_4_42():
    t0, T = 0.07, 0.24
    p0, v0, a0, p1 = 0.1, -0.3, 2.0, 0.25
    M = np.array([[1, t0, t0**2, t0**3, t0**4, t0**5], [0, 1, 2 * t0, 3 * t0**2, 4 * t0**3, 5 * t0**4],
                  [0, 0, 2, 6 * t0, 12 * t0**2, 20 * t0**3], [1, T, T**2, T**3, T**4, T**5],
                  [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4], [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]])
    c_abs = np.linalg.solve(M, [p0, v0, a0, p1, 0, 0])
    c_loc = quintic_coeffs(p0, v0, a0, p1, 0.0, 0.0, T - t0)
    for t in np.linspace(t0, T, 7):
        ref = (np.polyval(c_abs[::-1], t), np.polyval(np.polyder(c_abs[::-1]), t),
               np.polyval(np.polyder(c_abs[::-1], 2), t))
        np.testing.assert_allclose(quintic_eval(c_loc, t - t0), ref, atol=1e-9)
    np.testing.assert_allclose(quintic_eval(c_loc, T - t0), [p1, 0, 0], atol=1e-12)


def test_regeneration_keeps_continuity_and_lands_on_the_moving_target():
    dt, T = 0.002, 0.26
    sw = SwingTrajectory(t_apex=0.10)
    sw.start(np.array([0.0, -0.05, 0.03]))
    rng = np.random.default_rng(1)
    prev = None
    target = np.array([0.12, -0.06])
    zmax = -1.0
    for k in range(int(round(T / dt))):                            # t < T (after T: descent mode)
        t = k * dt
        if k % 10 == 0 and t < T - 0.05:                            # frozen in the last T_g, as the planner
            target = target + rng.uniform(-0.01, 0.01, 2)          # the planner moves the foothold
        before = sw.state(t)
        p, v, a = sw.update(t, target, T, z_apex=0.065, z_land=0.028)
        np.testing.assert_allclose(p, before[0], atol=1e-12)        # re-generation does not jump
        np.testing.assert_allclose(v, before[1], atol=1e-9)
        np.testing.assert_allclose(a, before[2], atol=1e-6)
        if prev is not None:                                        # smooth between ticks
            assert np.max(np.abs(p - prev[0])) < 0.01
            assert np.max(np.abs(v - prev[1])) < 0.25                   # |a| dt with |a| < ~100 m/s^2
        prev = (p, v, a)
        zmax = max(zmax, p[2])
        if abs(t - 0.10) < 1e-9:
            assert p[2] == pytest.approx(0.065, abs=1e-6)              # apex at t_apex
    p, v, a = sw.state(T)
    np.testing.assert_allclose(p[:2], target, atol=1e-9)
    assert p[2] == pytest.approx(0.028, abs=1e-9)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    assert zmax == pytest.approx(0.065, abs=1e-6)


def test_after_planned_touchdown_the_foot_keeps_descending():
    sw = SwingTrajectory(t_apex=0.05, descent_speed=0.5)
    sw.start(np.zeros(3))
    for k in range(0, 101):
        t = 0.002 * k
        sw.update(t, np.array([0.1, 0.0]), 0.2, 0.03, -0.002)
    p, v, _ = sw.update(0.23, np.array([0.2, 0.0]), 0.2, 0.03, -0.002)
    assert p[0] == pytest.approx(0.1, abs=1e-9)                     # target changes after T are ignored
    assert p[2] == pytest.approx(-0.002 - 0.5 * 0.03, abs=1e-9)
    assert v[2] == pytest.approx(-0.5)


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        SwingTrajectory(t_apex=0.0)
