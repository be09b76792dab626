"""One driver contract (issue 18): the MuJoCo, hardware-in-the-loop and hardware drivers, given the same command
records and the same clock, take the same actuator actions, because they share one command interpretation
(bruce.control.joint_command). The hardware path is the real one: BEAR protocol over a pseudo-terminal to the
emulated chain (HIL: backed by MuJoCo), no mock of the I/O. Also: a MuJoCo divergence is a failed run."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bruce.control.joint_command import MODE_DAMPING, MODE_PD, MODE_TORQUE, Reason
from bruce.hw.driver_component import HardwareDriverComponent
from bruce.threads.hil_driver import HilDriverComponent
from bruce.hw.joint_map import JointMap
from bruce.hw.rig import EmulatedRig, actuator_ids
from bruce.hw.settings import load_hardware
from bruce.shm.schemas import COMMAND_JOINTS
from bruce.sim.settings import load_sim_settings
from bruce.threads.sim_driver import SimDriverComponent

MS = 1_000_000
T0 = 1_000 * MS     # the stack's clock at the first event [ns]


def _rec(mode, tau=0.0, q=None, kp=0.0, kd=0.0, t_ns=0, deadline_ns=0, stand=None):
    r = COMMAND_JOINTS.record(mode=mode, tau_ff=np.full(10, tau), kp=np.full(10, kp), kd=np.full(10, kd),
                              t_ns=t_ns, deadline_ns=deadline_ns)
    r["q_ref"] = stand if q is None else q
    return r


def _events(stand):
    """(record, blackboard write time, receiver's now, force_damping, expected reason), all on one clock [ns]."""
    pd = _rec(MODE_PD, tau=0.02, kp=2.0, kd=0.2, stand=stand)
    tq = _rec(MODE_TORQUE, tau=0.01, stand=stand)
    nan = _rec(MODE_TORQUE, tau=0.01, stand=stand)
    nan["tau_ff"][4] = np.nan
    claims_fresh = _rec(MODE_PD, tau=0.01, kp=2.0, kd=0.2, stand=stand, t_ns=T0 + 21 * MS, deadline_ns=2**62)
    claims_future = _rec(MODE_TORQUE, tau=0.02, stand=stand, t_ns=2**62, deadline_ns=2**62)
    pd2 = _rec(MODE_PD, tau=-0.01, kp=3.0, kd=0.1, stand=stand)
    future = _rec(MODE_TORQUE, tau=0.05, stand=stand)
    damp = _rec(MODE_DAMPING, tau=9.0, stand=stand)
    C, D, S, F = Reason.COMMANDED, Reason.DAMPING_MODE, Reason.STALE, Reason.FORCED
    return [
        (pd, T0, T0, False, C),
        (pd, T0, T0 + 6 * MS, False, C),                         # the same record again, 6 ms old
        (tq, T0 + 8 * MS, T0 + 8 * MS, False, C),
        (nan, T0 + 10 * MS, T0 + 10 * MS, False, C),              # rejected: the last valid torque command stays
        (nan, T0 + 10 * MS, T0 + 19 * MS, False, S),              # ... until its own deadline: damping
        # claims (t_ns) to be fresh and to live for ever (deadline_ns), written 20 ms ago by the blackboard's clock
        (claims_fresh, T0 + 1 * MS, T0 + 21 * MS, False, S),
        # claims to come from the far future, written 20 ms ago
        (claims_future, T0 + 2 * MS, T0 + 22 * MS, False, S),
        (pd2, T0 + 24 * MS, T0 + 24 * MS, False, C),
        (future, T0 + 40 * MS, T0 + 26 * MS, False, C),           # written in the receiver's future: rejected
        (damp, T0 + 28 * MS, T0 + 28 * MS, False, D),
        (tq, T0 + 30 * MS, T0 + 30 * MS, True, F),                # the supervisor's verdict forces damping
        (tq, T0 + 30 * MS, T0 + 32 * MS, False, C),
        (tq, T0 + 30 * MS, T0 + 45 * MS, False, S),               # nothing new: stale
    ]


@pytest.fixture(scope="module")
def hw():
    # device deadlines generous (a shared 2-core machine); the command rule is the robot's own
    return load_hardware().with_(bear={"timeout_margin_s": 0.05, "watchdog_us": 5_000_000}, can={"timeout_s": 0.05},
                                 driver={"joint_deadline_s": 2.0, "rate_hz": 500.0})


@pytest.mark.parametrize("backend", ["bear", "can"])
def test_sim_hil_and_hardware_drivers_take_the_same_actions(robot, hw, backend):
    """``backend``: the hardware driver over the BEAR chain on a pty, or MIT-CAN motors on python-can's virtual
    bus."""
    sim_settings = load_sim_settings()
    assert hw.driver.command_deadline_s == sim_settings.command_deadline_s      # one rule (config/*.toml)
    assert hw.driver.damping_kd == sim_settings.damping_kd
    # references at the emulated rotors' resting pose and tiny torques: the free rotors must not run into their
    # position limits (a JOINT_LIMIT fault latches damping) while the events play
    pose = np.concatenate([robot.joints.straight] * 2)
    events = _events(pose)
    jm = JointMap()

    sim = SimDriverComponent(robot, sim_settings, None)
    sim.start()
    hil = HilDriverComponent(robot, sim_settings, None, hw=hw)
    try:
        hil.start()
        assert hil.bus_cycles_per_tick == 1   # one bus cycle per tick: judged at exactly now_ns
        with EmulatedRig(robot, hw, with_imu=False, backend=backend) as rig:
            real = HardwareDriverComponent(rig.driver, skip_ramp=True)
            real.start()
            keys = {"sim": [], "hil": [], "hardware": []}
            for k, (rec, written, now, forced, reason) in enumerate(events):
                inputs = {"command_joints": rec, "state": None, "plan": None}
                sim.step(k + 1, sim.t, inputs, written_ns={"command_joints": written}, now_ns=now,
                         force_damping=forced)
                hil.step(k + 1, hil.t, inputs, written_ns={"command_joints": written}, now_ns=now,
                         force_damping=forced)
                d = real.drv
                q0, dq0 = d.q.copy(), d.dq.copy()        # the measurement the cycle's torque law uses
                real.step(k + 1, 0.0, {"command_joints": rec, "user": None}, written_ns={"command_joints": written},
                          now_ns=now, force_damping=forced)
                a_sim, a_hil, a_hw = sim.drv.action, hil.hwd.action, d.action
                keys["sim"].append(a_sim.key())
                keys["hil"].append(a_hil.key())
                keys["hardware"].append(a_hw.key())
                assert a_sim.reason == reason, (k, a_sim.reason, reason)
                # the torque the hardware driver put on the bus is the interpretation's law on its measurement
                assert d.state.name == "RUN", (k, d.reason)
                assert d.tau_cmd == pytest.approx(a_hw.torque(q0, dq0), abs=1e-12), k
                assert np.isfinite(d.tau_cmd).all() and np.isfinite(hil.hwd.tau_cmd).all()
                assert np.isfinite(sim.drv.tau_applied).all()
            assert keys["sim"] == keys["hil"] == keys["hardware"]
            # every driver counted the same records the same way (start-up cycles before the events aside)
            keep = ("received", "accepted", "rejected", "commanded_cycles", "stale_cycles", "forced_cycles")
            c = [{k: x.commands.counters.as_dict()[k] for k in keep} for x in (sim.drv, hil.hwd, d)]
            assert c[0] == c[1] == c[2]
            assert c[0]["rejected"] == {"NONFINITE": 1, "FUTURE": 1} and c[0]["stale_cycles"] == 4
            for _ in range(3):
                real.step(99, 0.0, {"command_joints": None, "user": None}, written_ns={}, now_ns=T0 + 46 * MS)
            assert d.action.reason == Reason.STALE
            if backend != "bear":
                real.stop()
                assert d.health()["state"] == "damped" and rig.emulator_errors() == []
                return
            # and the last action reached the emulated BEARs over the wire: a damping torque's goal current
            want = jm.actuator_torque(d.tau_cmd) / robot.actuators.torque_constant    # kappa / Kt of the last cycle
            got = lambda: np.array([rig.bear_emu.motor(i).s("goal_iq") for i in actuator_ids(robot)])  # noqa: E731
            t_end = time.monotonic() + 5     # a hang guard: the emulator thread applies the packet when it runs
            while time.monotonic() < t_end and not np.allclose(got(), want, rtol=1e-5, atol=1e-6):
                time.sleep(0.005)
            assert got() == pytest.approx(want, rel=1e-5, abs=1e-6)
            assert rig.emulator_errors() == []
            real.stop()
            assert d.health()["state"] == "damped"
    finally:
        hil.close()


def test_mujoco_divergence_is_a_failed_run(robot):
    """MuJoCo's "Nan, Inf or huge value" warning resets its state and rewinds time: the driver names it, stops the
    physics (time never goes backwards) and the outcome is a failed run with that reason."""
    sim = SimDriverComponent(robot, load_sim_settings(), None)
    sim.start()
    t = 0
    for k in range(5):
        t = int(round(sim.t * 1e9))
        sim.step(k + 1, sim.t, {"command_joints": None, "state": None, "plan": None}, written_ns={}, now_ns=t)
    t_before = sim.t
    sim.drv.data.qvel[8] = 1e12          # a numerically exploded joint velocity
    sim.step(6, sim.t, {"command_joints": None, "state": None, "plan": None}, written_ns={}, now_ns=t)
    assert sim.drv.diverged is not None and "QVEL" in sim.drv.diverged[1]
    s = sim.metrics.summary()
    assert s["fell"] and s["failure"].startswith("MuJoCo diverged at t = ") and "Nan, Inf or huge value" in s["failure"]
    assert s["t_fell"] == pytest.approx(t_before, abs=0.0021)
    t_after = sim.t
    sim.step(7, sim.t, {"command_joints": None, "state": None, "plan": None}, written_ns={}, now_ns=t)
    assert sim.t == t_after >= t_before     # stopped, not rewound


def test_nan_commands_in_a_walk_are_counted_never_applied_and_damp_past_the_deadline(robot):
    """The low level publishes NaN commands (fault injection) for 4 ms, later for 30 ms: every one is rejected and
    counted; the last valid command carries the 4 ms gap, and the 30 ms one ends in damping once that command is
    older than the deadline (10 ms), never with a NaN torque in MuJoCo."""
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.simrun import run_inline_scenario

    drv, s = run_inline_scenario(robot, with_overrides(scenario("walk"), duration=2.3),
                                 corrupt={"low_level": [(1.0, 0.004), (2.0, 0.03)]})
    assert s["controller"]["rejected_commands"] == 2 + 15
    assert drv.command_counters()["rejected"] == {"NONFINITE": 17}
    late = [t for t in drv.damping_events if t > 0.5]
    # not at 1.0 s; at 2 s: the last valid command was written at 1.998 s, the first 2 ms tick at which it is older
    # than 10 ms is 2.010 s
    assert len(late) == 1 and late[0] == pytest.approx(2.010, abs=1e-9)
    assert s["failure"] is None


def test_hil_physics_divergence_is_a_failed_run(robot):
    from bruce.hw.hil import MujocoHil

    hil = MujocoHil(robot, lockstep=True)
    hil.advance(0.002)
    hil.sim.data.qvel[8] = 1e12
    t_before = hil.sim.t
    hil.advance(0.002)
    assert hil.sim.diverged is not None and "QVEL" in hil.sim.diverged[1]
    assert hil.sim.t >= t_before
    hil.advance(0.002)
    assert hil.sim.t == pytest.approx(t_before, abs=0.0021)        # stopped
