"""HardwareDriver (no shared memory) over the emulated BEAR chain and IMU board: ramp, command modes, stale
command -> damping, latching, e-stop, records with the blackboard's field names."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bruce.control.joint_command import JointCommand
from bruce.enums import CommandMode
from bruce.hw.driver import DriverState
from bruce.hw.joint_map import JointMap
from bruce.hw.rig import EmulatedRig, actuator_ids
from bruce.hw.settings import load_hardware
from bruce.shm.schemas import COMMAND_JOINTS, JOINTS, SENSE


@pytest.fixture(scope="module")
def hw():
    return load_hardware().with_(bear={"timeout_margin_s": 0.05, "watchdog_us": 2_000_000},
                                 driver={"ramp_s": 0.3, "joint_deadline_s": 1.0, "command_deadline_s": 0.05,
                                         "stale_latch_s": 0.3})


def cmd(mode, tau=None, q=None, kp=0.0, kd=0.0):
    z = np.zeros(10)
    return JointCommand(int(mode), z if tau is None else tau, z if q is None else q, z, np.full(10, kp),
                        np.full(10, kd))


def step_now(d, c, **kw):
    """One cycle with ``c`` written to the blackboard just now (monotonic clock, as on the robot); received at the
    same instant (a preemption between the write and the cycle on a loaded machine must not age it)."""
    t = time.monotonic_ns()
    return d.step(c, t, now_ns=t, **kw)


def test_ramp_to_stand_then_commands(robot, hw):
    with EmulatedRig(robot, hw, imu_rate_hz=500) as rig:
        d = rig.driver
        d.start()
        assert d.state == DriverState.RAMP
        q0 = d.q.copy()
        assert np.abs(q0 - d.stand).max() > 0.3  # starts away from the standing pose
        t_end = time.monotonic() + 20
        while d.state != DriverState.HOLD and time.monotonic() < t_end:
            out = d.step(None)
        # settle in HOLD (no command yet: holds the pose, no damping): 2 s and at least 500 cycles (the emulated
        # rotors advance at most two bus periods per cycle: a slow client slows their time); 120 s hang guard
        t0, n, t_guard = time.monotonic(), 0, time.monotonic() + 120
        while (time.monotonic() < t0 + 2.0 or n < 500) and time.monotonic() < t_guard:
            out = d.step(None)
            n += 1
        assert d.state == DriverState.HOLD and not out.damping, d.reason
        assert np.abs(d.q - d.stand).max() < 0.05
        # records carry the blackboard field names and fit the schemas
        j = JOINTS.record(**out.joints)
        s = SENSE.record(**out.sense)
        assert j["q"] == pytest.approx(d.q) and s["accel"][2] == pytest.approx(9.80665, abs=1e-5)
        assert out.joints["fault"].max() == 0
        # TORQUE mode: the joint torques reach the BEARs as kappa / Kt
        tau = np.linspace(-1, 1, 10)
        out = step_now(d, cmd(CommandMode.TORQUE, tau=tau))
        out = step_now(d, cmd(CommandMode.TORQUE, tau=tau))
        assert d.state == DriverState.RUN and not out.damping
        kappa = JointMap().actuator_torque(tau)
        time.sleep(0.02)
        for k, i in enumerate(actuator_ids(robot)):
            assert rig.bear_emu.motor(i).s("goal_iq") == pytest.approx(kappa[k] / robot.actuators.torque_constant,
                                                                       rel=1e-5, abs=1e-6)
        assert rig.emulator_errors() == []


def test_stale_command_damps_then_latches(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        step_now(d, cmd(CommandMode.PD_TORQUE, q=d.stand, kp=10, kd=0.3))
        assert d.state == DriverState.RUN
        old = cmd(CommandMode.PD_TORQUE, q=d.stand, kp=10, kd=0.3)
        dq_before = d.dq.copy()
        out = d.step(old, time.monotonic_ns() - int(1e9))  # written to the blackboard a second ago: stale
        assert out.damping and d.state == DriverState.RUN and d.counters.stale_cycles == 1
        assert d.tau_cmd == pytest.approx(-hw.driver.damping_kd * dq_before, abs=1e-9)
        out = step_now(d, cmd(CommandMode.PD_TORQUE, q=d.stand, kp=10, kd=0.3))  # fresh again: recovers
        assert not out.damping
        nan = cmd(CommandMode.TORQUE, tau=np.full(10, np.nan))   # never applied; the last valid one ages out
        out = step_now(d, nan)
        assert np.isfinite(d.tau_cmd).all() and d.commands.counters.rejected == {"NONFINITE": 1}
        t_end = time.monotonic() + 10
        while d.state != DriverState.DAMPED and time.monotonic() < t_end:
            out = d.step(None)
        assert d.state == DriverState.DAMPED and "stale" in out.reason
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end and not all(rig.bear_emu.motor(i).torque_enable == 3
                                                   for i in actuator_ids(robot)):
            time.sleep(0.005)
        assert all(rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot))
        out = step_now(d, cmd(CommandMode.TORQUE, tau=np.ones(10)))  # latched: commands are ignored
        assert out.damping and d.state == DriverState.DAMPED


def test_damping_mode_and_user_estop(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        step_now(d, cmd(CommandMode.TORQUE))
        out = step_now(d, cmd(CommandMode.DAMPING))
        assert out.damping and d.state == DriverState.RUN
        out = step_now(d, cmd(CommandMode.TORQUE), user_estop=True)
        assert d.state == DriverState.DAMPED and "user" in out.reason
        d.stop()
        assert d.health()["state"] == "damped"


def test_command_record_conversion():
    rec = COMMAND_JOINTS.record(mode=2, tau_ff=np.arange(10.0), kp=np.full(10, 3.0), t_ns=5, deadline_ns=9)
    c = JointCommand.from_record(rec)
    assert c.mode == 2 and c.tau_ff[3] == 3.0 and c.kp[0] == 3.0  # the record's own stamps are not carried
