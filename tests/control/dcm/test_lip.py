"""bruce.control.dcm.lip: the closed-form LIP / ballistic model and the DCM (dissertation 3.19-3.50).

(Closed form vs numerical integration with a push, and the gait prediction vs the simulated cycle, are asserted by
tests/control/dcm/test_nominal.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.dcm import lip

G, H = 9.81, 0.365
OM = math.sqrt(G / H)
C0, CD0, P0 = np.array([0.02, -0.03]), np.array([0.3, 0.1]), np.array([0.0, -0.05])


def test_dcm_of_the_lip_state_follows_the_dcm_dynamics():
    """xi = c + cd/omega diverges from the CoP as exp(omega t) (3.30) whatever the CoM does."""
    xi0 = lip.dcm(C0, CD0, OM)
    np.testing.assert_allclose(xi0, C0 + CD0 / OM)
    for t in (0.0, 0.1, 0.24):
        c, cd = lip.lip_step(C0, CD0, P0, OM, t)
        np.testing.assert_allclose(lip.dcm(c, cd, OM), lip.dcm_stance(xi0, P0, OM, t), atol=1e-14)
    # a CoM at rest over the CoP stays there (the unstable equilibrium)
    c, cd = lip.lip_step(P0.copy(), np.zeros(2), P0, OM, 1.0)
    np.testing.assert_allclose(c, P0)
    np.testing.assert_allclose(cd, 0.0)


def test_a_constant_push_is_a_shifted_cop():
    """f/m on the CoM in stance == the CoP moved by -f/(m omega^2)."""
    a = np.array([8.0, -4.0]) / 4.53
    c, cd = lip.lip_step(C0, CD0, P0, OM, 0.2, accel=a)
    c2, cd2 = lip.lip_step(C0, CD0, P0 - a / OM**2, OM, 0.2)
    np.testing.assert_allclose(c, c2, atol=1e-15)
    np.testing.assert_allclose(cd, cd2, atol=1e-15)


def test_flight_is_ballistic_horizontally_and_the_dcm_moves_with_the_com_velocity():
    c, cd = lip.flight_step(C0, CD0, 0.1)
    np.testing.assert_allclose(c, C0 + 0.1 * CD0)
    np.testing.assert_array_equal(cd, CD0)
    assert cd is not CD0  # a copy: the caller may write into it
    xi = lip.dcm(C0, CD0, OM)
    np.testing.assert_allclose(lip.dcm_flight(xi, CD0, 0.1), lip.dcm(c, cd, OM))  # (3.40)
    np.testing.assert_allclose(lip.predict_flight(0.03, xi, CD0, 0.1), xi + 0.07 * CD0)  # (3.44)


def test_predict_stance_at_the_end_of_stance_is_the_flight_only():
    """tau = T_s: nothing of stance remains, the prediction is the flight of T_f from the current state."""
    xi = lip.dcm(C0, CD0, OM)
    xi1, c1, cd1 = lip.predict_stance(0.24, xi, C0, CD0, P0, OM, 0.24, 0.05)
    np.testing.assert_allclose(cd1, CD0)
    np.testing.assert_allclose(c1, C0 + 0.05 * CD0)
    np.testing.assert_allclose(xi1, xi + 0.05 * CD0)


def test_predict_cycles_shape_and_first_entry():
    xi1, c1, cd1 = np.array([0.1, 0.0]), np.array([0.05, 0.0]), np.array([0.3, 0.0])
    feet = np.array([[0.1, -0.06], [0.2, 0.06], [0.3, -0.06]])
    out = lip.predict_cycles(xi1, c1, cd1, feet, OM, 0.24, 0.0)
    assert out.shape == (4, 2)
    np.testing.assert_array_equal(out[0], xi1)
    # without flight each step is the DCM law over T_s (3.50 with T_f = 0)
    np.testing.assert_allclose(out[1], lip.dcm_stance(xi1, feet[0], OM, 0.24))
    assert lip.predict_cycles(xi1, c1, cd1, np.zeros((0, 2)), OM, 0.24, 0.0).shape == (1, 2)
    assert pytest.approx(math.exp(OM * 0.24)) == (out[2] - feet[1])[0] / (out[1] - feet[1])[0]
