"""Lockstep hardware-in-the-loop driver component: the stack's clock, like the MuJoCo driver component, but the
joint and IMU readings travel through the real hardware path.

Per tick, ``control_dt * driver.rate_hz`` times (2 at 500 Hz control and a 1 kHz driver): MuJoCo advances that
fraction of the control period under the emulated BEAR firmware's torque law
(:meth:`bruce.hw.hil.MujocoHil.advance`), the IMU board emulator puts a fresh frame on its pty, then
:class:`bruce.hw.driver.HardwareDriver` runs one real bus cycle (BEAR protocol over a pseudo-terminal, pyserial,
the resynchronising parsers, the one command interpretation of :mod:`bruce.control.joint_command`, torque -> iq,
stale-command -> damping) and its ``joints``/``sense`` records are published. Ground truth (metrics, log) and the
scenario operator (``user``) come from
:class:`bruce.threads.sim_driver.SimDriverComponent`, which this subclasses, so ``bruce launch robot --emulated``
prints the ``bruce sim`` summary, plus ``hw_faults``. Faults (``--inject``) are injected into both emulators.

Time: command freshness is the robot's rule (``config/hardware.toml`` ``command_deadline_s``, ``stale_latch_s``) on
the stack's clock: the receiver's simulated time at each bus cycle minus the tick time the blackboard recorded at the
command's write (the driver contract of :class:`bruce.threads.sim_driver.SimDriverComponent`), so the emulated walk
exercises the robot's stale-command rule. Device deadlines stay in wall time.

Arm bodies (``robot.toml [arms] model = "bodies"``, issue 25): the arms' emulated Dynamixel chain runs here, backed
by MuJoCo's arms (:meth:`bruce.hw.hil.MujocoHil.arm_chain`), and its pty reaches the arms process
(:mod:`bruce.threads.arms` ``--ports-file``) through ``arm_ports_file`` (``{"dynamixel": "/dev/pts/N", "pid": ...}``),
as the BEAR and IMU ptys reach the hardware driver. The arms process, not this component, then publishes ``arms``
(the Dynamixel readings of MuJoCo's joints); SIGUSR1 (SIGUSR2) to this process injects an overload (overheating)
into the right elbow's servo (id 13), as to the standalone chain's process. Lumped arms: no chain (the arms process
runs its own emulated chain).
"""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path
from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.hw import dynamixel_protocol as dp
from bruce.hw.dynamixel_driver import load_dynamixel
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.faults import Faults
from bruce.hw.health import health_record
from bruce.hw.hil import MujocoHil
from bruce.hw.rig import EmulatedRig
from bruce.hw.settings import HardwareSettings, load_hardware
from bruce.threads.sim_driver import SimDriverComponent


HEALTH_EVERY = 50
"""Ticks between two ``hw_health`` records (0.1 s at 500 Hz; the driver's health is not read by the control)."""


def hil_settings(s: HardwareSettings) -> HardwareSettings:
    """Lockstep HIL: the robot's command rule unchanged (judged on the stack's simulated clock); device deadlines
    generous (the emulators share the interpreter, and a lockstep tick may take longer than its simulated period)."""
    return s.with_(bear={"timeout_margin_s": max(s.bear.timeout_margin_s, 0.005), "watchdog_us": 10_000_000},
                   driver={"joint_deadline_s": 2.0})


