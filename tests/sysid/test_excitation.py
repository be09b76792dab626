"""bruce.sysid.excitation: the finite Fourier series (its closed form on one harmonic, shapes), its file form and
its errors, and the per-joint position bounds.

(Derivatives, periodicity, the left leg half a period later and the random validation trajectory within the limits
are asserted by tests/sysid/test_regressor.py::test_fourier_derivatives_and_periodicity and
::test_random_validation_trajectory_within_limits.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.errors import UserError
from bruce.sysid.excitation import FourierTrajectory, both_legs, leg_bounds
from bruce.sysid.settings import load_sysid_settings


def test_one_harmonic_in_closed_form():
    """a = 1 rad/s on joint 0: q = q0 + sin(w t)/w, dq = cos(w t), ddq = -w sin(w t); b on joint 1: -cos/w ..."""
    f0, L = 0.5, 1
    a, b = np.zeros((10, L)), np.zeros((10, L))
    a[0, 0], b[1, 0] = 1.0, 2.0
    tr = FourierTrajectory(f0, np.arange(10) * 0.1, a, b)
    w = 2 * np.pi * f0
    t = np.array([0.0, 0.3, 1.7])
    q, dq, ddq = tr.evaluate(t)
    assert q.shape == dq.shape == ddq.shape == (3, 10)
    np.testing.assert_allclose(q[:, 0], np.sin(w * t) / w)
    np.testing.assert_allclose(dq[:, 0], np.cos(w * t))
    np.testing.assert_allclose(ddq[:, 0], -w * np.sin(w * t))
    np.testing.assert_allclose(q[:, 1], 0.1 - 2.0 * np.cos(w * t) / w)
    np.testing.assert_allclose(dq[:, 1], 2.0 * np.sin(w * t))
    np.testing.assert_allclose(q[:, 2:], np.tile(np.arange(2, 10) * 0.1, (3, 1)))   # no coefficient: the offset
    assert tr.period == 2.0
    assert tr.evaluate(0.3)[0].shape == (1, 10)                                     # a scalar time: one row


def test_both_legs_flips_the_odd_harmonics_of_the_left_leg():
    a, b = np.ones((5, 3)), 2 * np.ones((5, 3))
    tr = both_legs(0.4, np.zeros(5), a, b)
    np.testing.assert_array_equal(tr.a[5:], [[-1, 1, -1]] * 5)
    np.testing.assert_array_equal(tr.b[:5], b)
    assert tr.offset.shape == (10,)


@pytest.mark.parametrize("d,words", [
    ({"offset": [0.0] * 10, "a": [[0.0]] * 10, "b": [[0.0]] * 10}, "missing or malformed field"),
    ({"base_frequency_hz": 0.0, "offset": [0.0] * 10, "a": [[0.0]] * 10, "b": [[0.0]] * 10}, "need base_frequency_hz > 0"),
    ({"base_frequency_hz": 0.5, "offset": [0.0] * 9, "a": [[0.0]] * 10, "b": [[0.0]] * 10}, "offset (10)"),
    ({"base_frequency_hz": 0.5, "offset": [0.0] * 10, "a": [[0.0]] * 10, "b": [[0.0, 0.0]] * 10}, "a and b (10 x L)"),
    ({"base_frequency_hz": 0.5, "offset": [0.0] * 10, "a": [[float("nan")]] * 10, "b": [[0.0]] * 10}, "finite"),
])
def test_a_bad_trajectory_table_is_a_one_line_user_error(d, words):
    with pytest.raises(UserError) as e:
        FourierTrajectory.from_dict(d)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_to_dict_is_plain_lists():
    tr = both_legs(0.4, np.zeros(5), np.ones((5, 2)), np.zeros((5, 2)))
    d = tr.to_dict()
    assert isinstance(d["a"], list) and isinstance(d["offset"], list) and d["base_frequency_hz"] == 0.4


def test_leg_bounds_are_the_limits_minus_the_margin_within_the_range_about_stand(robot):
    s = load_sysid_settings().excitation
    lo, hi = leg_bounds(robot, s)
    stand = np.asarray(robot.joints.stand)
    assert np.all(lo >= np.asarray(robot.joints.lower) + s.position_margin - 1e-12)
    assert np.all(hi <= np.asarray(robot.joints.upper) - s.position_margin + 1e-12)
    assert np.all(lo >= stand - s.range_about_stand - 1e-12) and np.all(hi <= stand + s.range_about_stand + 1e-12)
    assert np.all(lo < hi)
