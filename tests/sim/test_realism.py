"""Sensor and actuator realism (bruce.sim.realism) and its hooks in the MuJoCo driver."""

from __future__ import annotations

import re
import shutil
from dataclasses import replace

import numpy as np
import pytest

from bruce.config import config_dir, load_toml
from bruce.control.joint_command import MODE_TORQUE
from bruce.errors import ConfigError, UserError
from bruce.model.actuator import actuator_from_joint_torque
from bruce.sim.driver import MujocoDriver
from bruce.sim.realism import (
    Delay,
    Realism,
    clip_motor_torques,
    load_realism,
    motor_torque_max,
    parse_realism,
    plant,
)
from bruce.sim.scenario import scenario, scenario_from_json, scenario_to_json
from bruce.sim.settings import load_sim_settings
from bruce.threads.sim_driver import SimDriverComponent


def test_off_by_default_and_then_the_identity():
    p = load_realism()
    assert not p.enabled
    r = Realism(p)
    a, g, q, dq = np.ones(3), np.full(3, 0.1), np.linspace(-1, 1, 10), np.linspace(-3, 3, 10)
    assert r.imu(a, g, 0.002)[0] is a and r.encoders(q, dq)[1] is dq
    assert r.commands.push("x") == "x" and r.commands.push("y") == "y"
    with pytest.raises(ConfigError):
        parse_realism({"enabled": True})


def test_imu_noise_quantization_and_bias_walk_follow_the_parameters():
    p = load_realism(enabled=True)
    r = Realism(p)
    n, dt = 20000, 0.002
    acc = np.array([0.0, 0.0, 9.81])
    s = np.array([r.imu(acc, np.zeros(3), dt) for _ in range(n)])       # (n, 2, 3)
    a, g = s[:, 0], s[:, 1]
    assert np.allclose(np.round(a / p.accel_lsb) * p.accel_lsb, a)
    assert np.allclose(np.round(g / p.gyro_lsb) * p.gyro_lsb, g)
    # per-sample noise: the datasheet density over the bandwidth, after the firmware's average (std of differences
    # removes the slow bias walk)
    assert np.std(np.diff(a[:, 0])) / np.sqrt(2) == pytest.approx(p.accel_std, rel=0.05)
    assert np.std(np.diff(g[:, 2])) / np.sqrt(2) == pytest.approx(p.gyro_std, rel=0.05)
    assert np.linalg.norm(r.b_gyr) > 0 and np.abs(r.b_gyr).max() < 6 * p.gyro_bias_walk * np.sqrt(n * dt)
    r2 = Realism(p)
    assert np.array_equal(r2.imu(acc, np.zeros(3), dt)[0], s[0, 0])    # seeded


def test_encoders_quantize_and_differentiate_like_the_bear():
    p = load_realism(enabled=True)
    r = Realism(p)
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (4000, 10))
    v = 0.5
    out = [r.encoders(qi, np.full(10, v)) for qi in q]
    qq = np.array([o[0] for o in out])
    dq = np.array([o[1] for o in out])
    assert np.abs(qq - q).max() <= 0.5 * p.encoder_step + 1e-12
    counts = dq * p.encoder_period / p.encoder_step
    assert np.allclose(counts, np.round(counts))                      # whole counts per period
    assert dq.mean() == pytest.approx(v, rel=0.05)                    # unbiased on average, very noisy per sample
    assert p.encoder_step / p.encoder_period > 0.5                    # ~0.77 rad/s per count at 14 bit and 2 kHz


def test_delay_queue():
    d = Delay(1)
    assert [d.push(k) for k in range(4)] == [0, 0, 1, 2]
    d2 = Delay(2)
    assert [d2.push(k) for k in range(5)] == [0, 0, 0, 1, 2]


def test_driver_hooks_when_enabled(robot, tmp_path, monkeypatch):
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    text = (cfg / "sim.toml").read_text()
    (cfg / "sim.toml").write_text(re.sub(r"(\[realism\][^\n]*\n)enabled = false", r"\1enabled = true", text))
    monkeypatch.setenv("BRUCE_CONFIG_DIR", str(cfg))
    drv = MujocoDriver(robot, load_sim_settings())
    assert drv.realism.on
    q, dq, _ = drv.read_joints()
    step = drv.realism.p.encoder_step
    assert np.allclose(np.round(q / step) * step, q)
    a1 = drv.commands.decide(0)
    assert drv.apply(a1) is a1
    a2 = drv.commands.decide(0)
    assert drv.apply(a2) is a1 and drv.action is a1                    # one cycle late
    acc, gyr, _ = drv.read_sense()
    assert not np.array_equal(gyr, drv.data.sensordata[drv._gyr_adr])


