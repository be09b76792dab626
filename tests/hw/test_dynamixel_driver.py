"""The arm driver (dynamixel-sdk underneath) against the emulated servos on a pty: start-up, goals tracked,
hardware errors acted on, silent servos, bounded calls. Behaviour only; margins are generous (a loaded machine,
the emulator in this process) and the number of deadline expiries is asserted, never a duration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.hw import dynamixel_protocol as dp
from bruce.hw.backend import HardwareError
from bruce.hw.dynamixel_driver import DynamixelArms, load_dynamixel
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.faults import Faults
from bruce.hw.pty_device import PtyDevice


@pytest.fixture(scope="module")
def cfg():
    return dataclasses.replace(load_dynamixel(), timeout_margin_s=0.05)


def run(arms, q, n):
    for _ in range(n):
        m = arms.cycle(q)
    return m


def test_start_config_and_tracking(cfg):
    with DynamixelChainEmulator(cfg.ids) as emu:
        emu.servo(13)._set("return_delay_time", 250)  # as shipped
        arms = DynamixelArms(cfg, emu.port)
        rep = arms.start()
        assert rep["ids"] == list(cfg.ids) and rep["config_verified"]
        assert all(emu.servo(i).get("return_delay_time") == cfg.return_delay_time for i in cfg.ids)
        arms.enable()
        goal = np.array([0.3, 0.2, -0.5, -0.3, -0.2, 0.5])
        m = run(arms, goal, 60)
        for _ in range(3000):  # the emulated servos move in wall time: a loaded machine needs more cycles to arrive
            if m.fresh.all() and np.abs(m.q - goal).max() <= 0.01:
                break
            m = arms.cycle(goal)
        assert m.fresh.all() and not m.faulted
        assert m.q == pytest.approx(goal, abs=0.01)
        # joint -> ticks: offset pi, elbow sign inverted
        assert emu.servo(13).get("goal_position") == round((np.pi + 0.5) / cfg.rad_per_tick)
        # out-of-range goals are clamped into the joint limits
        arms.cycle(np.array([9.0, 9.0, 9.0, -9.0, -9.0, -9.0]))
        assert arms.to_ticks(np.full(6, 9.0))[2] == round((np.pi - 2.3) / cfg.rad_per_tick)
        assert emu.servo(12).get("goal_position") == round((np.pi + 1.9) / cfg.rad_per_tick)
        arms.close()
        assert all(emu.servo(i).get("torque_enable") == 0 for i in cfg.ids)
        assert emu.error is None


@pytest.mark.parametrize("fault", ["overload", "overheating"])
def test_hardware_error_switches_every_arm_servo_off(cfg, fault):
    with DynamixelChainEmulator(cfg.ids) as emu:
        arms = DynamixelArms(cfg, emu.port)
        arms.start()
        arms.enable()
        run(arms, np.zeros(6), 3)
        if fault == "overload":
            emu.inject_hw_error(15, dp.HwError.OVERLOAD)
        else:
            emu.set_temperature(15, 90)
        m = run(arms, np.zeros(6), 2)
        assert m.faulted and "l_shoulder_roll (id 15)" in m.fault_reason and fault in m.fault_reason
        assert not arms.enabled and all(emu.servo(i).get("torque_enable") == 0 for i in cfg.ids)
        assert arms.health()["hardware_errors"] == {"15": [fault]}
        arms.port.closePort()
        arms._opened = False
        # a new start refuses the faulted servo until it is rebooted
        again = DynamixelArms(cfg, emu.port)
        with pytest.raises(HardwareError, match="15"):
            again.start()
        assert again.reboot(15)
        emu.set_temperature(15, 30)
        assert again.start()["config_verified"]
        again.close()


def test_silent_servo_and_corrupt_replies(cfg):
    f = Faults(seed=5)
    with DynamixelChainEmulator(cfg.ids, faults=f) as emu:
        arms = DynamixelArms(cfg, emu.port)
        arms.start()
        arms.enable()
        f.corrupt = 0.002
        m = run(arms, np.zeros(6), 50)
        assert f.injected["corrupt"] > 0
        assert not m.faulted  # occasional corruption: counted, survived
        h = arms.health()["bus"]
        assert h.get("corrupt", 0) + h.get("timeouts", 0) > 0
        f.corrupt = 0.0
        f.missing.add(12)
        ms = [arms.cycle(np.zeros(6)) for _ in range(cfg.max_consecutive_misses)]
        assert not ms[0].fresh[1] and ms[0].fresh[[0, 2, 3, 4, 5]].all()  # the others still read
        assert ms[-1].faulted and "r_shoulder_roll" in ms[-1].fault_reason
        assert not arms.enabled
        with pytest.raises(HardwareError, match=r"\[12\]"):
            DynamixelArms(cfg, emu.port).start()


def test_silent_port_calls_give_up_after_their_deadline(cfg):
    class Silent(PtyDevice):
        def on_bytes(self, data, t_ns):
            pass

    with Silent() as dev:
        arms = DynamixelArms(dataclasses.replace(cfg, timeout_margin_s=0.01), dev.port).open()
        assert arms.ping(11, attempts=3) is None
        m = arms.cycle(np.zeros(6))
        assert not m.fresh.any()
        # 3 pings, then the sync read's six replies, all missed within one deadline
        assert arms.health()["bus"]["timeouts"] == 3 + 6
        with pytest.raises(HardwareError, match="do not answer"):
            arms.start()
        arms.port.closePort()


def test_missing_port_is_one_error():
    cfg = load_dynamixel()
    with pytest.raises(HardwareError, match="cannot open"):
        DynamixelArms(cfg, "/dev/nonexistent-bruce-dxl").open()
