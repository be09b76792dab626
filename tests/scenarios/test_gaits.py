"""Dynamic gaits (issue 10): gait sets, the flight-phase plumbing, and the gaits in MuJoCo (inline runner,
deterministic). What the closing note reports as not working is not asserted here (see docs/dev/issue-10.md)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.dcm.params import load_gait, load_gait_table
from bruce.control.gaits import GAIT_NAMES, gait_id, gait_name, load_style, parse_style, style_table
from bruce.control.walking import WalkingController, WalkingOutput
from bruce.control.walking_params import load_walking_params
from bruce.enums import Phase
from bruce.errors import ConfigError
from bruce.shm.schemas import PLAN
from bruce.sim.metrics import Metrics
from bruce.sim.scenario import parse_push, scenario, with_overrides
from bruce.threads.records import plan_to_references, walking_to_plan
from bruce.threads.simrun import run_inline_scenario


# ---------------------------------------------------------------------------------------------------- gait sets
def test_gait_sets_load_and_ids_round_trip():
    for n in GAIT_NAMES:
        g = load_gait(f"bruce.{n}")
        s = load_style(f"bruce.{n}")
        assert gait_name(gait_id(n)) == n and gait_id(f"bruce.{n}") == gait_id(n) > 0
        assert (g.T_f_max > 0) == (n in ("run", "hop1", "hop2"))
        assert s.kind == {"hop1": "hop1", "hop2": "hop2"}.get(n, "biped")
    assert gait_id("") == 0 and gait_name(0) == "" and gait_name(99) == ""
    assert load_gait("bruce.dance").d_x > 0                  # the longitudinal clearance of the dance
    assert load_gait("bruce.hop1").d_y == 0.0                 # hopping: one virtual foothold per cycle
    with pytest.raises(ConfigError):
        gait_id("moonwalk")
    walk = style_table(load_gait_table(), "bruce.walk")
    with pytest.raises(ConfigError):
        parse_style({**walk, "kind": "crawl"}, "x")
    with pytest.raises(ConfigError):
        parse_style({**walk, "hop_leg": "x"}, "x")
    with pytest.raises(ConfigError):
        parse_style({**walk, "unknown_key": 1}, "x")
    with pytest.raises(ConfigError, match="missing key 'push_time'"):    # the file is the style's one source
        parse_style({k: v for k, v in walk.items() if k != "push_time"}, "x")
    assert style_table(load_gait_table(), "bruce.hop2")["kind"] == "hop2"   # its own table over hop1's


def test_walk_set_unchanged():
    """The push tests depend on [bruce.walk]: no flight, the vendor's timing."""
    g = load_gait("bruce.walk")
    assert (g.T_s, g.T_s_min, g.T_s_max, g.T_f, g.T_f_max, g.T_g, g.d_y) == (0.24, 0.20, 0.28, 0.0, 0.0, 0.05, 0.13)


def test_controller_from_config_knows_every_gait(robot):
    w = WalkingController.from_config("run", load_walking_params(), a5=robot.kin.a5)
    assert w.gait_name == "run" and w.default_gait == "run"
    assert set(w._gaits) == set(GAIT_NAMES)


# ---------------------------------------------------------------------------------------------------- plumbing
def test_flight_metric_counts_ticks_without_contact():
    m = Metrics(0.365, 45.0, 0.6)
    R, z = np.eye(3), np.zeros(3)
    for k in range(10):
        c = np.zeros(4, bool) if k < 3 else np.array([True, False, False, False])
        m.update(0.002 * k, np.array([0, 0, 0.365]), R, z, z, True, contacts=c)
    assert m.summary()["flight_fraction"] == pytest.approx(0.3)
    assert Metrics(0.365, 45.0, 0.6).summary()["flight_fraction"] == 0.0


def test_plan_record_carries_both_ankles_in_flight():
    """The WBC's flight column tracks both ankles: the plan record must carry a reference for each leg."""
    w = WalkingOutput()
    r = w.refs
    r.phase = int(Phase.FLIGHT)
    r.p_ankle[:] = [[0.1, -0.05, 0.04], [0.2, 0.05, 0.06]]
    r.v_ankle[:] = [[0.3, 0, 0], [0.4, 0, 0]]
    r.foot_yaw[:] = [0.1, -0.1]
    w.stance_leg = 0
    rec = PLAN.zeros()
    walking_to_plan(w, rec)

    class _St:
        p_wa = np.zeros((2, 3))
        R_wf = np.stack([np.eye(3)] * 2)

    ref = plan_to_references(rec, _St(), type(r)())
    assert ref.phase == Phase.FLIGHT
    assert np.allclose(ref.p_ankle, r.p_ankle) and np.allclose(ref.v_ankle, r.v_ankle)
    assert np.allclose(ref.foot_yaw, r.foot_yaw)
    r.phase = int(Phase.RIGHT_STANCE)                         # stance: only the swing leg's row, the other from state
    walking_to_plan(w, rec)
    ref = plan_to_references(rec, _St(), type(r)())
    assert np.allclose(ref.p_ankle[1], r.p_ankle[1]) and np.allclose(ref.p_ankle[0], 0.0)


