"""The arms' position servos in MuJoCo (issue 25): hold, track, limits, and the `arms` blackboard segments."""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np
import pytest

from bruce.model.mjcf import build_mjcf
from bruce.shm import Segment
from bruce.shm.schemas import ARM_JOINTS, ARMS, ARMS_COMMAND, validate_update
from bruce.sim.arm_servos import ArmServos, goals_from_command
from bruce.sim.settings import load_sim_settings
from bruce.threads.sim_driver import SimDriverComponent


@pytest.fixture(scope="module")
def bodies(robot):
    return dataclasses.replace(robot, arms={**robot.arms, "model": "bodies"})


@pytest.fixture
def fixed(bodies):
    """The robot with arm bodies, its base welded to the world (no free joint), servos attached and at rest."""
    xml = build_mjcf(bodies, floor=False).replace('<freejoint name="root"/>', "")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    s = ArmServos.attach(m, bodies)
    assert s is not None
    s.reset(d)
    mujoco.mj_forward(m, d)
    return m, d, s


def _run(m, d, s, seconds):
    for _ in range(int(round(seconds / m.opt.timestep))):
        s.apply(d)
        mujoco.mj_step(m, d)


def test_no_servos_with_lumped_arms(robot):
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot))
    assert ArmServos.attach(m, robot) is None


def test_the_servo_constants_follow_the_dynamixel_gain_and_motor(fixed):
    _m, _d, s = fixed
    # P 800 / 128 PWM units per tick, 885 units = 3.0 N m, 2 pi / 4096 rad per tick
    assert s.stiffness == pytest.approx(3.0 * 800 / 128 / 885 / 0.00153398078, rel=1e-9)
    assert s.damping == pytest.approx(3.0 / (77 * 2 * np.pi / 60), rel=1e-6)


def test_the_servos_hold_the_posture_against_gravity(fixed):
    m, d, s = fixed
    _run(m, d, s, 0.5)
    q, dq, current, tau = s.read(d)
    err = q - s.goal
    assert np.abs(err).max() < 2e-3          # 13.8 N m/rad against <= 0.01 N m of arm weight
    assert np.abs(err).max() > 0             # a P servo sags a little
    assert np.abs(dq).max() < 1e-6
    # at rest the servo torque carries the arm's weight: MuJoCo's gravity torque on the arm joints
    assert tau == pytest.approx(d.qfrc_bias[s.dadr], abs=1e-6)
    assert current == pytest.approx(tau / (3.0 / 2.3), abs=1e-12)


def test_the_servos_track_a_new_posture_within_the_speed_and_torque_limits(fixed):
    m, d, s = fixed
    target = s.goal + np.array([0.6, -0.3, 0.4, 0.6, 0.3, -0.4])
    s.set_goal(target)
    speed = torque = 0.0
    for _ in range(60):                       # 0.3 s
        _run(m, d, s, 0.005)
        _q, dq, _i, tau = s.read(d)
        speed, torque = max(speed, np.abs(dq).max()), max(torque, np.abs(s.tau_drive).max())
    assert np.abs(s.read(d)[0] - target).max() < 0.01
    assert speed < 1.1 * 8.063                # about the no-load speed (gravity adds a little)
    assert torque <= 3.0 + 1e-12              # the drive torque saturates at the stall torque
    s.set_goal(s.goal + np.array([3.0, 0, 0, 0, 0, 0]))   # beyond the limit: clamped to +pi
    assert s.goal[0] == pytest.approx(np.pi)
    before = s.goal.copy()
    s.set_goal(np.full(6, np.nan))
    assert np.array_equal(s.goal, before)


def test_goals_come_from_an_active_valid_command_else_the_held_posture(bodies):
    hold = np.arange(6.0) * 0.1
    assert goals_from_command(None, hold) is hold
    rec = validate_update(ARMS_COMMAND, {"r_elbow": 0.8, "l_shoulder_pitch": -0.4})
    assert goals_from_command(rec, hold) is hold                 # active 0
    rec = validate_update(ARMS_COMMAND, {"active": 1}, rec)
    assert goals_from_command(rec, hold).tolist() == [0.0, 0.0, 0.8, -0.4, 0.0, 0.0]
    rec["r_elbow"] = np.nan                                       # written around the validator
    assert goals_from_command(rec, hold) is hold


def test_the_sim_driver_publishes_the_arm_state_and_follows_the_arms_command(bodies):
    comp = SimDriverComponent(bodies, load_sim_settings(), None)
    assert "arms" in comp.outputs
    out = comp.start()
    a = out["arms"]
    hold = np.asarray(bodies.arms["hold"])
    assert np.abs(a["q"] - hold).max() < 1e-12 and a["torque_on"] == 1
    cmd = validate_update(ARMS_COMMAND, {"active": 1, **dict(zip(ARM_JOINTS, hold + 0.3))})
    inputs = {"command_joints": None, "state": None, "plan": None, "arms_command": cmd}
    t_ns = 0
    for k in range(1, 101):                                       # 0.2 s (legs damped: the robot sags, arms track)
        t_ns = int(round(comp.t * 1e9))
        out = comp.step(k, comp.t, inputs, written_ns={"command_joints": 0}, now_ns=t_ns)
    a = out["arms"]
    assert np.array_equal(a["q_goal"], np.clip(hold + 0.3, comp.drv.arms.lower, comp.drv.arms.upper))
    assert np.abs(a["q"] - a["q_goal"]).max() < 0.03
    assert a["tick"] == 100
    # the record through a real blackboard segment
    ns = f"armstest{os.getpid()}"
    seg = Segment.create("arms", ARMS, namespace=ns)
    try:
        seg.write(a, t_ns=t_ns)
        reader = Segment.attach("arms", ARMS, namespace=ns)
        rec, seq, _ = reader.read()
        reader.close()
        assert seq > 0 and np.array_equal(rec["q"], a["q"]) and np.array_equal(rec["current"], a["current"])
    finally:
        seg.close(unlink=True)


