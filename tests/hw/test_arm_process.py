"""The arms process (issue 25): the Dynamixel driver between ``arms_command`` and ``arms``, against the emulated chain
on a real pty. The component in this process (goals, hold, slew, fault), the process alone (its own emulator process,
the blackboard, SIGUSR1 = an overload), and the whole ``launch robot --emulated`` stack (``bruce shm set`` moves the
servos, an overload turns their torque off and is named by ``bruce shm ls`` and the run summary). Behaviour only: the
waits are hang guards, never timed assertions."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from bruce.hw import dynamixel_protocol as dp
from bruce.hw.arm_process import ArmsComponent, goals_from_command
from bruce.hw.dynamixel_driver import DynamixelArms, load_dynamixel
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.faults import Faults
from bruce.model.arms import load_arms
from bruce.shm import Segment
from bruce.shm.errors import ShmError
from bruce.shm.schemas import ARM_JOINTS, ARMS, ARMS_COMMAND, SCHEMAS
from bruce.threads.loop import LOOP
from bruce.threads.overrun import FaultKind


def _until(pred, timeout: float = 60.0, step: float = 0.05):
    """Poll ``pred`` until it returns a truthy value (hang guard: fails after ``timeout`` s)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    raise AssertionError("condition not reached")


def _cmd(**goals) -> np.void:
    rec = ARMS_COMMAND.zeros()
    rec["active"] = 1
    for n in ARM_JOINTS:
        rec[n] = goals.get(n, 0.0)
    return rec


def test_the_arm_limits_have_one_source(robot):
    s = load_dynamixel()
    arms = load_arms(robot)
    assert s.lower_rad == tuple(arms.lower) and s.upper_rad == tuple(arms.upper)
    text = open(os.path.join(os.path.dirname(__file__), "../../config/hardware.toml")).read()
    assert "lower_rad" not in text and "upper_rad" not in text


def test_goals_hold_unless_a_valid_active_command(robot):
    hold = load_arms(robot).hold
    assert goals_from_command(None, hold) is hold
    rec = _cmd(r_elbow=1.0)
    assert goals_from_command(rec, hold)[2] == 1.0
    rec["active"] = 0
    assert goals_from_command(rec, hold) is hold
    bad = _cmd(r_elbow=float("nan"))
    assert goals_from_command(bad, hold) is hold


def test_the_component_slews_to_the_goals_publishes_the_sim_units_and_faults_on_overload(robot):
    cfg = load_arms(robot)
    s = dataclasses.replace(load_dynamixel(robot=robot), timeout_margin_s=0.05, max_consecutive_misses=50)
    with DynamixelChainEmulator(s.ids) as emu:
        comp = ArmsComponent(DynamixelArms(s, emu.port), cfg)
        comp.start()
        rec = comp.step(None)                      # no command: toward the hold, at most goal_speed per cycle
        step = np.abs(rec["q_goal"] - np.asarray(comp.report["q_enable"]))
        assert step.max() == pytest.approx(s.goal_speed_rad_s / s.rate_hz)
        assert rec["torque_on"] == 1 and rec["tick"] == -1
        for _ in range(2000):
            rec = comp.step(None)
            if np.abs(rec["q"] - cfg.hold).max() < 0.01:
                break
        assert rec["q"] == pytest.approx(cfg.hold, abs=0.01)
        assert np.array_equal(rec["q_goal"], cfg.hold)
        # an operator goal beyond the limits is clamped (r_shoulder_roll lower limit -pi/2)
        for _ in range(2000):
            rec = comp.step(_cmd(r_shoulder_roll=-3.0, r_elbow=1.2, l_elbow=-0.8))
            # every slew done (the roll's 3.1 rad takes longest): under load the emulator's wall-clock lag can
            # catch up with a goal still slewing
            if np.abs(rec["q"] - rec["q_goal"]).max() < 0.01 and rec["q_goal"][2] == 1.2 and \
                    rec["q_goal"][1] == cfg.lower[1]:
                break
        assert rec["q_goal"][1] == cfg.lower[1] and rec["q"][2] == pytest.approx(1.2, abs=0.01)
        assert rec["q"][5] == pytest.approx(-0.8, abs=0.01)
        # joint -> servo: the elbow's sign inverted, offset pi
        assert emu.servo(13).get("goal_position") == round((np.pi - 1.2) / s.rad_per_tick)
        assert rec["tau"] == pytest.approx(rec["current"] * cfg.servo.stall_torque / cfg.servo.stall_current)
        emu.inject_hw_error(13, dp.HwError.OVERLOAD)
        for _ in range(200):
            rec = comp.step(None)
            if comp.fault:
                break
        assert comp.fault == "hardware error: r_elbow (id 13) overload"
        assert rec["torque_on"] == 0
        assert all(emu.servo(i).get("torque_enable") == 0 for i in s.ids)
        summ = comp.summary()
        assert summ["fault"] == comp.fault and summ["health"]["hardware_errors"] == {"13": ["overload"]}
        comp.stop()
        comp.arms.close()
        assert emu.error is None


