"""The figure data of dissertation figs. 2.8, 3.3, 3.4 and 3.5 (``bruce.analysis.dissertation_figs``): the physics the
text states, computed by the planner's and the gait's own functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.analysis.dissertation_figs import (bx_grid, lateral_sway, nominal_walk, openloop_summary, openloop_walk,
                                              round_floats, viability_picture)
from bruce.control.dcm.nominal import nominal_gait
from bruce.control.dcm.params import load_gait

OMEGA_03 = math.sqrt(9.81 / 0.3)


def test_bx_grows_with_vx_falls_with_ts_and_hardly_depends_on_tf():
    g = load_gait("rom")
    ts = np.linspace(g.T_s_min, g.T_s_max, 7)
    tf = np.linspace(g.T_f_min, g.T_f_max, 5)
    slow, fast = bx_grid(g.omega, ts, tf, 0.25), bx_grid(g.omega, ts, tf, 0.75)
    assert slow.shape == (5, 7)
    assert np.all(fast > slow) and np.allclose(fast / slow, 3.0)      # (3.58) is linear in v_x
    assert np.all(np.diff(slow[0]) < 0)                                # "b_x increases ... as T_s decreases"
    assert np.max(np.abs(slow / slow[0] - 1.0)) < 0.1                  # "T_f does not play an important role"
    assert abs(g.omega - 3.50) < 0.01                                  # the figure's omega with c_z 0.8 m


def test_nominal_walk_is_periodic_and_sways_more_with_longer_stance():
    sways = []
    for T_s in (0.2, 0.3, 0.4, 0.5):
        w = nominal_walk(OMEGA_03, T_s, 0.0, 0.1, 0.0, 0.1, 2.0)
        nom = nominal_gait(OMEGA_03, T_s, 0.0, 0.1, 0.0, 0.1)
        for b, leg in zip(w["b_touchdown"], w["legs"][1:]):           # every touchdown lands on the nominal offset
            assert np.allclose(b, nom.b[leg], atol=1e-9)
        assert np.allclose(np.diff(w["feet"][:, 0]), 0.1 * T_s)        # step length = v_x T
        assert np.allclose(np.abs(np.diff(w["feet"][:, 1])), 0.1)      # step width
        sways.append(lateral_sway(w))
    assert all(a < b for a, b in zip(sways, sways[1:]))                # "the CoM swings more as T_s increases"


def test_openloop_pattern_from_rest_to_rest_with_the_commanded_turn():
    n, T_s, T_d = 8, 0.3, 0.1
    pat, t, x = openloop_walk(0.1, 0.1, OMEGA_03, 0.1, T_s, T_d, n)
    s = openloop_summary(pat, t, x)
    assert s["steps"] == n + 1
    assert s["final_body"][2] == pytest.approx(n * 0.1 * (T_s + T_d))
    assert np.allclose(x[0], [0, 0, 0, 0]) and np.allclose(x[-1, 2:], 0, atol=1e-9)
    assert np.allclose(x[-1, :2], pat.body[-1, :2], atol=1e-6)
    assert np.allclose(np.linalg.norm(pat.foot_l - pat.foot_r, axis=1), 0.1)
    assert 0.05 < s["mean_com_speed"] < 0.2


def test_nominal_touchdown_dcm_lies_in_the_viability_kernel():
    g = load_gait("rom")
    opt, fixed = viability_picture(g, (0.3, 0.0)), viability_picture(g, (0.3, 0.0), fixed_timing=True)
    for pic in (opt, fixed):
        assert pic["viable"]
        (rlo, rhi), (klo, khi) = pic["region"], pic["kernel"]
        assert np.all(klo < rlo) and np.all(khi > rhi)                 # kernel = region + DCM offset limits
        assert np.all(pic["p1"] >= rlo) and np.all(pic["p1"] <= rhi)
    # a shorter minimum stance gives larger offset limits: the optimized-timing kernel contains the fixed one
    assert np.all(opt["kernel"][0] <= fixed["kernel"][0]) and np.all(opt["kernel"][1] >= fixed["kernel"][1])
    fast = viability_picture(g, (3.0, 0.0), fixed_timing=True)         # 3 m/s: beyond the step limits
    assert not fast["viable"]


def test_json_helper_rounds_and_drops_non_finite():
    assert round_floats({"a": np.array([1.0, math.inf]), "b": (np.float64(0.1234567891), np.bool_(True))}) == \
        {"a": [1.0, None], "b": [0.123457, True]}
