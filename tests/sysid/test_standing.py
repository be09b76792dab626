"""Floating-base variant: standing on both feet in MuJoCo, contact forces projected out (bruce.sysid.standing)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.errors import UserError
from bruce.sysid.excitation import random_trajectory
from bruce.sysid.fit import fit_record, fit_records
from bruce.sysid.perturb import perturb_robot
from bruce.sysid.standing import simulate_standing, torso_offsets
from bruce.sysid.settings import load_sysid_settings


def test_torso_motion_starts_and_ends_at_rest():
    s = load_sysid_settings().standing
    t = np.arange(0, 4.0, 0.001)
    off = torso_offsets(s, t, s.freq_excitation)
    assert np.abs(off[0]).max() == 0 and np.abs(off[-1]).max() < 1e-12
    assert np.abs(off).max() > 0.5 * s.amplitude.min()


@pytest.fixture(scope="module")
def standing_record(robot):
    s = dataclasses.replace(load_sysid_settings().standing, excitation_s=4.0,
                            validation_s=3.0, settle_s=0.5, ramp_s=0.5)
    return simulate_standing(perturb_robot(robot, 2), robot, s)


def test_standing_identification_recovers_total_mass(robot, standing_record):
    rec = standing_record
    assert np.abs(rec["q"] - rec["q_des"]).max() < 0.1  # stood and tracked
    res = fit_record(robot, rec, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8))
    rep = res.report
    assert rep["mode"] == "standing" and "body" in res.bodies
    assert rep["physically_consistent"]
    assert rep["rms_reduction"] >= 5
    assert rep["fitted_mass_sum_rel_err"] < 0.01 < rep["fitted_mass_sum_rel_err_nominal"]


def test_hung_plus_standing_combined(robot, standing_record):
    """Hung without a load cell (legs) + standing (torso, total mass) in one fit."""
    from bruce.sysid.run import simulate

    es = dataclasses.replace(load_sysid_settings().excitation, f0=0.5)
    exc, val = random_trajectory(robot, es, seed=5, f0=0.5), random_trajectory(robot, es, seed=6, f0=0.4)
    rs = dataclasses.replace(load_sysid_settings().run, kp=np.array([30.0, 30, 30, 30, 10]),
                 kd=np.array([0.6, 0.6, 0.6, 0.4, 0.15]), ramp_s=0.5, excitation_periods=1)
    hung = simulate(perturb_robot(robot, 2), robot, exc, val, rs)
    del hung["wrench"]
    s = dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8)
    res = fit_records(robot, [hung, standing_record], s)
    rep = res.report
    assert "body" in res.bodies and rep["physically_consistent"]
    assert rep["rms_reduction"] >= 5
    assert rep["fitted_mass_sum_rel_err"] < 0.01 < rep["fitted_mass_sum_rel_err_nominal"]
    other = simulate(perturb_robot(robot, 3), robot, exc, None, rs)
    with pytest.raises(UserError):
        fit_records(robot, [other, standing_record], s)
