"""BEAR driver against the pty emulator: round trips, start-up checks, every injected fault, bounded calls.

Timeouts are generous (a loaded 2-core machine): properties are asserted by behaviour, never by tight timing.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from bruce.hw import bear_protocol as bp
from bruce.hw.backend import ActuatorCommand, HardwareError
from bruce.hw.bear_driver import READ_FAST, BearBus
from bruce.hw.bear_emulator import BearChainEmulator
from bruce.hw.faults import Faults
from bruce.hw.link import SerialLink
from bruce.hw.physics import RigidRotors
from bruce.hw.pty_device import PtyDevice
from bruce.hw.rig import EmulatedRig, actuator_ids, make_bear_backend
from bruce.hw.settings import load_hardware

S, C = bp.STAT, bp.CFG
MARGIN = 0.05  # s added to the wire time of each transaction (generous on a loaded machine)


@pytest.fixture(scope="module")
def hw():
    return load_hardware().with_(bear={"timeout_margin_s": MARGIN, "watchdog_us": 2_000_000, "retries": 2,
                                       "ping_interval_s": 0.01},
                                 driver={"ramp_s": 0.2, "joint_deadline_s": 0.5, "command_deadline_s": 0.5})


def eventually(cond, timeout_s=5.0):
    """Wait for an emulator-side effect of a fire-and-forget write (bounded)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not cond():
        time.sleep(0.002)
    return cond()


def frozen(n=10):
    r = RigidRotors(n, p0=0.1 * np.arange(1, n + 1))
    r.frozen = True
    return r


def test_round_trip_single_and_bulk():
    with BearChainEmulator([1, 2, 3], physics=frozen(3)) as emu:
        bus = BearBus(SerialLink(emu.port, 8_000_000), MARGIN, 1)
        err, ver = bus.ping(2)
        assert err == 0x80 and ver is not None
        assert bus.ping(9) is None  # absent ID: None after the deadline, not a hang
        bus.write(1, [(C["p_gain_force"], 12.5), (C["mode"], 3)])
        vals, err = bus.read(1, [C["p_gain_force"], C["mode"], C["limit_i_max"]])
        assert vals == [12.5, 3, pytest.approx(5.0)] and err == 0x80
        res = bus.bulk([1, 2, 3], READ_FAST)
        assert not res.missing
        for k, i in enumerate([1, 2, 3]):
            assert res.values[i][0] == pytest.approx(0.1 * (k + 1), rel=1e-6)
        bus.write(2, [(S["torque_enable"], 1)])
        res = bus.bulk([1, 2, 3], (S["torque_enable"],), (S["goal_iq"],), [[0.5], [-0.5], [1.0]])
        assert [res.values[i][0] for i in (1, 2, 3)] == [0, 1, 0]
        assert emu.motor(2).s("goal_iq") == -0.5 and emu.motor(3).s("goal_iq") == 1.0
        h = bus.health()
        assert h["bus"]["checksum_errors"] == 0 and h["motors"]["9"]["timeouts"] == 1
        bus.link.close()
        assert emu.error is None


