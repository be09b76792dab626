"""Over-temperature / under-voltage (derate, then damp) and the bring-up torque scale of the hardware driver (#19).

The driver runs on a minimal actuator backend written here (readings chosen by the test, commands recorded): the
power rules are about what the driver does with the temperature and voltage readings, not about the bus."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from bruce.control.joint_command import JointCommand
from bruce.enums import CommandMode
from bruce.hw.backend import ActuatorCommand, ActuatorMeasurement
from bruce.hw.driver import DriverState, HardwareDriver
from bruce.hw.health import PowerGuard, PowerState, health_record
from bruce.hw.settings import load_hardware

S = replace(load_hardware().health, confirm_cycles=3)


def test_power_guard_derates_then_damps_and_needs_confirmation():
    g = PowerGuard(S)
    t = np.full(10, 40.0)
    assert g.update(t, 16.0) == PowerState.OK and g.scale == 1.0
    t[3] = 72.0  # one knee hot: derate after 3 cycles, not before
    assert [g.update(t, 16.0) for _ in range(3)] == [PowerState.OK, PowerState.OK, PowerState.DERATED]
    assert g.scale == S.derate_scale and "72.0 degC" in g.reason
    t[3] = 68.0  # inside the hysteresis band: stays derated
    assert all(g.update(t, 16.0) == PowerState.DERATED for _ in range(5))
    t[3] = 60.0
    assert [g.update(t, 16.0) for _ in range(3)][-1] == PowerState.OK and g.scale == 1.0
    assert g.update(t, 13.0) == PowerState.OK  # one low reading is no fault
    for _ in range(2):
        g.update(t, 13.0)
    assert g.state == PowerState.DAMPED and "13.00 V" in g.damp_reason
    assert g.update(t, 16.0) == PowerState.DAMPED  # latched
    g2 = PowerGuard(S)
    assert all(g2.update(np.full(10, np.nan), float("nan")) == PowerState.OK for _ in range(10))  # not read yet


def test_bringup_scale():
    g = PowerGuard(S, bringup=True)
    assert g.scale == pytest.approx(S.bringup_torque_scale)


class Backend:
    """Ten actuators at rest; temperature and voltage set by the test; the last command kept."""

    n = 10
    names = tuple(f"m{k}" for k in range(10))

    def __init__(self) -> None:
        self.temperature = np.full(10, 40.0)
        self.voltage = np.full(10, 16.0)
        self.last: ActuatorCommand | None = None
        self.damped = False

    def start(self):
        return {}

    def enable(self):
        pass

    def damp(self):
        self.damped = True

    def disable(self):
        pass

    def close(self):
        pass

    def health(self):
        return {}

    def cycle(self, cmd: ActuatorCommand) -> ActuatorMeasurement:
        self.last = cmd
        z = np.zeros(10)
        return ActuatorMeasurement(z, z.copy(), z.copy(), np.ones(10, bool), np.full(10, 0x80, np.uint8),
                                   time.monotonic_ns())


def driver(robot, bringup=False):
    hw = load_hardware().with_(health={"confirm_cycles": 3})
    d = HardwareDriver(robot, hw, Backend(), None, bringup=bringup)
    d.start(skip_ramp=True)
    return d


def torque_cmd(tau):
    z = np.zeros(10)
    return JointCommand(int(CommandMode.TORQUE), np.full(10, tau), z, z, z, z)


def test_bringup_scales_the_torque_limit(robot):
    full = driver(robot)
    bring = driver(robot, bringup=True)
    tau_max = robot.actuators.torque_max
    for d in (full, bring):
        for _ in range(3):
            d.step(torque_cmd(100.0), time.monotonic_ns())
        assert d.state == DriverState.RUN
    assert np.max(np.abs(full.tau_cmd)) == pytest.approx(tau_max)
    assert np.max(np.abs(bring.tau_cmd)) == pytest.approx(0.2 * tau_max)
    assert health_record(bring)["bringup"] == 1 and health_record(bring)["torque_scale"] == pytest.approx(0.2)


def test_over_temperature_derates_then_damps_the_driver(robot):
    d = driver(robot)
    tau_max = robot.actuators.torque_max
    d.act.temperature[4] = 75.0
    for _ in range(5):
        d.step(torque_cmd(100.0), time.monotonic_ns())
    assert d.power.state == PowerState.DERATED and d.state == DriverState.RUN
    d.step(torque_cmd(100.0), time.monotonic_ns())
    assert np.max(np.abs(d.tau_cmd)) == pytest.approx(0.5 * tau_max)
    d.act.temperature[4] = 85.0
    for _ in range(5):
        d.step(torque_cmd(100.0), time.monotonic_ns())
    assert d.state == DriverState.DAMPED and d.act.damped and "85.0 degC" in d.reason
    rec = health_record(d)
    assert rec["power_state"] == 2 and b"85.0" in rec["power_reason"]


def test_under_voltage_damps_the_driver(robot):
    d = driver(robot)
    d.act.voltage[:] = 12.0
    for _ in range(5):
        d.step(torque_cmd(1.0), time.monotonic_ns())
    assert d.state == DriverState.DAMPED and "12.00 V" in d.reason
