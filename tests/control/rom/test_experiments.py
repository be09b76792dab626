"""Reduced-order push recovery (dissertation 3.5): timing optimization vs fixed timing, theory vs simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.dcm.params import experiment_table, load_gait
from bruce.control.rom.experiments import Experiment, run_push, sim_max_force, summarize, theory_max_force


@pytest.fixture(scope="module")
def setup():
    return load_gait("rom"), Experiment.from_table(experiment_table("rom"))


def test_push_is_in_left_stance_and_undisturbed_run_is_nominal(setup):
    g, exp = setup
    res = run_push(g, exp, 0.0, 90.0, duration=2.0)
    k = int(np.searchsorted(res.t, exp.push_time))
    assert res.leg[k] == 1 and not res.flight[k]                 # left stance at t = 1.6 s
    s = summarize(res, exp)
    assert s["survived"] and s["qp_failures"] == 0


def test_optimized_timing_survives_a_push_that_fixed_timing_does_not(setup):
    g, exp = setup
    f = 1.3 * theory_max_force(g, exp, 90.0, fixed_timing=True)
    fixed = run_push(g, exp, f, 90.0, preview=3, fixed_timing=True, duration=4.0)
    opt = run_push(g, exp, f, 90.0, preview=3, fixed_timing=False, duration=4.0)
    assert fixed.fell
    assert not opt.fell
    s = summarize(opt, exp)
    assert s["min_T_f_after_push"] == pytest.approx(0.0, abs=1e-6)    # flight sacrificed after the push (fig. 3.7)
    assert s["min_T_s"] < g.T_s - 0.05                                 # the stance was shortened
    assert s["recovery_time"] is not None and s["recovery_time"] < 2.5


@pytest.mark.parametrize("angle", [0.0, 90.0, 250.0])
def test_fixed_timing_boundary_matches_theory(setup, angle):
    """Just inside the theoretical boundary survives, just outside falls (the dissertation: they agree)."""
    g, exp = setup
    ft = theory_max_force(g, exp, angle, fixed_timing=True)
    assert math.isfinite(ft) and ft > 0
    assert not run_push(g, exp, 0.98 * ft, angle, preview=1, fixed_timing=True, stop_when_recovered=True).fell
    assert run_push(g, exp, 1.02 * ft, angle, preview=1, fixed_timing=True).fell


def test_bisection_finds_the_boundary_coarsely(setup):
    g, exp = setup
    ft = theory_max_force(g, exp, 90.0, fixed_timing=True)
    fs = sim_max_force(g, exp, 90.0, preview=1, fixed_timing=True, tol=0.02 * ft, f_start=1.1 * ft)
    assert abs(fs - ft) <= 0.03 * ft


def test_theory_is_larger_with_optimized_timing(setup):
    g, exp = setup
    for a in (0.0, 90.0, 180.0, 270.0):
        assert theory_max_force(g, exp, a, False) > theory_max_force(g, exp, a, True)


def test_huge_push_falls_and_is_reported(setup):
    g, exp = setup
    res = run_push(g, exp, 5000.0, 90.0, duration=4.0)
    s = summarize(res, exp)
    assert not s["survived"] and s["t_fell"] is not None and s["t_fell"] < 3.0
    assert s["recovery_time"] is None
    assert np.all(np.isfinite(res.xi))
