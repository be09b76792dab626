"""Sensor and actuator realism (bruce.sim.realism) and its hooks in the MuJoCo driver."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from bruce.config import config_dir
from bruce.errors import ConfigError
from bruce.sim.driver import MujocoDriver
from bruce.sim.realism import Delay, Realism, load_realism, parse_realism
from bruce.sim.settings import load_sim_settings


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
