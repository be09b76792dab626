"""Hardware-in-the-loop arms (issue 25): the arms' emulated Dynamixel chain backed by MuJoCo's arms
(:meth:`bruce.hw.hil.MujocoHil.arm_chain`), driven over a real pty by the arms process's component and driver
(dynamixel-sdk's own packet handler). A goal written through it moves MuJoCo's arm joint and the reading comes back
from MuJoCo; a hardware error's shutdown and the driver's torque off release the arms. Lockstep physics: the test
advances it between the arm cycles (a few hundred physics steps). The waits are hang guards, never timed."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from bruce.hw import dynamixel_protocol as dp
from bruce.hw.arm_process import ArmsComponent, emulated_dynamixel, open_arms
from bruce.hw.backend import HardwareError
from bruce.hw.dynamixel_driver import DynamixelArms, load_dynamixel
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.hil import MujocoHil
from bruce.hw.physics import MotorDrive
from bruce.model.arms import load_arms
from bruce.shm.schemas import ARM_JOINTS, ARMS_COMMAND
from bruce.threads.supervisor import StackSpec, _arms_argv, _driver_argv


@pytest.fixture(scope="module")
def bodies(robot):
    return dataclasses.replace(robot, arms={**robot.arms, "model": "bodies"})


def _hil(bodies) -> MujocoHil:
    """Lockstep HIL physics with the legs held where they stand (a stiff PD on the emulated motors' drive: the
    BEAR path is not under test here)."""
    hil = MujocoHil(bodies, lockstep=True)
    p = hil._motor_state().p
    z = np.zeros(10)
    hil._drive = MotorDrive(z.copy(), p.copy(), z.copy(), np.full(10, 60.0), np.full(10, 2.0), np.full(10, 30.0))
    return hil


def _cmd(goals: np.ndarray) -> np.void:
    rec = ARMS_COMMAND.zeros()
    rec["active"] = 1
    for n, g in zip(ARM_JOINTS, goals):
        rec[n] = g
    return rec


def test_the_arms_process_moves_mujocos_arms_through_the_dynamixel_chain_and_torque_off_releases_them(bodies):
    cfg = load_arms(bodies)
    s = emulated_dynamixel(load_dynamixel(robot=bodies))
    hil = _hil(bodies)
    servos = hil.sim.arms
    assert servos is not None
    with hil.arm_chain(s) as emu:
        assert not servos.torque_on    # the chain's servos power up torque off: no drive in the physics
        comp = ArmsComponent(DynamixelArms(s, emu.port), cfg)
        comp.start()                   # ping, configure, enable holding where the arms are (MuJoCo's hold)
        assert servos.torque_on and hil.arm_off is None
        np.testing.assert_allclose(comp.report["q_enable"], cfg.hold, atol=s.rad_per_tick)

        target = cfg.hold.copy()
        target[2] += 0.3               # right elbow
        target[3] -= 0.2               # left shoulder pitch
        rec = None
        for _ in range(40):            # 0.15 s of slew at goal_speed_rad_s, then settling (800 physics steps)
            rec = comp.step(_cmd(target))
            hil.advance(1.0 / s.rate_hz)
        rec = comp.step(_cmd(target))
        q_mj = hil.sim.data.qpos[servos.qadr].copy()
        np.testing.assert_allclose(servos.goal, target, atol=s.rad_per_tick)    # the goal ticks reached MuJoCo
        np.testing.assert_allclose(q_mj, target, atol=0.005)                     # ... and moved its joints
        np.testing.assert_allclose(rec["q"], q_mj, atol=s.rad_per_tick)          # the reading is MuJoCo's
        assert int(rec["torque_on"]) == 1

        emu.inject_hw_error(13, dp.HwError.OVERLOAD)    # the servo's own shutdown, before the driver reacts:
        assert hil.arm_off is not None and hil.arm_off.tolist() == [False, False, True, False, False, False]
        hil.advance(2 * hil.dt)                          # ... only its own drive goes
        assert hil.sim.data.ctrl[servos.aid[2]] == 0.0
        assert np.all(hil.sim.data.ctrl[servos.aid[[0, 1, 3, 4, 5]]] != 0.0)
        rec = comp.step(_cmd(target))                    # its status alert -> the driver turns every servo off
        assert comp.fault == "hardware error: r_elbow (id 13) overload"
        assert int(rec["torque_on"]) == 0 and not servos.torque_on
        q0 = hil.sim.data.qpos[servos.qadr].copy()
        for _ in range(30):
            hil.advance(1.0 / s.rate_hz)
            rec = comp.step(None)
        q1 = hil.sim.data.qpos[servos.qadr].copy()
        np.testing.assert_array_equal(hil.sim.data.ctrl[servos.aid], 0.0)       # no drive on any arm motor
        assert np.abs(q1 - q0).max() > 3 * s.rad_per_tick                       # released: the arms sag
        np.testing.assert_allclose(rec["q"], q1, atol=s.rad_per_tick)
        assert emu.error is None
    assert comp.arms.health()["bus"].get("ok", 0) > 100


def test_a_hardware_error_asked_for_from_a_signal_handler_reaches_the_next_status(bodies):
    """:meth:`DynamixelChainEmulator.request_hw_error` (the HIL driver's SIGUSR1/SIGUSR2) is applied by the chain's
    own thread: the handler never waits for the physics' lock."""
    s = emulated_dynamixel(load_dynamixel(robot=bodies))
    with DynamixelChainEmulator(s.ids) as emu:
        arms = DynamixelArms(s, emu.port)
        arms.start()
        arms.enable()
        emu.request_hw_error(13, dp.HwError.OVERLOAD)
        m = None
        for _ in range(50):                      # hang guard: applied at the chain's next wake-up
            m = arms.cycle(None)
            if m.faulted:
                break
        assert m is not None and m.fault_reason == "hardware error: r_elbow (id 13) overload"
        assert not arms.enabled and emu.servo(13).get("torque_enable") == 0
        arms.close()


def test_the_arms_process_opens_the_chain_its_ports_file_names_and_ends_quietly_when_its_owner_ends_it(
        bodies, tmp_path):
    """``open_arms(emulated, ports_file=F)`` (the arms process's ``--ports-file``, the HIL driver's chain): the pty F
    names; a port error once the owner removed F (the HIL driver does, then closes the pty) ends the cycles
    quietly, torque_on 0; the same error with F still there is raised (a lost chain mid-run)."""
    pf = str(tmp_path / "dynamixel-port.json")
    s = load_dynamixel(robot=bodies)
    for owner_ends in (True, False):
        emu = DynamixelChainEmulator(s.ids).start()
        with open(pf, "w") as fh:
            json.dump({"dynamixel": emu.port, "pid": os.getpid()}, fh)
        setup = open_arms(True, robot=bodies, ports_file=pf, wait_s=5.0)
        try:
            assert setup.arms.port_name == emu.port and setup.emu_proc is None
            comp = ArmsComponent(setup.arms, load_arms(bodies), setup.chain_ended)
            comp.start()
            assert int(comp.step(None)["torque_on"]) == 1
            if owner_ends:
                os.unlink(pf)
            emu.stop()
            if owner_ends:
                assert int(comp.step(None)["torque_on"]) == 0 and comp.ended
                assert comp.step(None) is comp.rec
                comp.stop()
                assert comp.summary()["chain_ended"] is True
            else:
                with pytest.raises(HardwareError):
                    comp.step(None)
        finally:
            setup.close()
            if os.path.exists(pf):
                os.unlink(pf)


def test_the_supervisor_wires_the_hil_drivers_chain_to_the_arms_process_only_with_arm_bodies(tmp_path, monkeypatch):
    """``launch robot --emulated``: with arm bodies the HIL driver gets ``--arm-ports-file F`` and the arms process
    ``--emulated --ports-file F`` (no chain of its own, no --inject: the faults are the driver's chain's); lumped
    arms: the arms process starts its own chain and takes the faults (unchanged)."""
    src = os.path.join(os.path.dirname(__file__), "../../config")
    spec = StackSpec("t", None, "lockstep", "hil", inject=("drop:0.01",))
    sup = SimpleNamespace(workdir=str(tmp_path))
    pf = os.path.join(str(tmp_path), "dynamixel-port.json")
    argv = {}
    for model in ("lumped", "bodies"):      # two folders: the robot config is cached by its path
        cfg = tmp_path / model
        shutil.copytree(src, cfg)
        text = (cfg / "robot.toml").read_text()
        assert text.count('\nmodel = "lumped"') == 1
        (cfg / "robot.toml").write_text(text.replace('\nmodel = "lumped"', f'\nmodel = "{model}"'))
        monkeypatch.setenv("BRUCE_CONFIG_DIR", str(cfg))
        argv[model] = _arms_argv(spec, sup), _driver_argv(spec, sup, 1.0, None, [])   # type: ignore[arg-type]
    arms, drv = argv["lumped"]
    assert "--ports-file" not in arms and arms[arms.index("--inject") + 1] == "drop:0.01"
    assert "--arm-ports-file" not in drv
    arms, drv = argv["bodies"]
    assert arms[arms.index("--ports-file") + 1] == pf and "--emulated" in arms and "--inject" not in arms
    assert drv[drv.index("--arm-ports-file") + 1] == pf
