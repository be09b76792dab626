"""The arms' process component (issue 25): the Dynamixel driver between the ``arms_command`` and ``arms`` segments.

One cycle (``[dynamixel] rate_hz``, 100 Hz) of :class:`ArmsComponent`: the goals the operator's ``arms_command``
asks for (``active`` 0, nothing written, or an invalid record: ``robot.toml [arms] hold``), moved toward at most
``goal_speed_rad_s`` (the arms leave where they hung at enable, and an operator's jump is a slew, not a step), plus
the swing offsets from the walking plan and the safe state on the stack's verdict (:mod:`bruce.control.arm_swing`,
``config/arms.toml``: the simulator's rules, one copy), written
with one SYNC_WRITE, then one SYNC_READ of position, velocity and current (:meth:`DynamixelArms.cycle`), published
as an ``arms`` record in the units and joint order of the simulator's (:mod:`bruce.sim.arm_servos`): right arm first,
shoulder pitch, shoulder roll, elbow; q [rad], dq [rad/s], current [A], tau [N m] = current x stall torque / stall
current (``[arms.servo]``), q_goal [rad], torque_on. Nothing above the driver knows which of the two wrote it.

A hardware error status (overload, overheating, ...), or a servo silent ``max_consecutive_misses`` cycles, switches
the torque of every arm servo off in the driver; :attr:`ArmsComponent.fault` then names it (the loop raises it as
the process's fault, :mod:`bruce.threads.arms`) and it stays latched: the servos need a REBOOT, i.e. a restart.

:func:`open_arms` opens the robot's port (``[dynamixel] port``) or, ``emulated``, starts the emulated chain in a
process of its own (``python -m bruce.hw.dynamixel_emulator``, on a pty) and opens that: the same driver code. With
``ports_file`` the emulated chain is someone else's: the HIL driver's, backed by MuJoCo's arms (arm bodies,
:meth:`bruce.hw.hil.MujocoHil.arm_chain`), whose pty it names in that file once it is up.
This module knows only the hardware; the loop is :mod:`bruce.threads.arms` (layers import downwards).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bruce.config import RobotConfig, load_robot
from bruce.control.arm_swing import ArmSafety, ArmSwing, goals_from_command, load_arm_behaviour
from bruce.hw.backend import HardwareError
from bruce.hw.dynamixel_driver import DynamixelArms, DynamixelSettings, load_dynamixel
from bruce.model.arms import ArmsConfig, load_arms
from bruce.shm.schemas import ARMS

__all__ = ["ArmSetup", "ArmsComponent", "emulated_dynamixel", "goals_from_command", "open_arms", "wait_ports_file",
           "start_dynamixel_emulator"]   # goals_from_command: the one rule, bruce.control.arm_swing


def emulated_dynamixel(s: DynamixelSettings) -> DynamixelSettings:
    """An emulated chain is a Python process sharing 2 cores with the whole stack (replies late by tens of ms were
    seen at load 10): a 50 ms reply deadline and 20 silent cycles before a servo is declared dead. The fault
    reactions themselves are tested with the real settings (tests/hw/test_dynamixel_driver.py)."""
    return dataclasses.replace(s, timeout_margin_s=max(s.timeout_margin_s, 0.05),
                               max_consecutive_misses=max(s.max_consecutive_misses, 20))


@dataclass
class ArmSetup:
    """The opened arm driver and the emulator process it talks to (None on the robot), or the ports file of the
    HIL driver's chain it talks to (``ports_file``)."""

    arms: DynamixelArms
    emulated: bool
    emu_proc: subprocess.Popen | None = None
    tmpdir: str | None = None
    ports_file: str | None = None

    def chain_ended(self) -> bool:
        """The HIL driver's chain was ended by its owner (it removes the ports file before it closes the pty: the
        end of the run, not a fault)."""
        return self.ports_file is not None and not os.path.exists(self.ports_file)

    @property
    def emulator_pid(self) -> int | None:
        return None if self.emu_proc is None else self.emu_proc.pid

    def close(self) -> None:
        """Torque off and close the port, then stop the emulator and remove its folder."""
        try:
            if self.arms is not None:
                self.arms.close()
        except HardwareError:
            pass
        finally:
            if self.emu_proc is not None:
                self.emu_proc.send_signal(signal.SIGTERM)
                try:
                    self.emu_proc.wait(10)
                except subprocess.TimeoutExpired:
                    self.emu_proc.kill()
                    self.emu_proc.wait()
                self.emu_proc = None
            if self.tmpdir is not None:
                shutil.rmtree(self.tmpdir, ignore_errors=True)
                self.tmpdir = None