class HilDriverComponent(SimDriverComponent):
    def __init__(self, robot: RobotConfig, settings, scenario, hw: HardwareSettings | None = None,
                 inject: tuple[str, ...] = (), seed: int = 0, bringup: bool = False,
                 arm_ports_file: str | None = None) -> None:
        super().__init__(robot, settings, scenario)
        self.hw_settings = hil_settings(hw or load_hardware())
        self.hil = MujocoHil(robot, sim=self.drv, lockstep=True)
        self.faults = Faults.parse(list(inject), seed=seed)
        self.imu_faults = Faults.parse(list(inject), seed=seed + 1)
        self.rig = EmulatedRig(robot, self.hw_settings, faults=self.faults, imu_faults=self.imu_faults,
                               physics=self.hil, imu_source=self.hil.imu_source, imu_rate_hz=200.0).__enter__()
        self.hwd = self.rig.driver
        # bring-up mode (#19), explicit only (`bruce launch robot --emulated --bringup`): the torque limits x
        # [health] bringup_torque_scale, published in hw_health as the hardware process does (`bruce shm ls`)
        self.hwd.power.bringup = bool(bringup)
        self.outputs = (*self.outputs, "hw_health")
        self._out = None
        self._damping = True
        self._closed = False
        self.bus_cycles_per_tick = max(1, int(round(settings.control_dt * self.hw_settings.driver.rate_hz)))
        self.arm_chain: DynamixelChainEmulator | None = None
        self.arm_faults = Faults.parse(list(inject), seed=seed + 2)
        self.arm_ports_file = arm_ports_file
        if self.drv.arms is not None:   # arm bodies: the Dynamixel chain behind MuJoCo's arms (module docstring)
            dxl = load_dynamixel(robot=robot)
            try:
                self.arm_chain = self.hil.arm_chain(dxl, self.arm_faults)
                self.arm_chain.start()
            except BaseException:
                self.rig.close()
                raise
            self.outputs = tuple(n for n in self.outputs if n != "arms")   # the arms process's segment
            if arm_ports_file:     # the stack's driver process: the arms process waits for this file
                tmp = Path(arm_ports_file).with_suffix(".tmp")
                tmp.write_text(json.dumps({"dynamixel": self.arm_chain.port, "pid": os.getpid()}))
                os.replace(tmp, arm_ports_file)
                if threading.current_thread() is threading.main_thread():
                    target = dxl.ids[min(2, len(dxl.ids) - 1)]
                    chain = self.arm_chain
                    signal.signal(signal.SIGUSR1, lambda *_: chain.request_hw_error(target, dp.HwError.OVERLOAD))
                    signal.signal(signal.SIGUSR2, lambda *_: chain.request_hw_error(target, dp.HwError.OVERHEATING))

    def start(self) -> dict[str, np.void]:
        self.hwd.start(skip_ramp=True)  # the simulated robot starts standing: hold the measured pose
        self.rig.imu_emu.emit_now()
        self._out = self.hwd.step(None, now_ns=0)
        return self._publish(0)

    def _publish(self, tick: int) -> dict[str, np.void]:
        out = super()._publish(tick)  # ground-truth records and the scenario's user record
        if self._out is not None:
            j, s = out["joints"], out["sense"]
            for k, v in self._out.joints.items():
                if k not in ("t_ns", "t_sample_ns"):
                    j[k] = v
            for k, v in self._out.sense.items():
                if k not in ("t_ns", "t_sample_ns"):
                    s[k] = v
        if tick % HEALTH_EVERY == 0:   # the hardware process's cadence (every 100 bus cycles at 1 kHz)
            out["hw_health"] = health_record(self.hwd)
        if self.arm_chain is not None:   # the arms process publishes the arms (read through the chain)
            out.pop("arms", None)
        return out

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void], *, written_ns: Mapping[str, int],
             now_ns: int, force_damping: bool = False) -> dict[str, np.void]:
        """The driver contract of :class:`SimDriverComponent`: the command (its blackboard write time
        ``written_ns["command_joints"]``) is judged by the hardware driver at each bus cycle ``i`` of the tick, at
        ``now_ns + i * bus period`` (lockstep: the clock is the simulation; cycle 0 at ``now_ns``, as the MuJoCo
        driver judges it)."""
        rec = inputs.get("command_joints")
        written = 0 if rec is None else int(written_ns["command_joints"])
        self._log(tick - 1, inputs)
        n = self.bus_cycles_per_tick
        damping = False
        for i in range(n):  # the driver's own rate (1 kHz) under the control rate (500 Hz), as on the robot
            self.hil.advance(self.settings.control_dt / n)
            self.rig.imu_emu.emit_now()
            now = int(now_ns) + int(round(i * self.settings.control_dt / n * 1e9))
            self._out = o = self.hwd.step(rec, written_ns=written, now_ns=now, force_damping=force_damping)
            damping = damping or o.damping
        o.damping = damping
        if o.damping and not self._damping:
            self.damping_events.append(float(self.drv.t))
        self._damping = o.damping
        self.drv.damping_since = self.drv.t if o.damping else None  # for the trajectory log
        p, R = self.drv.base_pose()
        v, w = self.drv.base_twist()
        walking = self.scenario is not None and self.scenario.command_at(self.drv.t).walk
        self.metrics.update(self.drv.t, self.drv.com(), R, v, w, walking)
        if self.drv.diverged is not None:
            self.metrics.diverge(*self.drv.diverged)
        return self._publish(tick)

    def arms_summary(self) -> dict[str, float] | None:
        """With the Dynamixel chain: MuJoCo's arm tracking error against the goals the arms process wrote through
        it (the swing and the safe state are the arms process's: ``hw_faults.arms``); otherwise None."""
        if self.arm_chain is None:
            return None
        return {"max_tracking_error_rad": self.arm_tracking_max, "dynamixel_chain": True}

    def command_counters(self) -> dict[str, object]:
        """The hardware driver's command interpretation (the MuJoCo driver's own is not used here)."""
        return self.hwd.commands.counters.as_dict()

    def hw_faults(self) -> dict[str, object]:
        h = self.hwd.health()
        h["injected"] = {"bear": dict(self.faults.injected), "imu": dict(self.imu_faults.injected)}
        h["emulator_errors"] = [repr(e) for e in self.rig.emulator_errors()]
        if self.arm_chain is not None:
            h["injected"]["dynamixel"] = dict(self.arm_faults.injected)
            h["arm_chain_requests"] = self.arm_chain.requests
            if self.arm_chain.error is not None:
                h["emulator_errors"].append(repr(self.arm_chain.error))
        return h

    def close(self) -> None:
        """End in damping, then stop the emulators (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.hwd.stop()
        finally:
            self.rig.close()
            if self.arm_chain is not None:
                if self.arm_ports_file:    # first: the arms process then takes the closed pty for the run's end
                    try:
                        os.unlink(self.arm_ports_file)
                    except OSError:
                        pass
                self.arm_chain.stop()
