"""Open-loop LIP walking pattern generator (dissertation 2.152-2.165)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.lip_pattern import lip_pattern


def test_pattern_starts_and_ends_at_rest_and_is_dynamically_consistent():
    om = math.sqrt(9.81 / 0.3)
    steps = np.tile([0.03, 0.0, 0.03], (12, 1))          # 0.1 m/s with 0.1 rad/s yaw at T = 0.4 s per step
    pt = lip_pattern(steps, 0.1, om, 0.3, 0.1)
    t, x = pt.sample(0.005)
    np.testing.assert_allclose(x[0], [0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(x[-1][:2], pt.body[-1, :2], atol=1e-6)
    np.testing.assert_allclose(x[-1][2:], 0.0, atol=1e-6)
    # the step-boundary states of the solution are on the sampled trajectory. sample() re-propagates the unstable
    # LIP from x_0 (growth e^(omega T_s) ~ 10 per step), so the solve's rounding (~1e-16 relative) reaches ~1e-7 m
    # after a dozen steps; 1e-6 m (1 um) is that bound with margin, far below any modelling error of interest.
    T = 0.4
    for k in range(1, pt.x.shape[0] - 1):
        tk = 0.1 + (k - 1) * T
        i = int(np.argmin(np.abs(t - tk)))
        np.testing.assert_allclose(x[i], pt.x[k], atol=1e-6)
    # footholds d/2 either side of the body reference, right foot on the right (y left)
    np.testing.assert_allclose(np.linalg.norm(pt.foot_l - pt.foot_r, axis=1), 0.1)
    assert pt.foot_l[0, 1] > pt.foot_r[0, 1]
    assert pt.body[-1, 2] == pytest.approx(12 * 0.03)


def test_pattern_rejects_bad_input():
    with pytest.raises(ValueError):
        lip_pattern(np.zeros((3, 3)), 0.1, 5.0, 0.0, 0.1)
