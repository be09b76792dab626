"""The footstep QP with step timing and the stateful planner (dissertation 3.93-3.108)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.dcm.footstep_qp import FootstepPlanner, constraint_residuals
from bruce.control.dcm.nominal import nominal_gait
from bruce.control.dcm.params import load_gait
from bruce.control.rom.sim import simulate
from bruce.errors import ConfigError


@pytest.fixture(scope="module")
def rom():
    return load_gait("rom")


@pytest.fixture(scope="module")
def walk():
    return load_gait("bruce.walk")


@pytest.mark.parametrize("gait,N,v", [("rom", 3, (0.3, 0.0)), ("rom", 1, (0.3, 0.1)),
                                      ("bruce.walk", 3, (0.1, 0.05))])
def test_twenty_cycles_stay_periodic_with_the_qp_in_the_loop(gait, N, v):
    g = load_gait(gait)
    T = g.T_s + g.T_f
    res = simulate(g, v, None, duration=20 * T + 1e-6, preview=N)
    assert not res.fell and res.fail_count == 0
    nom = nominal_gait(g.omega, g.T_s, g.T_f, v[0], v[1], g.d_y, g.d_x)
    assert len(res.steps) >= 19
    other = {"l": "r", "r": "l"}
    for s in res.steps:
        np.testing.assert_allclose(s["b"], nom.b[s["leg"]], atol=2e-4)
        np.testing.assert_allclose(s["L"], nom.L[other[s["leg"]]], atol=2e-4)
    # durations stay nominal
    stance = ~res.flight
    np.testing.assert_allclose(res.T_s[stance], g.T_s, atol=1e-3)
    np.testing.assert_allclose(res.T_f, g.T_f, atol=1e-3)


@pytest.mark.parametrize("gait", ["rom", "bruce.walk"])
@pytest.mark.parametrize("N", [1, 3])
@pytest.mark.parametrize("fixed", [False, True])
def test_qp_solutions_satisfy_every_constraint(gait, N, fixed):
    g = load_gait(gait)
    rng = np.random.default_rng(7 + N)
    checked = 0
    for trial in range(25):
        pl = FootstepPlanner(g, preview=N, fixed_timing=fixed)
        leg = "l" if trial % 2 else "r"
        p0 = rng.uniform(-1, 1, 2)
        tau = float(rng.uniform(0, g.T_s_min - g.T_g - 1e-3))
        cmd = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.5, 0.5)))
        yaw = float(rng.uniform(-math.pi, math.pi))
        xi = p0 + rng.uniform(-0.3, 0.3, 2)
        c = xi - rng.uniform(-0.1, 0.1, 2)
        cd = (xi - c) * g.omega
        plan = pl.update(tau, leg, p0, xi, yaw, cmd, c, cd)
        assert plan.status == "solved", plan.osqp_status
        rem = g.T_s - tau
        cd1 = g.omega * math.sinh(g.omega * rem) * (c - p0) + math.cosh(g.omega * rem) * cd
        res = constraint_residuals(plan, g, xi, p0, tau, cmd, cd1 if g.T_f_max > 0 else None, fixed)
        assert max(res.values()) < 1e-5, res                   # OSQP eps_abs = eps_rel = 1e-6
        assert np.all(np.isfinite(plan.footholds)) and np.all(np.isfinite(plan.dcm_offsets))
        if fixed:
            assert plan.T_s == pytest.approx(g.T_s) and plan.T_f == pytest.approx(g.T_f)
        else:
            assert plan.T_s >= max(g.T_s_min, tau + g.T_g) - 1e-6           # causality + timing gap
        checked += 1
    assert checked == 25


def test_legs_never_cross(walk):
    """A hard inward DCM: the step is clamped at the inner lateral limit of the stance leg."""
    pl = FootstepPlanner(walk, preview=3)
    plan = pl.update(0.05, "l", [0, 0.1], [0.0, 0.6], 0.0, (0.1, 0.0, 0.0))
    L1 = plan.footholds[0] - np.array([0, 0.1])
    assert walk.L_y_left[0] - 1e-6 <= L1[1] <= walk.L_y_left[1] + 1e-6
    assert L1[1] == pytest.approx(walk.L_y_left[1], abs=1e-5)       # right foot stays right of the left foot
    L2 = plan.footholds[1] - plan.footholds[0]
    assert walk.L_y_right[0] - 1e-6 <= L2[1] <= walk.L_y_right[1] + 1e-6


def test_steering_rotates_the_plan(walk):
    pl = FootstepPlanner(walk)
    p0 = np.zeros(2)
    nom = nominal_gait(walk.omega, walk.T_s, walk.T_f, 0.1, 0.0, walk.d_y)
    xi = p0 + np.array([[0, -1], [1, 0]]) @ nom.b["r"]            # nominal DCM, heading +90 deg
    plan = pl.update(0.0, "r", p0, xi, math.pi / 2, (0.1, 0.0, 0.0))
    L1 = plan.footholds[0] - p0
    np.testing.assert_allclose(L1, [-nom.L["r"][1], nom.L["r"][0]], atol=1e-5)


def test_bad_input_and_solver_failure_keep_the_last_valid_plan(walk):
    pl = FootstepPlanner(walk)
    good = pl.update(0.01, "r", [0, -0.05], [0.0, -0.03], 0.0, (0.1, 0, 0))
    assert good.status == "solved"
    bad = pl.update(0.012, "r", [0, -0.05], [np.nan, 0.0], 0.0, (0.1, 0, 0))
    assert bad.status == "bad_input" and bad.fail_count == 1
    np.testing.assert_array_equal(bad.footholds, good.footholds)
    bad2 = pl.update(0.014, "r", [0, -0.05], [0.0, 0.0], math.inf, (0.1, 0, 0))
    assert bad2.status == "bad_input" and bad2.fail_count == 2
    # a solver that cannot converge (1 iteration): counted, last valid plan kept, never NaN
    pl2 = FootstepPlanner(walk, osqp_settings={"max_iter": 1, "check_termination": 1, "polishing": False})
    plan = pl2.update(0.01, "r", [0, -0.05], [0.3, 0.2], 0.0, (0.1, 0, 0))
    assert plan.status == "failed" and plan.fail_count == 1
    assert plan.osqp_status == 7                                     # OSQP_MAX_ITER_REACHED
    assert np.all(np.isfinite(plan.footholds)) and np.isfinite(plan.T_s)


def test_cut_off_freezes_the_plan_and_touchdown_switches_legs(walk):
    pl = FootstepPlanner(walk)
    p0 = np.array([0.0, -0.05])
    for k in range(200):
        tau = 0.002 * k
        plan = pl.update(tau, "r", p0, p0 + [0.0, 0.02], 0.0, (0.0, 0.0, 0.0))
        if tau + walk.T_g >= plan.T_s:
            break
    assert plan.status == "frozen"
    frozen = plan.footholds.copy()
    plan2 = pl.update(tau + 0.01, "r", p0, p0 + [0.05, 0.05], 0.0, (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(plan2.footholds, frozen)
    pl.touchdown(frozen[0])
    plan3 = pl.update(0.0, "l", frozen[0], frozen[0] + [0.0, -0.02], 0.0, (0.0, 0.0, 0.0))
    assert plan3.stance_leg == "l" and plan3.status == "solved"
    with pytest.raises(ValueError):
        pl.update(0.0, "x", frozen[0], frozen[0], 0.0)


def test_gait_validation_rejects_bad_sets():
    with pytest.raises(ConfigError):
        load_gait("rom", com_height=-0.1)
    with pytest.raises(ConfigError):
        load_gait("rom", L_x=(0.5, -0.5))
    with pytest.raises(ConfigError):
        load_gait("rom", T_s=0.9)                      # outside [T_s_min, T_s_max]
    with pytest.raises(ConfigError):
        load_gait("no.such.set")