def test_start_writes_and_verifies_config(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        be = rig.driver.act
        rep = be.start()
        assert rep["config_verified"] and rep["ids"] == list(actuator_ids(robot))
        for k, i in enumerate(actuator_ids(robot)):
            m = rig.bear_emu.motor(i)
            assert m.c("limit_i_max") == pytest.approx(robot.actuators.iq_max)
            assert m.c("watchdog_timeout") == hw.bear.watchdog_us
            assert m.c("limit_position_max") == pytest.approx(robot.actuators.motor_upper[k % 5], abs=1e-6)
            assert m.c("p_gain_iq") == pytest.approx(hw.bear.gains_iq[0], rel=1e-6)
            assert m.saves == 0  # never saved to flash at start-up


def test_start_reports_missing_motor_and_faults(robot, hw):
    with EmulatedRig(robot, hw, faults=Faults(missing={7}), with_imu=False) as rig:
        with pytest.raises(HardwareError, match=r"\[7\]"):
            rig.driver.act.start()
    with EmulatedRig(robot, hw, faults=Faults(error_bits={3: int(bp.ErrBit.HARDWARE_FAULT)}), with_imu=False) as rig:
        with pytest.raises(HardwareError, match="hardware_fault"):
            rig.driver.act.start()
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        rig.bear_emu.set_estop(True)
        with pytest.raises(HardwareError, match="E-STOP"):
            rig.driver.act.start()


def test_config_that_does_not_stick_is_refused(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        m = rig.bear_emu.motor(5)
        orig = rig.bear_emu._write_reg

        def stubborn(mot, table, addr, raw):
            if mot is m and table == "cfg" and addr == C["limit_i_max"].addr:
                return  # this motor ignores its current limit
            orig(mot, table, addr, raw)

        rig.bear_emu._write_reg = stubborn
        with pytest.raises(HardwareError, match="limit_i_max"):
            rig.driver.act.start()


def run_cycles(be, n, tau=None):
    cmd = ActuatorCommand.zeros(be.n)
    if tau is not None:
        cmd.tau[:] = tau
    return [be.cycle(cmd) for _ in range(n)]


@pytest.mark.parametrize("kind, spec", [
    ("corrupt", dict(corrupt=0.005)), ("drop", dict(drop=0.02)), ("wrong_id", dict(wrong_id=0.05)),
    ("garbage", dict(garbage=0.1)), ("delay", dict(delay=0.03, delay_s=3 * MARGIN)),
])
def test_injected_faults_detected_counted_survived(robot, hw, kind, spec):
    faults = Faults(seed=3, **spec)
    with EmulatedRig(robot, hw, faults=faults, physics=frozen(), with_imu=False) as rig:
        be = rig.driver.act
        be.start()
        truth = np.float32(0.1 * np.arange(1, 11))
        ms = run_cycles(be, 100 if kind != "delay" else 40)
        # no false accept: every value delivered is exactly what the (frozen) motors hold
        for m in ms:
            assert np.all(m.p[m.fresh] == truth[m.fresh])
        n_inj = faults.injected[kind]
        assert n_inj > 0, "the fault was never injected"
        h = be.health()
        lost = sum(v["retries"] + v["timeouts"] for v in h["motors"].values())
        bus = h["bus"]
        if kind in ("corrupt", "drop", "delay"):
            assert lost >= n_inj  # every lost reply was noticed and re-asked (or counted as a timeout)
        if kind == "corrupt":
            assert bus.get("checksum_errors", 0) + bus.get("garbage_bytes", 0) > 0
        if kind == "wrong_id":
            assert bus.get("wrong_id", 0) >= n_inj
        if kind == "garbage":
            assert bus.get("garbage_bytes", 0) >= n_inj
        # survived: most cycles complete, the backend keeps working
        assert np.mean([m.fresh.all() for m in ms]) > 0.8
        assert rig.emulator_errors() == []


def test_error_bits_estop_and_line(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        d.step(None)
        rig.faults.error_bits[4] = int(bp.ErrBit.JOINT_LIMIT)
        out = d.step(None)
        assert out.state.name == "HOLD"  # one reply is not a confirmation (see the one-off test below)
        out = d.step(None)
        assert out.state.name == "DAMPED" and "joint_limit" in out.reason
        assert eventually(lambda: all(rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot)))
        assert d.health()["actuators"]["motors"]["4"]["err_bits"]["joint_limit"] >= 1
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        rig.bear_emu.set_estop(True)
        d.step(None)
        out = d.step(None)
        assert out.state.name == "DAMPED" and "E-STOP" in out.reason


def test_one_off_error_byte_is_not_a_fault(robot, hw):
    """A single reply whose ERR byte says E-STOP (e.g. a checksum-cancelling corruption) must not damp the robot;
    it is counted. A persisting one does (test above)."""
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        d.step(None)
        orig = rig.bear_emu._status
        left = {"n": 1}

        def once(m, data):
            pkt = orig(m, data)
            if m.ident == 6 and left["n"]:
                left["n"] -= 1
                bad = bytearray(pkt)
                bad[4] |= int(bp.ErrBit.ESTOP)
                bad[-1] = bp.checksum(bad[2:-1])
                pkt = bytes(bad)
            return pkt

        rig.bear_emu._status = once
        for _ in range(5):
            out = d.step(None)
        assert left["n"] == 0 and out.state.name == "HOLD"
        assert d.health()["actuators"]["bus"]["unconfirmed_err"] >= 1


def step_until(d, pred, timeout_s, cmd_fn=lambda: None):
    """Step the driver until ``pred(out)`` (``timeout_s`` only guards against a hang). Returns ``(out, cycles)``."""
    t_end = time.monotonic() + timeout_s
    out, cycles = None, 0
    while time.monotonic() < t_end:
        out = d.step(cmd_fn(), time.monotonic_ns())   # a command (if any) written to the blackboard just now
        cycles += 1
        if pred(out):
            break
    return out, cycles


def test_missing_motor_mid_run_ends_in_damping(robot, hw):
    from bruce.control.joint_command import JointCommand

    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)

        def cmd():
            return JointCommand(1, np.zeros(10), d.stand, np.zeros(10), np.zeros(10), np.zeros(10))

        out, _ = step_until(d, lambda o: o.state.name == "RUN", 5.0, cmd)
        assert out.state.name == "RUN"
        rig.faults.missing.add(4)
        out, cycles = step_until(d, lambda o: o.state.name == "DAMPED", 10.0, cmd)
        assert out.state.name == "DAMPED" and "silent" in out.reason
        # within the miss limit: after max_consecutive_misses silent cycles at the latest (the wall-clock
        # joint_deadline_s may damp sooner); the time a cycle takes is benchmarked (bruce bench hw: bus_timeout)
        assert cycles <= hw.bear.max_consecutive_misses
        assert eventually(lambda: all(rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot)
                                      if i != 4))
        assert out.joints["fault"][3] & 0x100  # motor 4 reported not fresh


