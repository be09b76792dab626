"""Floating-base variant: standing on both feet in MuJoCo, contact forces projected out (bruce.sysid.standing)."""

from __future__ import annotations

import dataclasses

import numpy as np

from bruce.config import load_toml
from bruce.sysid.fit import FitSettings, fit_record
from bruce.sysid.perturb import perturb_robot
from bruce.sysid.standing import StandSettings, simulate_standing, torso_offsets


def test_torso_motion_starts_and_ends_at_rest():
    s = StandSettings.from_dict({})
    t = np.arange(0, 4.0, 0.001)
    off = torso_offsets(s, t, s.freq_excitation)
    assert np.abs(off[0]).max() == 0 and np.abs(off[-1]).max() < 1e-12
    assert np.abs(off).max() > 0.5 * s.amplitude.min()


def test_standing_identification_recovers_total_mass(robot):
    s = dataclasses.replace(StandSettings.from_dict(load_toml("sysid")["standing"]), excitation_s=4.0,
                            validation_s=3.0, settle_s=0.5, ramp_s=0.5)
    truth = perturb_robot(robot, 2)
    rec = simulate_standing(truth, robot, s)
    assert np.abs(rec["q"] - rec["q_des"]).max() < 0.1  # stood and tracked
    res = fit_record(robot, rec, FitSettings(reg_weight=1e-8))
    rep = res.report
    assert rep["mode"] == "standing" and "body" in res.bodies
    assert rep["physically_consistent"]
    assert rep["rms_reduction"] >= 5
    assert rep["fitted_mass_sum_rel_err"] < 0.01 < rep["fitted_mass_sum_rel_err_nominal"]