def test_motor_limits_clip_each_bear_in_actuator_space(robot):
    lim = motor_torque_max(robot)
    a = robot.actuators
    assert lim == min(a.torque_max, a.torque_constant * a.iq_clamp)
    kappa = np.zeros(10)
    # within every motor's limit: the joint torques are untouched, bit for bit
    tau = np.array([1.0, 4.0, -3.0, 5.0, 2.0, -1.0, -4.0, 3.0, -5.0, -2.0])
    before = tau.copy()
    assert not clip_motor_torques(tau, lim, kappa)
    assert np.array_equal(tau, before)
    # the hip differential: roll 15 and pitch 10 N m ask motor 3 for 12.5 N m, motor 2 for 2.5 N m
    tau = np.zeros(10)
    tau[1:3] = [15.0, 10.0]          # right hip roll, pitch: kappa2 = -7.5 + 5 = -2.5, kappa3 = -7.5 - 5 = -12.5
    tau[8:10] = [9.0, 10.0]          # left knee, ankle: kappa9 = 9 - 10 = -1, kappa10 = 10
    k0 = np.zeros(10)
    actuator_from_joint_torque(tau.copy(), k0)
    assert k0[2] == pytest.approx(-12.5) and abs(k0[1]) < lim
    assert clip_motor_torques(tau, lim, kappa)
    k = np.zeros(10)
    actuator_from_joint_torque(tau.copy(), k)
    assert np.allclose(k, kappa) and np.abs(k).max() <= lim + 1e-12
    assert k[2] == pytest.approx(-lim) and k[1] == pytest.approx(k0[1])   # only the motor over its limit changes
    assert np.allclose(k[[0, 3, 4, 5, 6, 7, 8, 9]], k0[[0, 3, 4, 5, 6, 7, 8, 9]])
    # the knee/ankle linkage: an ankle torque over the limit reaches the knee joint's torque too
    tau = np.zeros(10)
    tau[3:5] = [0.0, 12.0]           # right knee 0, ankle 12: kappa4 = -(0 - 12) = 12, kappa5 = 12
    assert clip_motor_torques(tau, lim, kappa)
    assert tau[4] == pytest.approx(lim) and tau[3] == pytest.approx(0.0)


def test_perturbed_plant_differs_from_the_model_and_is_seeded(robot):
    off = load_realism(switch="off")
    assert plant(robot, off) == (robot, None)
    on = load_realism(switch="on")
    assert on.enabled and on.perturbed_plant
    a, ja = plant(robot, on)
    b, jb = plant(robot, on)
    c, _ = plant(robot, load_realism(switch="on", plant_seed=on.plant_seed + 1))
    assert a.body.mass != robot.body.mass and a.body.mass == b.body.mass != c.body.mass
    assert all(np.array_equal(ja[k], jb[k]) for k in ja)
    assert plant(robot, load_realism(switch="on", perturbed_plant=False)) == (robot, None)
    # the MuJoCo model is the perturbed one (masses, joint friction), the driver's robot the nominal one
    nom = MujocoDriver(robot, load_sim_settings(), realism=off)
    drv = MujocoDriver(robot, load_sim_settings(), realism=on)
    assert drv.robot is robot and drv.plant_robot.body.mass == a.body.mass
    assert not np.allclose(drv.model.body_mass, nom.model.body_mass)
    assert np.array_equal(drv.model.dof_frictionloss[6:16], ja["frictionloss"])
    assert np.array_equal(drv.model.dof_armature[6:16], ja["armature"])
    assert not nom.model.dof_frictionloss.any()


def test_realism_switch_and_its_errors():
    assert load_realism(switch="on").enabled and not load_realism(switch="off").enabled
    with pytest.raises(UserError):
        load_realism(switch="yes")
    d = dict(load_toml("sim")["realism"])
    with pytest.raises(ConfigError):
        parse_realism({**d, "plant_inertia_range": [2.0, 1.0]})
    with pytest.raises(ConfigError):
        parse_realism({**d, "plant_mass_frac": 1.5})


def test_cli_realism_switch_reaches_the_driver_of_any_runner(cli, robot):
    r = cli("sim", "--realism", "maybe", "--runner", "inline")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--realism" in r.stderr
    # bruce sim puts the switch in the scenario's extra: the driver process gets it with the scenario's JSON
    sc = scenario("walk")
    for sw, on in (("on", True), ("off", False)):
        back = scenario_from_json(scenario_to_json(replace(sc, extra={**sc.extra, "realism": sw})))
        assert SimDriverComponent(robot, load_sim_settings(), back).drv.realism.on is on
    assert SimDriverComponent(robot, load_sim_settings(), sc).drv.realism.on is load_realism().enabled


def test_driver_applies_the_motor_limits_in_its_torque_path(robot):
    """A torque command within the per-joint clamp that asks one motor for too much: the applied torques (the driver's
    ``tau_applied``) are the clipped ones, in actuator space, and without realism the per-joint clamp alone."""
    tau = np.zeros(10)
    tau[3:5] = [-10.0, 10.0]          # right knee, ankle: kappa4 = -(tau3 - tau4) = 20 N m, kappa5 = 10 N m
    for sw, lim in (("on", motor_torque_max(robot)), ("off", None)):
        drv = MujocoDriver(robot, load_sim_settings(),
                           realism=load_realism(switch=sw, latency=False, perturbed_plant=False))
        a = drv.commands.decide(0)
        drv.apply(replace(a, damping=False, mode=MODE_TORQUE, tau_ff=tau))
        drv.step()
        k = np.zeros(10)
        actuator_from_joint_torque(drv.tau_applied.copy(), k)
        if lim is None:
            assert np.array_equal(drv.tau_applied, tau) and drv.motor_clipped == 0
        else:
            assert k[3] == pytest.approx(lim) and k[4] == pytest.approx(10.0) and drv.motor_clipped == 4