def test_dead_bus_bounded_calls_and_damping(robot, hw):
    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        rig.faults.dead = True
        out, cycles = step_until(d, lambda o: o.state.name == "DAMPED", 20.0)
        assert out.state.name == "DAMPED"
        assert cycles <= hw.bear.max_consecutive_misses   # every cycle returns (times out); the limit damps


def test_actuator_watchdog_damps_when_host_dies(robot, hw):
    s = hw.with_(bear={"watchdog_us": 50_000})
    with EmulatedRig(robot, s, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        d.step(None)
        # the host goes silent: the BEARs' own watchdog (mode 0, enabled) must damp them
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and not all(
                rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot)):
            time.sleep(0.01)
        assert all(rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot))
        assert rig.bear_emu.watchdog_trips == 10
        assert rig.bear_emu.motor(1).err & bp.ErrBit.ESTOP


class Silent(PtyDevice):
    """Swallows everything, answers nothing."""

    def on_bytes(self, data, t_ns):
        pass


class Babbler(PtyDevice):
    """Streams header-like garbage forever."""

    idle_s = 0.0005

    def on_bytes(self, data, t_ns):
        pass

    def on_idle(self, t_ns):
        self.send(b"\xff\xff\x01\xf0" + os.urandom(40))


@pytest.mark.parametrize("dev_cls", [Silent, Babbler])
def test_calls_to_a_silent_or_babbling_bus_give_up_after_their_attempts(dev_cls):
    """Every call returns (nothing / all missing) after exactly its attempts, whatever the bus sends; how long an
    attempt takes is the budget benchmarked by ``bruce bench hw`` (``bus_timeout``), not asserted here."""
    with dev_cls() as dev:
        bus = BearBus(SerialLink(dev.port, 8_000_000), 0.02, 2)
        assert bus.ping(1) is None
        assert bus.counters["tx_packets"] == 1 and bus.counters["timeouts"] == 1
        assert bus.read(1, [S["present_position"]], attempts=2) is None
        assert bus.counters["tx_packets"] == 3 and bus.counters["timeouts"] == 3
        res = bus.bulk(list(range(1, 11)), READ_FAST, (S["goal_iq"],), [[0.0]] * 10)
        assert res.missing == list(range(1, 11))
        assert bus.counters["tx_packets"] == 6                  # the bulk and its 2 retries
        if dev_cls is Babbler:
            assert bus.counters["garbage_bytes"] > 0 and bus.counters["checksum_errors"] > 0
        bus.link.close()