def start_dynamixel_emulator(s: DynamixelSettings, workdir: str, inject: list[str] | tuple[str, ...] = ()
                             ) -> tuple[subprocess.Popen, str]:
    """``python -m bruce.hw.dynamixel_emulator`` for the configured IDs; returns the process and its pty. The
    servos start at raw angle pi (joint angle 0 with the configured offsets): the driver then ramps to the hold."""
    pf = os.path.join(workdir, "dynamixel-port.json")
    cmd = [sys.executable, "-I", "-m", "bruce.hw.dynamixel_emulator", "--ports-file", pf,
           "--ids", ",".join(str(i) for i in s.ids), *(x for f in inject for x in ("--inject", f))]
    proc = subprocess.Popen(cmd, cwd="/", stdin=subprocess.DEVNULL)
    t_end = time.monotonic() + 30.0
    while not os.path.exists(pf):
        if proc.poll() is not None or time.monotonic() > t_end:
            proc.kill()
            proc.wait()
            raise HardwareError("the Dynamixel emulator process did not start")
        time.sleep(0.02)
    return proc, json.loads(Path(pf).read_text())["dynamixel"]


def wait_ports_file(path: str, timeout_s: float, stop=lambda: False) -> str:
    """The ``dynamixel`` pty named in ``path`` (JSON, written atomically by the HIL driver), waited for up to
    ``timeout_s`` or until ``stop()``; HardwareError when it does not come."""
    t_end = time.monotonic() + timeout_s
    while not os.path.exists(path):
        if stop() or time.monotonic() > t_end:
            raise HardwareError(f"no emulated Dynamixel chain: {path} was not written")
        time.sleep(0.05)
    port = json.loads(Path(path).read_text()).get("dynamixel")
    if not port:
        raise HardwareError(f"{path} names no emulated Dynamixel chain (robot.toml [arms] model = 'lumped'?)")
    return str(port)


def open_arms(emulated: bool = False, port: str | None = None, inject: tuple[str, ...] = (),
              robot: RobotConfig | None = None, ports_file: str | None = None, stop=lambda: False,
              wait_s: float = 300.0) -> ArmSetup:
    """The arm driver on the robot's port (``port`` or config), or on an emulated chain it starts, or (``emulated``
    with ``ports_file``) on the running emulated chain that file names, waited for up to ``wait_s`` or until
    ``stop()`` (the HIL driver builds its physics first); opened, not started. Raises HardwareError when the port
    cannot be opened (nothing left behind)."""
    robot = robot if robot is not None else load_robot()
    s = load_dynamixel(robot=robot)
    proc = tmpdir = None
    try:
        if emulated and ports_file:
            port = wait_ports_file(ports_file, wait_s, stop)
            s = emulated_dynamixel(s)
        elif emulated:
            tmpdir = tempfile.mkdtemp(prefix="bruce-arms-")
            proc, port = start_dynamixel_emulator(s, tmpdir, inject)
            s = emulated_dynamixel(s)
        arms = DynamixelArms(s, port).open()
    except BaseException:
        ArmSetup(None, emulated, proc, tmpdir).close()  # type: ignore[arg-type]
        raise
    return ArmSetup(arms, emulated, proc, tmpdir, ports_file if emulated else None)


