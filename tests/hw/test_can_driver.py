"""CAN backend (MIT protocol) against the emulated motors on python-can's virtual bus."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bruce.hw.backend import ActuatorCommand, HardwareError
from bruce.control.joint_command import JointCommand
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
            d.step(JointCommand(1, np.zeros(10), d.stand, np.zeros(10), np.zeros(10), np.zeros(10)),
                   time.monotonic_ns())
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


# --------------------------------------------------------------------------- firmware variants, independent packer
# Written from the original mini-cheetah motor firmware's published frame layout and scaling (P +-12.5 rad,
# V +-65 rad/s, KP 0..500, KD 0..5, T +-18 N*m, float -> int by truncation), without bruce.hw.mit_can.
def _u(x, lo, hi, bits):
    x = min(max(x, lo), hi)
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


def _f(u, lo, hi, bits):
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def ref_command(p, v, kp, kd, t):
    pi, vi = _u(p, -12.5, 12.5, 16), _u(v, -65.0, 65.0, 12)
    kpi, kdi, ti = _u(kp, 0, 500, 12), _u(kd, 0, 5, 12), _u(t, -18.0, 18.0, 12)
    return bytes([pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (kpi >> 8), kpi & 0xFF, kdi >> 4,
                  ((kdi & 0xF) << 4) | (ti >> 8), ti & 0xFF])


def ref_reply(d, third_max):
    return (d[0], _f((d[1] << 8) | d[2], -12.5, 12.5, 16), _f((d[3] << 4) | (d[4] >> 4), -65.0, 65.0, 12),
            _f(((d[4] & 0xF) << 8) | d[5], -third_max, third_max, 12))


ENTER = bytes([0xFF] * 7 + [0xFC])


def _emulator(hw, variant, channel):
    from bruce.hw.can_emulator import CanMotorEmulator
    from bruce.hw.physics import RigidRotors

    rot = RigidRotors(10, p0=np.linspace(-1.0, 1.0, 10))
    rot.frozen = True
    s = hw.can.__class__(**{**hw.can.__dict__, "variant": variant, "interface": "virtual", "channel": channel})
    return CanMotorEmulator(s, rot, channel=channel).start(), s


def _ask(host, ident, data, extended=False):
    import can

    host.send(can.Message(arbitration_id=ident, data=data, is_extended_id=extended))
    return host.recv(timeout=2.0 if not extended else 0.3)  # hang guard


def test_original_firmware_variant_against_an_independent_packer(hw):
    import can

    emu, s = _emulator(hw, "mini-cheetah", "bruce-test-mit-orig")
    host = can.Bus(interface="virtual", channel="bruce-test-mit-orig", receive_own_messages=False)
    try:
        r = _ask(host, 3, ref_command(0.0, 0.0, 0.0, 0.0, 3.0))  # before enter-motor-mode: dropped
        assert r is not None and r.arbitration_id == s.host_id and len(r.data) == 6 and r.data[0] == 3
        assert emu.dropped_before_enter == 1 and emu.drive.tau_ff[2] == 0.0
        _ask(host, 3, ENTER)
        assert emu.enabled[2] and emu.drive.tau_ff[2] == 0.0  # ... and not executed at enter
        r = _ask(host, 3, ref_command(0.0, 0.0, 0.0, 0.0, 3.0))
        assert emu.drive.tau_ff[2] == pytest.approx(3.0, abs=36 / 4095)
        ident, p, v, tau = ref_reply(r.data, 18.0)  # third field: torque, +-18 N*m
        assert ident == 3 and p == pytest.approx(-1.0 + 2 * 2 / 9, abs=25 / 65535 * 2)
        assert tau == pytest.approx(3.0, abs=2 * 36 / 4095)
        assert _ask(host, 3, ref_command(0, 0, 0, 0, 0), extended=True) is None  # extended ID: not for it
        assert emu.ignored_extended == 1
        # the driver's frames are byte-identical to the independent packer's (truncation), its readings agree
        from bruce.hw.can_driver import CanBackend

        drv_bus = can.Bus(interface="virtual", channel="bruce-test-mit-orig", receive_own_messages=False)
        be = CanBackend(drv_bus, s, mode="force")
        be.start()
        be.enable()
        while host.recv(timeout=0.05) is not None:
            pass
        cmd = ActuatorCommand(np.full(10, 1.234), np.full(10, 0.3), np.full(10, -2.5))
        m = be.cycle(cmd)
        seen = {}
        while (msg := host.recv(timeout=0.2)) is not None:
            if msg.arbitration_id != s.host_id:
                seen[msg.arbitration_id] = bytes(msg.data)
        assert seen[1] == ref_command(0.3, -2.5, s.force_kp, s.force_kd, 1.234)
        assert m.fresh.all() and m.tau == pytest.approx(np.clip(emu._state.tau, -18, 18), abs=2 * 36 / 4095)
        be.close()
    finally:
        host.shutdown()
        emu.stop()
    assert emu.error is None


def test_current_reply_variant_stores_commands_until_enter(hw):
    import can

    emu, s = _emulator(hw, "current-reply", "bruce-test-mit-cur")
    host = can.Bus(interface="virtual", channel="bruce-test-mit-cur", receive_own_messages=False)
    try:
        _ask(host, 5, ref_command(0.0, 0.0, 0.0, 0.0, 3.0))
        assert emu.drive.tau_ff[4] == pytest.approx(3.0, abs=0.01) and not emu.enabled[4]  # stored ...
        r = _ask(host, 5, ENTER)
        assert emu.enabled[4]  # ... and acting from enter on
        r = _ask(host, 5, ref_command(0.0, 0.0, 0.0, 0.0, 3.0), extended=True)
        assert r is not None  # extended IDs answered
        i = ref_reply(r.data, 40.0)[3]  # third field: current, +-40 A
        assert i * s.kt == pytest.approx(emu._state.tau[4], abs=0.05)
    finally:
        host.shutdown()
        emu.stop()
