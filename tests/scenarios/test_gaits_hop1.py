"""Single-legged hopping (gait ``hop1``, issue 10): the per-gait WBC tables it needs and the gait in MuJoCo (inline
runner, deterministic). Only what works is asserted; what does not is in docs/dev/issue-10-hop1.md."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from bruce.config import load_toml
from bruce.enums import Phase
from bruce.control.dcm.params import load_gait
from bruce.control.gaits import gait_id, load_style
from bruce.control.wbc.params import ROWS, load_wbc_params, parse_wbc_params
from bruce.errors import ConfigError
from bruce.sim.scenario import CommandStep, Scenario, parse_push, scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario

FLIGHT, RIGHT = int(Phase.FLIGHT), int(Phase.RIGHT_STANCE)


# ---------------------------------------------------------------------------------------------------- configuration
def test_gait_wbc_tables_override_only_named_keys():
    p = load_wbc_params()
    assert set(p.gait_phases) == {gait_id(g) for g in ("run", "hop1", "hop2")}  # opt-in: walk and dance have none
    for g in ("walk", "dance"):
        for ph in p.phases:
            assert p.table(gait_id(g), ph) is p.phases[ph]          # the common tables, unchanged
    fl, common = p.table(gait_id("hop1"), FLIGHT), p.phases[FLIGHT]
    assert fl is not common
    r = ROWS["swing_pos_r"]
    assert np.all(fl.w[r] > common.w[r]) and np.all(fl.kp[r] > common.kp[r])   # tight hop-foot tracking
    t = ROWS["torso"]
    assert np.array_equal(fl.kp[t], common.kp[t]) and np.array_equal(fl.kd[t], common.kd[t])  # keys not named: kept
    st = p.table(gait_id("hop1"), RIGHT)
    a = ROWS["angular_momentum"]
    assert st.w[a][0] > p.phases[RIGHT].w[a][0]                    # hop1 stance damps roll/pitch momentum
    assert np.array_equal(st.fz_max, p.phases[RIGHT].fz_max)        # contact bounds follow the phase
    assert p.table(gait_id("hop1"), int(Phase.LEFT_STANCE)) is p.phases[int(Phase.LEFT_STANCE)]


def test_gait_wbc_tables_reject_unknown_phases_and_tasks():
    d = load_toml("wbc")
    bad = copy.deepcopy(d)
    bad["gait"] = {"hop1": {"phase": {"hover": {}}}}
    with pytest.raises(ConfigError):
        parse_wbc_params(bad)
    bad["gait"] = {"hop1": {"phase": {"flight": {"tail": {"w": [1.0, 1.0, 1.0]}}}}}
    with pytest.raises(ConfigError):
        parse_wbc_params(bad)
    bad["gait"] = {"moonwalk": {"phase": {"flight": {}}}}
    with pytest.raises(ConfigError):
        parse_wbc_params(bad)
    d.pop("gait", None)
    assert parse_wbc_params(d).gait_phases == {}


def test_hop1_style_and_hop2_keeps_its_values():
    s = load_style("bruce.hop1")
    assert s.kind == "hop1" and s.flight_relative and s.calib_from_velocity and s.min_open_time > 0
    assert s.hop_leg == "r"                       # the [gait.hop1.phase.*] WBC tables are written for the right leg
    w = load_style("bruce.walk")
    assert w.min_open_time == 0.0 and not w.flight_relative   # off in walking
    g = load_gait("bruce.hop1")
    assert g.T_f >= 0.08 and g.T_g == 0.05
    h2 = load_gait("bruce.hop2")                   # hop2 inherits hop1's timing, keeps its own limits and swing
    assert (h2.T_f, h2.T_g, h2.com_height) == (g.T_f, g.T_g, g.com_height)
    assert (h2.L_x, h2.L_y_left, h2.swing_apex, h2.swing_t_apex) == ((-0.2, 0.2), (-0.08, 0.08), 0.02, 0.03)
    assert not load_style("bruce.hop2").flight_relative


# ---------------------------------------------------------------------------------------------------- MuJoCo
def _run(robot, duration, vx=None, pushes=()):
    sc = with_overrides(scenario("march"), duration=duration, vx=vx, gait="hop1",
                        pushes=[parse_push(p) for p in pushes])
    drv, s = run_inline_scenario(robot, sc, gait="hop1")
    return drv.log.arrays(), s


def _hops_on_one_leg(log):
    t, c = log["t"], log["contact"].astype(bool)
    hop = t > 1.5                                    # after the CoM shift and the first hops
    assert c[hop, 1].mean() < 0.02                   # the held (left) foot stays up
    air = ~c[hop].any(axis=1)
    lifts = np.count_nonzero(air[1:] & ~air[:-1])
    assert lifts > 0.8 * (t[-1] - 1.5) / 0.35        # a flight every cycle (~0.3 s)


def test_single_legged_hopping_in_place_with_pushes(robot):
    log, s = _run(robot, 10.0, pushes=("3.0:8:90", "6.0:8:0"))
    assert not s["fell"]
    assert all(p["applied"] and p["survived"] for p in s["pushes"])
    assert s["flight_fraction"] > 0.1                # ground-truth contact forces
    _hops_on_one_leg(log)


def test_single_legged_hopping_in_place(robot):
    log, s = _run(robot, 10.0)
    assert not s["fell"] and s["flight_fraction"] > 0.1
    assert np.hypot(*s["mean_velocity"][:2]) < 0.06
    _hops_on_one_leg(log)


def test_single_legged_hopping_forward(robot):
    log, s = _run(robot, 10.0, vx=0.1)
    assert not s["fell"] and s["flight_fraction"] > 0.1
    assert 0.04 < s["mean_velocity"][0] < 0.15 and abs(s["mean_velocity"][1]) < 0.05
    _hops_on_one_leg(log)


def test_single_legged_hopping_forward_with_pushes(robot):
    log, s = _run(robot, 10.0, vx=0.1, pushes=("3.0:8:90", "6.0:8:0"))
    assert not s["fell"]
    assert all(p["applied"] and p["survived"] for p in s["pushes"])
    assert s["flight_fraction"] > 0.1
    _hops_on_one_leg(log)


def test_walk_hop1_walk_switch_in_place(robot):
    """To and from hop1 through a stop: the held foot comes down (the last hop lands on both feet), then walking
    resumes."""
    sc = Scenario("walk-hop1-walk", 10.0, (CommandStep(0.0, True, 0.0, gait="walk"),
                                            CommandStep(2.0, True, 0.0, gait="hop1"),
                                            CommandStep(6.0, True, 0.0, gait="walk")), description="test")
    drv, s = run_inline_scenario(robot, sc)
    log = drv.log.arrays()
    assert not s["fell"]
    t, c = log["t"], log["contact"].astype(bool)
    air = ~c.any(axis=1)
    walk1, hop, walk2 = (t < 2.0), (t > 3.5) & (t < 6.0), (t > 7.5)
    assert air[hop].mean() > 0.1 and c[hop, 1].mean() < 0.02     # hopping on the right leg
    assert air[walk2].mean() < 0.01 and 0.2 < c[walk2, 1].mean() < 0.9   # walking again: the left foot steps