class ArmsComponent:
    """The arm cycle between ``arms_command`` and ``arms`` (module docstring). :meth:`start` once (ping, configure,
    torque on holding where the arms are), then :meth:`step` every cycle, :meth:`stop` at the end (torque off)."""

    def __init__(self, arms: DynamixelArms, cfg: ArmsConfig, chain_ended=lambda: False) -> None:
        self.arms = arms
        self.chain_ended = chain_ended    # ArmSetup.chain_ended: a port error after it is the run's end
        self.ended = False
        self.cfg = cfg
        self.hold = cfg.hold.copy()
        self.rate_hz = float(arms.s.rate_hz)
        self.max_step = float(arms.s.goal_speed_rad_s) / self.rate_hz      # rad per cycle
        self.nm_per_amp = cfg.servo.stall_torque / cfg.servo.stall_current
        self.goal = self.hold.copy()
        self.rec = ARMS.zeros()
        self.report: dict[str, object] = {}
        self.cycles = 0
        self.incomplete = 0
        self.tracking_max = 0.0
        self.fault = ""
        beh = load_arm_behaviour()          # config/arms.toml: the swing and the safe state, the simulator's rules
        self.swing = ArmSwing(beh.swing, cfg)
        self.safety = ArmSafety(beh.safe_torque_off)

    def start(self) -> dict[str, object]:
        self.report = self.arms.start()
        self.arms.enable()
        m = self.arms.cycle(None)
        self.goal = np.clip(m.q, self.arms.lower, self.arms.upper)
        self.report["q_enable"] = m.q.tolist()
        return self.report

    def step(self, cmd: np.void | None, plan: np.void | None = None, verdict: bool = False) -> np.void:
        """:meth:`_cycle`; once the HIL driver has ended its chain (``chain_ended``: the stack's end), a port error
        ends the arm cycles quietly: the last record, torque_on 0, until the process is stopped."""
        if self.ended:
            return self.rec
        try:
            return self._cycle(cmd, plan, verdict)
        except HardwareError:
            if not self.chain_ended():
                raise
            self.ended = True
            self.rec["torque_on"] = 0
            return self.rec

    def _cycle(self, cmd: np.void | None, plan: np.void | None = None, verdict: bool = False) -> np.void:
        """One cycle: goals from ``cmd`` (an ``arms_command`` record or None), rate-limited, plus the swing offsets
        from ``plan`` (the walking plan or None, :class:`~bruce.control.arm_swing.ArmSwing`; not rate-limited: the
        swing has its own slew), written; the state read back as the ``arms`` record (``tick`` -1: real time;
        ``t_ns`` the monotonic time of the reading). ``verdict``: the stack's damping verdict (the supervisor's
        damp, a latched e-stop): the safe state, latched (:class:`~bruce.control.arm_swing.ArmSafety`: torque off
        on every arm servo, or the goals frozen where the arms are)."""
        target = np.clip(goals_from_command(cmd, self.hold), self.arms.lower, self.arms.upper)
        self.goal = self.goal + np.clip(target - self.goal, -self.max_step, self.max_step)
        wanted = np.clip(self.goal + self.swing.step(plan, 1.0 / self.rate_hz), self.arms.lower, self.arms.upper)
        if self.safety.update(verdict, self.rec["q"] if self.cycles else self.goal) and not self.safety.torque_on \
                and self.arms.enabled:
            self.arms.torque_off()
        goal = self.safety.goals(wanted)
        m = self.arms.cycle(goal if self.safety.torque_on else None)
        self.cycles += 1
        if not m.fresh.all():
            self.incomplete += 1
        if m.faulted and not self.fault:
            self.fault = m.fault_reason
        r = self.rec
        r["tick"], r["t_ns"] = -1, m.t_ns
        r["q"], r["dq"], r["current"] = m.q, m.dq, m.current
        r["tau"] = m.current * self.nm_per_amp
        r["q_goal"] = goal
        r["torque_on"] = int(self.arms.enabled)
        if self.arms.enabled and m.fresh.all() and self.cycles > self.rate_hz:   # after the first second's ramp
            self.tracking_max = max(self.tracking_max, float(np.max(np.abs(m.q - goal))))
        return r

    def stop(self) -> None:
        if not self.ended:
            self.arms.torque_off()

    def summary(self) -> dict[str, object]:
        """The process's part of the run summary: start report, health (bus counters, misses, hardware errors,
        temperatures, fault), cycles, incomplete cycles, the largest |q - q_goal| after the first second."""
        return {"start": self.report, "health": self.arms.health(), "cycles": self.cycles,
                "incomplete_cycles": self.incomplete, "fault": self.fault or None, "swing": self.swing.p.enabled,
                "swing_max_rad": self.swing.max_abs, "safe": self.safety.safe, "chain_ended": self.ended,
                "max_tracking_error_rad": self.tracking_max if self.cycles else math.nan}

