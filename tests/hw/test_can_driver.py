"""CAN backend (MIT protocol) against the emulated motors on python-can's virtual bus."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bruce.hw.backend import ActuatorCommand, HardwareError
from bruce.hw.driver import JointCommand
from bruce.hw.faults import Faults
from bruce.hw.rig import EmulatedRig
from bruce.hw.settings import load_hardware


@pytest.fixture(scope="module")
def hw():
    return load_hardware().with_(can={"timeout_s": 0.05},
                                 driver={"ramp_s": 0.2, "joint_deadline_s": 0.5, "command_deadline_s": 0.5})


def test_can_round_trip_torque_and_force(robot, hw):
    with EmulatedRig(robot, hw, backend="can", with_imu=False) as rig:
        be = rig.driver.act
        assert be.start()["ids"] == list(hw.can.ids)
        be.enable()
        assert rig.can_emu.enabled.all()
        tau = np.linspace(-2.0, 2.0, 10)
        m = be.cycle(ActuatorCommand(tau, np.zeros(10), np.zeros(10)))
        assert m.fresh.all()
        assert rig.can_emu.drive.tau_ff == pytest.approx(tau, abs=0.01)
        assert np.all(rig.can_emu.drive.kp == 0.0)
        assert m.p == pytest.approx(rig.can_emu._state.p, abs=1e-3)
        be.damp()
        assert np.all(rig.can_emu.drive.kd > 0) and np.all(np.abs(rig.can_emu.drive.tau_ff) < 0.01)  # 12-bit zero
        assert rig.can_emu.error is None
    s = hw.with_(bear={"mode": "force"})
    with EmulatedRig(robot, s, backend="can", with_imu=False) as rig:
        be = rig.driver.act
        be.start()
        be.enable()
        p = np.linspace(-1, 1, 10)
        be.cycle(ActuatorCommand(np.zeros(10), p, np.zeros(10)))
        assert rig.can_emu.drive.p_ref == pytest.approx(p, abs=1e-3)
        assert rig.can_emu.drive.kp == pytest.approx(hw.can.force_kp, abs=0.2)


def test_can_missing_and_faults(robot, hw):
    with EmulatedRig(robot, hw, backend="can", faults=Faults(missing={3}), with_imu=False) as rig:
        with pytest.raises(HardwareError, match=r"\[3\]"):
            rig.driver.act.start()
    f = Faults(seed=2, drop=0.05, wrong_id=0.05)
    with EmulatedRig(robot, hw, backend="can", faults=f, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        for _ in range(40):
            d.step(JointCommand(1, np.zeros(10), d.stand, np.zeros(10), np.zeros(10), np.zeros(10),
                                time.monotonic_ns()))
        h = d.act.health()
        lost = sum(m["timeouts"] for m in h["motors"].values())
        assert lost >= f.injected["drop"] + f.injected["wrong_id"] > 0
        assert h["bus"].get("wrong_id", 0) >= f.injected["wrong_id"]
        assert d.state.name in ("HOLD", "RUN")
        rig.faults.missing.add(5)
        t_end = time.monotonic() + 10
        while d.state.name != "DAMPED" and time.monotonic() < t_end:
            d.step(None)
        assert d.state.name == "DAMPED"