def test_iq_clamp_and_torque_constant(robot, hw):
    with EmulatedRig(robot, hw, physics=frozen(), with_imu=False) as rig:
        be = rig.driver.act
        be.start()
        be.enable()
        kt = robot.actuators.torque_constant
        tau = np.zeros(10)
        tau[0] = 1.0  # N m -> 1/kt A
        tau[1] = 100.0  # far above the limit -> clamped to iq_clamp (never refused by the BEAR)
        tau[2] = -100.0
        cmd = ActuatorCommand(tau, np.zeros(10), np.zeros(10))
        be.cycle(cmd)
        be.cycle(cmd)
        emu = rig.bear_emu
        assert emu.motor(1).s("goal_iq") == pytest.approx(1.0 / kt, rel=1e-6)
        assert emu.motor(2).s("goal_iq") == pytest.approx(robot.actuators.iq_clamp)
        assert emu.motor(3).s("goal_iq") == pytest.approx(-robot.actuators.iq_clamp)
        assert be.health()["motors"]["2"]["clamped"] == 2


def test_force_mode_writes_goals(robot, hw):
    s = hw.with_(bear={"mode": "force"})
    with EmulatedRig(robot, s, physics=frozen(), with_imu=False) as rig:
        be = rig.driver.act
        be.start()
        be.enable()
        assert rig.bear_emu.motor(1).c("mode") == bp.Mode.FORCE
        p = np.linspace(-0.5, 0.5, 10)
        be.cycle(ActuatorCommand(np.full(10, 0.35), p, np.full(10, 0.25)))
        for k, i in enumerate(actuator_ids(robot)):
            m = rig.bear_emu.motor(i)
            assert m.s("goal_position") == pytest.approx(p[k], abs=1e-6)
            assert m.s("goal_velocity") == pytest.approx(0.25) and m.s("goal_iq") == pytest.approx(1.0)


def test_backend_on_real_port_name_error(robot, hw):
    from bruce.errors import UserError

    with pytest.raises(UserError, match="cannot open serial port"):
        make_bear_backend(robot, hw, port="/dev/does-not-exist-bruce")


def test_damp_tool_damps_while_the_driver_holds_the_port(robot, hw):
    from bruce.hw.damp import damp_all

    with EmulatedRig(robot, hw, with_imu=False) as rig:
        d = rig.driver
        d.start(skip_ramp=True)
        d.step(None)
        damp_all(rig.bear_emu.port, hw.bear.baud, actuator_ids(robot), repeat=2)  # the driver still owns the port
        assert eventually(lambda: all(rig.bear_emu.motor(i).torque_enable == 3 for i in actuator_ids(robot)))
        out = d.step(None)
        out = d.step(None)
        assert out.state.name == "DAMPED"  # the driver notices (ERR bit 3) and latches too


def test_checksum_cancelling_corruption_is_rejected_by_plausibility(robot, hw):
    """Two byte errors that cancel in the 8-bit sum pass the checksum: physical plausibility must catch them."""
    with EmulatedRig(robot, hw, physics=frozen(), with_imu=False) as rig:
        be = rig.driver.act
        be.start()
        run_cycles(be, 3)
        emu = rig.bear_emu
        orig = emu._reply
        hits = {"n": 0}

        def evil(m, data):
            if m.ident == 3 and len(data) == 12:
                d = bytearray(data)
                d[3] = (d[3] + 0x40) & 0xFF  # position exponent: a huge value
                d[7] = (d[7] - 0x40) & 0xFF  # velocity: compensates in the sum, checksum stays valid
                data = bytes(d)
                hits["n"] += 1
            orig(m, data)

        emu._reply = evil
        ms = run_cycles(be, 5)
        assert hits["n"] >= 5
        assert not any(m.fresh[2] for m in ms)  # never accepted ...
        assert all(m.p[2] == pytest.approx(0.3, rel=1e-6) for m in ms)  # ... the last good value is kept
        assert be.health()["bus"]["implausible"] >= 5
        emu._reply = orig
        assert run_cycles(be, 1)[0].fresh.all()