def test_the_component_swings_from_the_plan_and_turns_the_torque_off_on_the_verdict(robot):
    from bruce.control.arm_swing import ArmSwing
    from bruce.shm.schemas import PLAN

    cfg = load_arms(robot)
    s = dataclasses.replace(load_dynamixel(robot=robot), timeout_margin_s=0.05, max_consecutive_misses=50)
    with DynamixelChainEmulator(s.ids) as emu:
        comp = ArmsComponent(DynamixelArms(s, emu.port), cfg)
        comp.start()
        comp.goal = cfg.hold.copy()                         # past the enable ramp
        comp.swing = ArmSwing(dataclasses.replace(comp.swing.p, enabled=True, rate_limit_rad_s=1e3), cfg)
        plan = PLAN.zeros()
        plan["stance_leg"], plan["p_w_stance"][:2], plan["p_w_swing_ref"][:2] = 1, (0.0, 0.08), (0.03, -0.08)
        rec = comp.step(None, plan)
        off = rec["q_goal"] - cfg.hold                      # the simulator's rule: right foot ahead, right arm back
        assert off[0] == pytest.approx(-comp.swing.p.gain_rad_per_m * 0.03) and off[3] == pytest.approx(off[0])
        assert rec["torque_on"] == 1
        rec = comp.step(None, plan, verdict=True)
        assert rec["torque_on"] == 0 and all(emu.servo(i).get("torque_enable") == 0 for i in s.ids)
        rec = comp.step(None, plan)                         # latched
        assert rec["torque_on"] == 0 and comp.summary()["safe"] and not comp.fault
        comp.stop()
        comp.arms.close()
        assert emu.error is None


def test_the_start_up_survives_lost_and_corrupted_replies(robot):
    """With replies dropped and corrupted (as --inject does in the emulated stack) the servos are still configured
    and enabled: a lost reply at start-up is retried, not a broken servo."""
    s = dataclasses.replace(load_dynamixel(robot=robot), timeout_margin_s=0.05, max_consecutive_misses=50)
    with DynamixelChainEmulator(s.ids, Faults(drop=0.05, corrupt=0.002, seed=3)) as emu:
        comp = ArmsComponent(DynamixelArms(s, emu.port), load_arms(robot))
        rep = comp.start()
        assert rep["config_verified"] and comp.arms.enabled
        for _ in range(50):
            rec = comp.step(None)
        assert rec["torque_on"] == 1 and not comp.fault
        assert emu.faults.injected["drop"] > 0 and comp.arms.counters["timeouts"] > 0
        comp.arms.close()


