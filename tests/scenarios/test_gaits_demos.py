"""Chapter 2 kinematic demos (issue 10): seesaw balancing and open-loop LIP walking in MuJoCo (inline runner)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.openloop import OpenLoopWalker, load_openloop_params
from bruce.control.seesaw import SeesawBalancer, load_seesaw_gains
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.threads.demos import make_demo_components
from bruce.threads.inline import run_inline
from bruce.threads.sim_driver import SimDriverComponent, seesaw_profile
from bruce.threads.simrun import run_inline_scenario


def test_seesaw_profile():
    p = {"amp_deg": 10.0, "freq_hz": 0.5, "t0": 1.0, "ramp": 1.0}
    assert seesaw_profile(p, 0.5) == 0.0
    assert seesaw_profile(p, 3.5) == pytest.approx(np.deg2rad(10.0))         # sin(5 pi/2), ramp done
    assert seesaw_profile(p, 1.5) == pytest.approx(0.5 * np.deg2rad(10.0))   # half ramp at the crest
    assert max(abs(seesaw_profile(p, t)) for t in np.arange(0, 10, 0.01)) <= np.deg2rad(10.0) + 1e-12


def test_seesaw_balancer_holds_pose_when_level(robot):
    q = np.r_[robot.joints.stand, robot.joints.stand]
    b = SeesawBalancer(robot, load_seesaw_gains())
    b.reset(q, np.eye(3))
    assert np.allclose(b.step(0.002, np.eye(3), np.zeros(3)), q, atol=1e-9)
    # a torso pitched forward makes the board estimate (and the feet) rotate the other way than the printed sign
    from bruce.control.rotations import rot_y
    for _ in range(50):
        b.step(0.002, rot_y(0.05), np.zeros(3))
    assert b.seesaw_angle() > 0.0 and b.ik_failures == 0


def test_openloop_pattern_references(robot):
    w = OpenLoopWalker(robot, load_openloop_params())
    q = np.r_[robot.joints.stand, robot.joints.stand]
    w.reset(0.0, q)
    q0, _ = w.step(0.0)
    assert np.allclose(q0, q, atol=1e-3)                 # starts from the standing pose (CoM 0.1 mm off-centre)
    c, yaw, feet, _ = w.references(w.duration)
    assert yaw == pytest.approx(w.pattern.body[-1, 2])
    assert np.allclose(c, w.pattern.body[-1, :2], atol=1e-6)                  # ends at rest on the last reference
    assert np.all(feet[:, 2] == 0.0)


def test_seesaw_demo_keeps_torso_upright(robot):
    sc = with_overrides(scenario("seesaw"), duration=6.0)
    drv = SimDriverComponent(robot, load_sim_settings(), sc)
    comps = make_demo_components("seesaw", robot)
    tilt, board, est = [], [], []

    def on_tick(k, bb):
        R = drv.drv.base_pose()[1]
        tilt.append(np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))))
        board.append(np.degrees(drv.drv.seesaw_target))
        est.append(np.degrees(comps[1].bal.seesaw_angle()))
        return False

    run_inline(drv, comps, int(sc.duration * 500), on_tick)
    tilt, board = np.array(tilt), np.array(board)
    assert np.abs(board).max() == pytest.approx(10.0, abs=0.05)             # the board really tilts +-10 deg
    assert not drv.metrics.fell
    assert tilt[500:].max() < 2.0               # issue 10: within 2 deg (measured 1.75 deg max, 10 s)
    assert np.sqrt(np.mean(tilt[500:] ** 2)) < 1.5
    assert np.corrcoef(board[1000:], np.array(est)[1000:])[0, 1] > 0.9        # the IMU-based estimate follows it


def test_openloop_demo_walks_and_turns(robot):
    drv, s = run_inline_scenario(robot, scenario("openloop"))
    assert not s["fell"] and s["max_tilt_deg"] < 8.0
    R = drv.drv.base_pose()[1]
    assert s["distance_m"] > 0.5                               # pattern: 0.77 m along an arc
    assert np.arctan2(R[1, 0], R[0, 0]) > 0.4                  # turned left (pattern: 0.8 rad)