# ---------------------------------------------------------------------------------------------------- MuJoCo
def _run(robot, name, gait, duration, vx=None, pushes=()):
    sc = with_overrides(scenario(name), duration=duration, vx=vx, gait=gait,
                        pushes=[parse_push(p) for p in pushes])
    drv, s = run_inline_scenario(robot, sc, gait=gait)
    return drv.log.arrays(), s


def test_double_legged_hopping_in_place_with_pushes(robot):
    log, s = _run(robot, "march", "hop2", 10.0, pushes=("3.0:8:90", "6.0:8:0"))
    assert not s["fell"]
    assert all(p["applied"] and p["survived"] for p in s["pushes"])
    assert s["flight_fraction"] > 0.1                          # truly airborne (ground-truth contact forces)
    both = log["contact"].all(axis=1) | ~log["contact"].any(axis=1)
    assert both.mean() > 0.9                                    # the feet touch down and lift off together
    assert abs(s["mean_velocity"][0]) < 0.1 and abs(s["mean_velocity"][1]) < 0.05   # hops in place (it wanders:
    #                                               the 0.1 s flights that make it robust also let it drift, gaits.md)


def test_running_with_pushes_and_flight(robot):
    log, s = _run(robot, "march", "run", 10.0, vx=0.3, pushes=("3.0:8:90", "6.0:8:0"))
    assert not s["fell"]
    assert all(p["applied"] and p["survived"] for p in s["pushes"])
    assert s["mean_velocity"][0] == pytest.approx(0.3, rel=0.25)
    assert s["flight_fraction"] > 0.1                           # truly airborne (ground-truth contact forces)


def test_walk_run_walk_transition_while_moving(robot):
    drv, s = run_inline_scenario(robot, scenario("transition"))
    log = drv.log.arrays()
    assert not s["fell"]
    t, air = log["t"], ~log["contact"].any(axis=1)
    walk1, run, walk2 = (t < 3.0), (t > 3.5) & (t < 7.0), (t > 7.5)
    assert air[run].mean() > 3 * max(air[walk1].mean(), 0.005)  # running has flight phases, walking (almost) none
    assert air[walk2].mean() < 0.01
    assert s["mean_velocity"][0] > 0.2


def test_dance_in_place(robot):
    log, s = _run(robot, "march", "dance", 8.0)
    assert not s["fell"]
    assert abs(s["mean_velocity"][0]) < 0.08 and abs(s["mean_velocity"][1]) < 0.05   # in place (slow drift)
    both = log["contact"].all(axis=1)
    dx = (log["feet"][:, 1, 0] - log["feet"][:, 0, 0])[both]    # left minus right foot, double support
    assert np.abs(dx).mean() > 0.03                              # the feet step ahead of / behind each other (d_x)


def test_sim_cycle_plot_option(cli, tmp_path):
    """``bruce sim --cycle-plot``: a PNG of gait cycles from the second half of the run, its window in the JSON."""
    import json

    png = tmp_path / "cycles.png"
    r = cli("sim", "--scenario", "march", "--gait", "hop2", "--duration", "3", "--runner", "inline", "--json",
            "--cycle-plot", str(png))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    t0, t1 = s["cycle_plot"]["t"]
    assert 1.5 <= t0 < t1 <= 3.0 and png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_default_scenario_of_a_gait():
    """``bruce sim --gait G`` without ``--scenario``: walking runs the demo, every other gait ``march`` (in place or
    at ``--vx``); ``bruce launch`` walks or stands for walking."""
    from argparse import Namespace

    from bruce.threads.simrun import default_scenario

    def ns(**kw):
        return Namespace(**{"scenario": None, "gait": None, "vx": None, "vy": None, "yaw_rate": None, **kw})

    assert default_scenario(ns()) == default_scenario(ns(gait="walk")) == "demo"
    assert default_scenario(ns(gait="hop2")) == default_scenario(ns(gait="bruce.run", vx=0.3)) == "march"
    assert default_scenario(ns(scenario="stand", gait="run")) == "stand"
    assert default_scenario(ns(vx=0.2), moving="walk", still="stand") == "walk"
    assert default_scenario(ns(), moving="walk", still="stand") == "stand"