def _child_pids(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _emulator_pid(arms_pid: int) -> int:
    def find():
        for p in _child_pids(arms_pid):
            with open(f"/proc/{p}/cmdline", "rb") as fh:
                if b"bruce.hw.dynamixel_emulator" in fh.read():
                    return p
        return None
    return _until(find, 30.0)


def _attach(name: str, ns: str, timeout: float = 60.0) -> Segment:
    return _until(lambda: _try_attach(name, ns), timeout)


def _try_attach(name: str, ns: str):
    try:
        return Segment.attach(name, SCHEMAS.get(name, LOOP), namespace=ns)
    except ShmError:
        return None


def test_the_process_follows_arms_command_and_raises_a_device_fault(tmp_path):
    """``python -m bruce.threads.arms --emulated``: its own emulator process on a pty, the blackboard both ways."""
    ns = f"arp{os.getpid()}"
    cmd_seg = Segment.create("arms_command", ARMS_COMMAND, namespace=ns)
    cmd_seg.write(ARMS_COMMAND.zeros())
    stats = tmp_path / "arms.stats.json"
    proc = subprocess.Popen([sys.executable, "-I", "-m", "bruce.threads.arms", "--robot", ns, "--emulated",
                             "--stats", str(stats), "--parent", str(os.getpid())], cwd="/")
    arms = loop = None
    try:
        arms = _attach("arms", ns)
        loop = _attach("loop_arms", ns)
        cmd_seg.write(_cmd(r_elbow=1.0, l_shoulder_pitch=0.5))
        rec = _until(lambda: (lambda r: r if abs(r["q"][2] - 1.0) < 0.01 and abs(r["q"][3] - 0.5) < 0.01
                              else None)(arms.read()[0]))
        assert rec["torque_on"] == 1 and rec["q_goal"][2] == 1.0
        os.kill(_emulator_pid(proc.pid), signal.SIGUSR1)     # overload on the right elbow (id 13)
        lrec = _until(lambda: (lambda r: r if int(r["fault"]) else None)(loop.read()[0]))
        assert int(lrec["fault"]) == FaultKind.DEVICE
        assert lrec["fault_text"].decode() == "hardware error: r_elbow (id 13) overload"
        assert _until(lambda: int(arms.read()[0]["torque_on"]) == 0 or None)
    finally:
        for s in (arms, loop):
            if s is not None:
                s.close()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
        cmd_seg.close(unlink=True)
    assert rc == 0
    out = json.loads(stats.read_text())["arms"]
    assert out["fault"] == "hardware error: r_elbow (id 13) overload" and out["emulated"] is True
    assert out["health"]["hardware_errors"] == {"13": ["overload"]}
    assert not [n for n in os.listdir("/dev/shm") if f".{ns}." in n]


def _pid_of(ns: str, name: str) -> int:
    sup = _attach("supervisor", ns)
    try:
        rec = sup.read()[0]
        return next(int(rec["pid"][i]) for i in range(int(rec["n_proc"])) if rec["name"][i] == name.encode())
    finally:
        sup.close()


def test_launch_robot_emulated_holds_moves_and_reports_the_arms(cli):
    """The whole HIL stack (lockstep): the arms process beside the legs' driver. ``bruce shm set arms_command``
    moves the emulated servos and ``arms`` shows it; an overload turns their torque off, ``bruce shm ls`` names
    the fault and the run summary has it (faults, hw_faults.arms). The operator's part runs in a thread while the
    supervisor watches the stack; it ends the run by stopping the driver (SIGTERM: it stops and writes its result)."""
    from bruce.threads.supervisor import StackSpec, Supervisor

    ns = f"arl{os.getpid()}"
    seen: dict = {}

    def operator() -> None:
        arms = None
        try:
            arms = _attach("arms", ns)
            r = cli("shm", "set", "arms_command", "--robot", ns, "active=1", "r_elbow=1.1", "l_shoulder_pitch=0.3")
            assert r.returncode == 0, r.stderr
            seen["moved"] = _until(lambda: (lambda a: a.copy() if abs(a["q"][2] - 1.1) < 0.01
                                            and abs(a["q"][3] - 0.3) < 0.01 else None)(arms.read()[0]), 120.0)
            os.kill(_emulator_pid(_pid_of(ns, "arms")), signal.SIGUSR1)
            seen["off"] = _until(lambda: (lambda a: a.copy() if int(a["torque_on"]) == 0 else None)(arms.read()[0]))

            def named():
                r = cli("shm", "ls", "--robot", ns, "--json")
                faults = json.loads(r.stdout).get("stack", {}).get("faults", [])
                return [f for f in faults if f["process"] == "arms"] or None
            seen["ls"] = _until(named, 60.0, 0.5)
        except BaseException as e:  # noqa: BLE001 - reported by the test's thread below
            seen["error"] = e
        finally:
            if arms is not None:
                arms.close()
            os.kill(_pid_of(ns, "driver"), signal.SIGTERM)

    threads = []

    def on_running(ns: str) -> None:
        threads.append(threading.Thread(target=operator, daemon=True))
        threads[0].start()

    res = Supervisor.run(StackSpec(ns, None, "lockstep", "hil", on_running=on_running))
    threads[0].join(30)
    if "error" in seen:   # with what the stack saw (a fall's verdict turns the arms' torque off: they never move)
        arms_run = (res.summary.get("hw_faults") or {}).get("arms") or {}
        raise AssertionError(f"{seen['error']!r}; faults {res.summary.get('faults')}; arms safe "
                             f"{arms_run.get('safe')}, fault {arms_run.get('fault')}") from seen["error"]
    assert seen["moved"]["torque_on"] == 1 and seen["off"]["torque_on"] == 0
    assert seen["ls"] == [{"process": "arms", "kind": "device", "text": "hardware error: r_elbow (id 13) overload"}]
    s = res.summary
    assert {"process": "arms", "kind": "device", "reason": "hardware error: r_elbow (id 13) overload"} in \
        [{k: f[k] for k in ("process", "kind", "reason")} for f in s["faults"]]
    a = s["hw_faults"]["arms"]
    assert a["health"]["hardware_errors"] == {"13": ["overload"]} and a["cycles"] > 0 and a["emulated"] is True
    assert not [n for n in os.listdir("/dev/shm") if f".{ns}." in n]