def test_the_sim_driver_swings_the_arms_from_the_plan_and_goes_limp_on_the_verdict(bodies):
    from bruce.control.arm_swing import ArmSwing, load_arm_behaviour
    from bruce.shm.schemas import PLAN

    comp = SimDriverComponent(bodies, load_sim_settings(), None)
    comp.start()
    swing = dataclasses.replace(load_arm_behaviour().swing, enabled=True, rate_limit_rad_s=1e3)
    comp.arm_swing = ArmSwing(swing, comp.drv.arms.arms)
    plan = PLAN.zeros()
    plan["stance_leg"], plan["p_w_stance"][:2], plan["p_w_swing_ref"][:2] = 1, (0.0, 0.08), (0.03, -0.08)
    inputs = {"command_joints": None, "state": None, "plan": plan}
    hold = comp.drv.arms.arms.hold
    out = comp.step(1, comp.t, inputs, written_ns={"command_joints": 0}, now_ns=int(round(comp.t * 1e9)))
    off = out["arms"]["q_goal"] - hold
    assert off[0] == pytest.approx(-swing.gain_rad_per_m * 0.03) and off[3] == pytest.approx(off[0])   # right arm back
    assert out["arms"]["torque_on"] == 1 and not comp.arms_summary()["safe"]
    for k in range(2, 12):                                  # the verdict (a fall, damp, e-stop): torque off, latched
        out = comp.step(k, comp.t, inputs, written_ns={"command_joints": 0}, now_ns=int(round(comp.t * 1e9)),
                        force_damping=k < 4)
    assert out["arms"]["torque_on"] == 0 and not comp.drv.data.ctrl[comp.drv.arms.aid].any()
    assert comp.arms_summary()["safe"] and comp.arms_summary()["swing_max_rad"] == pytest.approx(abs(off[0]))


def test_the_run_summary_reports_the_arm_tracking_error_only_with_arm_bodies(robot, bodies):
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.simrun import run_inline_scenario

    assert SimDriverComponent(robot, load_sim_settings(), None).arms_summary() is None   # lumped: no "arms" key
    drv, s = run_inline_scenario(bodies, with_overrides(scenario("stand"), duration=1.0))
    assert not s["fell"]
    err = s["arms"]["max_tracking_error_rad"]
    assert 0 < err < 0.05 and err == drv.arm_tracking_max


def test_the_hil_physics_holds_the_arms_too(bodies):
    from bruce.hw.hil import MujocoHil

    hil = MujocoHil(bodies)
    hil.advance(0.2)
    q = hil.sim.arms.read(hil.sim.data)[0]
    assert np.abs(q - hil.sim.arms.goal).max() < 0.01


def test_an_operator_moves_the_simulated_arms_with_shm_set(tmp_path):
    """`bruce launch sim` (operator-driven, arm bodies): the supervisor creates `arms_command`, `bruce shm set
    arms_command active=1 r_elbow=1.2` reaches the driver's servos, and `arms` shows the elbow there."""
    import shutil
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from bruce.config import config_dir

    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    text = (cfg / "robot.toml").read_text()
    (cfg / "robot.toml").write_text(text.replace('\nmodel = "lumped"', '\nmodel = "bodies"', 1))
    env = {**os.environ, "BRUCE_CONFIG_DIR": str(cfg)}
    bruce = shutil.which("bruce") or str(Path(sys.executable).parent / "bruce")
    ns = f"armsop{os.getpid()}"
    p = subprocess.Popen([bruce, "launch", "sim", "--runner", "lockstep", "--robot", ns], env=env,
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        end = time.monotonic() + 300                     # hang guards only
        line = ""
        while "stack running" not in line and time.monotonic() < end:
            line = p.stderr.readline()
            assert line or p.poll() is None, "launch exited before the stack ran"
        r = subprocess.run([bruce, "shm", "set", "arms_command", "active=1", "r_elbow=1.2", "--robot", ns],
                           env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        seg = Segment.attach("arms", ARMS, namespace=ns)
        try:
            rec = seg.read()[0]
            while not (rec["q_goal"][2] == 1.2 and abs(rec["q"][2] - 1.2) < 0.01) and time.monotonic() < end:
                time.sleep(0.05)
                rec = seg.read()[0]
        finally:
            seg.close()
        assert rec["q_goal"][2] == 1.2 and abs(rec["q"][2] - 1.2) < 0.01, rec
        assert rec["q_goal"][5] == pytest.approx(-0.5)   # the others stay at the held posture
    finally:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(timeout=120)
    assert [f for f in os.listdir("/dev/shm") if f.startswith(f"bruce.{ns}.")] == []
