"""Hardware-in-the-loop: the real driver code over the pty protocol, the emulated BEARs and IMU board backed by
MuJoCo. The robot is held until the actuators are enabled, ramps/holds its standing pose and stays up."""

from __future__ import annotations


import numpy as np

from bruce.hw.driver import DriverState
from bruce.hw.hil import MujocoHil
from bruce.hw.rig import EmulatedRig
from bruce.hw.settings import load_hardware


def test_hil_stands_through_ramp_and_hold(robot):
    hw = load_hardware().with_(bear={"timeout_margin_s": 0.02, "watchdog_us": 2_000_000},
                               driver={"ramp_s": 0.5, "joint_deadline_s": 1.0})
    hil = MujocoHil(robot)
    with EmulatedRig(robot, hw, physics=hil, imu_source=hil.imu_source, imu_rate_hz=500) as rig:
        d = rig.driver
        d.start()
        t_sim0 = hil.sim.t
        assert t_sim0 < 0.05  # held while the devices were configured
        while hil.sim.t < t_sim0 + 1.5 and d.state != DriverState.DAMPED:
            out = d.step(None)
        p, R = hil.base()
        assert d.state == DriverState.HOLD, d.reason
        assert R[2, 2] > 0.95 and p[2] > 0.35, (p, R)
        assert np.abs(d.q - d.stand).max() < 0.1
        assert abs(out.sense["accel"][2] - 9.81) < 1.0 and out.sense["contacts"].all()
        # joint readings through the protocol agree with the simulator
        q_sim, _, _ = hil.sim.read_joints()
        assert np.abs(out.joints["q"] - q_sim).max() < 0.02
        assert rig.emulator_errors() == []
