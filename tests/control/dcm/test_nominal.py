"""Closed-form LIP/ballistic models and the nominal gait pattern (dissertation 3.15-3.73)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bruce.control.dcm.lip import cycle_end, dcm, flight_step, lip_step, predict_cycles, predict_stance
from bruce.control.dcm.nominal import nominal_gait, nominal_state

OM = math.sqrt(9.81 / 0.8)


def test_lip_closed_form_matches_numerical_integration_with_push():
    c0, cd0, p, a = np.array([0.1, -0.05]), np.array([0.3, 0.2]), np.array([0.02, 0.1]), np.array([1.5, -2.0])

    def f(t, s):
        return np.r_[s[2:], OM**2 * (s[:2] - p) + a]

    sol = solve_ivp(f, (0, 0.4), np.r_[c0, cd0], rtol=1e-11, atol=1e-12)
    c, cd = lip_step(c0, cd0, p, OM, 0.4, a)
    np.testing.assert_allclose(np.r_[c, cd], sol.y[:, -1], atol=1e-8)
    c2, cd2 = flight_step(c0, cd0, 0.3, a)
    np.testing.assert_allclose(c2, c0 + 0.3 * cd0 + 0.045 * a)
    np.testing.assert_allclose(cd2, cd0 + 0.3 * a)


def test_gait_prediction_matches_simulation():
    c, cd, p = np.array([0.05, 0.02]), np.array([0.4, -0.1]), np.zeros(2)
    tau, Ts, Tf = 0.12, 0.35, 0.15
    ct, cdt = lip_step(c, cd, p, OM, tau)
    xi1, c1, cd1 = predict_stance(tau, dcm(ct, cdt, OM), ct, cdt, p, OM, Ts, Tf)
    ce, cde, xie = cycle_end(c, cd, p, OM, Ts, Tf)
    np.testing.assert_allclose(xi1, xie, atol=1e-12)
    np.testing.assert_allclose(c1, ce, atol=1e-12)
    np.testing.assert_allclose(cd1, cde, atol=1e-12)
    # the following cycles (3.48-3.50)
    p1 = np.array([0.3, -0.2])
    xis = predict_cycles(xi1, c1, cd1, p1[None], OM, Ts, Tf)
    _, _, xi2 = cycle_end(c1, cd1, p1, OM, Ts, Tf)
    np.testing.assert_allclose(xis[1], xi2, atol=1e-12)


@pytest.mark.parametrize("Ts,Tf,vx,vy,dy,dx", [
    (0.35, 0.15, 0.3, 0.0, 0.2, 0.0),       # Table 3.2 running
    (0.24, 0.0, 0.1, -0.05, 0.10, 0.0),     # BRUCE walking
    (0.30, 0.10, -0.2, 0.1, -0.05, 0.0),    # dancing: negative lateral clearance
    (0.30, 0.05, 0.2, 0.0, 0.15, 0.06),     # longitudinal clearance d_x
])
def test_nominal_gait_is_periodic(Ts, Tf, vx, vy, dy, dx):
    g = nominal_gait(OM, Ts, Tf, vx, vy, dy, dx)
    p = np.array([0.0, 0.1])
    c, cd = nominal_state(g, "l", p)
    leg = "l"
    for _ in range(6):
        c, cd, xi = cycle_end(c, cd, p, OM, Ts, Tf)
        p = p + g.L[leg]
        leg = "r" if leg == "l" else "l"
        np.testing.assert_allclose(xi - p, g.b[leg], atol=1e-12)
        np.testing.assert_allclose(cd, g.cd[leg], atol=1e-12)
    # average velocity over two cycles equals the command
    np.testing.assert_allclose((g.L["l"] + g.L["r"]) / (2 * (Ts + Tf)), [vx, vy], atol=1e-12)


def test_nominal_without_flight_matches_3_58_and_lateral_3_69():
    Ts, vx, dy = 0.3, 0.25, 0.2
    g = nominal_gait(OM, Ts, 0.0, vx, 0.0, dy)
    eta = math.exp(OM * Ts)
    assert g.b["l"][0] == pytest.approx(vx * Ts / (eta - 1))
    assert g.b["l"][1] == pytest.approx(-dy / (eta + 1))
    assert g.b["r"][1] == pytest.approx(dy / (eta + 1))
    # 3.59: cd_x = omega alpha b_x
    alpha = math.sinh(OM * Ts) / (1 - 1 / eta)
    assert g.cd["l"][0] == pytest.approx(OM * alpha * g.b["l"][0])


def test_nominal_rejects_degenerate_durations():
    with pytest.raises(ValueError):
        nominal_gait(OM, 0.0, 0.1, 0.1, 0, 0.2)
    with pytest.raises(ValueError):
        nominal_gait(OM, 0.3, -0.1, 0.1, 0, 0.2)
