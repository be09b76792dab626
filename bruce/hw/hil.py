"""Hardware-in-the-loop emulation: the device emulators backed by MuJoCo physics.

:class:`MujocoHil` owns a :class:`bruce.sim.driver.MujocoDriver` (model from config/robot.toml) and serves as

- the BEAR/CAN emulators' :class:`bruce.hw.physics.PhysicsBackend`: each ``exchange(t_ns, drive)`` advances the
  simulation to wall-clock time ``t_ns`` in physics steps, evaluating the emulated firmware's motor torque law
  ``drive.torque(p, v)`` at **every** step (motor angles from joint angles through the actuator map; joint torques
  ``tau = V^-T kappa``), then returns motor positions, velocities and torques;
- the IMU board emulator's :data:`bruce.hw.physics.ImuSource` (accelerometer, gyro, foot switches of the sim).

So the real serial protocol, driver and HardwareDriver code run end to end while the robot stands and walks in
simulation. Ground truth feeds the same outcome metrics as ``bruce sim`` (:attr:`metrics`). Time: the simulation follows the wall clock; when the host stalls for more than ``max_gap_s`` the
simulation advances at most ``max_gap_s`` (it runs slow rather than jumping), counted in :attr:`dilated_s`.
With ``lockstep=True`` the owner advances time explicitly (:meth:`advance`, one control period per tick of the
lockstep runner) and exchanges only latch the drive and read the state: deterministic physics whatever the load.
Until the emulated actuators are first enabled (``hold_until_enabled``), the simulation does not advance: the robot
is "held in its stand" while the driver configures the devices, as an operator holds the real robot. A MuJoCo
divergence is detected as in the MuJoCo driver (:attr:`bruce.sim.driver.MujocoDriver.diverged`) and stops the
physics.

With arm bodies (``robot.toml [arms] model = "bodies"``), :meth:`MujocoHil.arm_chain` is the emulated Dynamixel chain
of the arms (:class:`bruce.hw.dynamixel_emulator.DynamixelChainEmulator`, protocol 2.0 on a pty) backed by MuJoCo's
arms (:class:`HilArmPhysics`): the arms process's SYNC_WRITE goals are the goals of the simulated servos
(:class:`bruce.sim.arm_servos.ArmServos`), its SYNC_READ returns MuJoCo's arm joints, and a servo's torque off (a
write, a hardware error's shutdown, a REBOOT) removes that servo's drive. The chain's servos start torque off, as
real ones power up: the arms hang in the physics until the arms process enables them.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

import numpy as np

from bruce.config import RobotConfig
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.faults import Faults
from bruce.hw.joint_map import JointMap
from bruce.hw.physics import MotorDrive, MotorState
from bruce.sim.metrics import Metrics
from bruce.sim.settings import load_sim_settings

if TYPE_CHECKING:
    from bruce.hw.dynamixel_driver import DynamixelSettings


class MujocoHil:
    def __init__(self, robot: RobotConfig, sim_settings=None, terrain: str = "flat", pushes: tuple = (),
                 max_gap_s: float = 0.0015, hold_until_enabled: bool = True, sim=None,
                 lockstep: bool = False) -> None:
        import mujoco

        from bruce.sim.driver import MujocoDriver

        self._mj = mujoco
        self.sim = sim if sim is not None else MujocoDriver(robot, sim_settings or load_sim_settings(),
                                                            terrain=terrain, pushes=pushes)
        self.lockstep = lockstep
        self.map = JointMap()
        self.lock = threading.RLock()
        self.max_gap_s = max_gap_s
        self.dt = float(self.sim.model.opt.timestep)
        self._t_ns: int | None = None
        self._drive = MotorDrive.off(10)
        self.dilated_s = 0.0
        self.steps = 0
        self._kappa = np.zeros(10)
        self.hold_until_enabled = hold_until_enabled
        self.released = False

        self.metrics = Metrics.for_robot(robot, tuple(pushes), self.sim.ground_height)
        self.walking = lambda: False  # set by the owner (e.g. from the operator's ``user`` segment)
        self.arm_off: np.ndarray | None = None   # arm motors whose servo has its torque off (HilArmPhysics)

    def _motor_state(self) -> MotorState:
        q, dq, _ = self.sim.read_joints()
        return MotorState(self.map.actuator_pos(q), self.map.actuator_vel(dq), self._kappa.copy())

    def _step_physics(self, n: int) -> None:
        """``n`` physics steps under the latched drive (the firmware's law at every step)."""
        m, d = self.sim.model, self.sim.data
        dr = self._drive
        for _ in range(n):
            if self.sim.diverged is not None:     # MuJoCo reset a diverged state: the physics stops (failed run)
                break
            t_before = d.time
            p = self.map.actuator_pos(d.qpos[7:17])
            v = self.map.actuator_vel(d.qvel[6:16])
            self._kappa = dr.torque(p, v)
            tau = self.map.joint_torque(self._kappa)
            d.ctrl[:10] = tau
            self.sim.tau_applied[:] = tau
            if m.nu > 10:
                d.ctrl[10] = self.sim.seesaw_target
            d.xfrc_applied[self.sim._base, :3] = self.sim._push_force(d.time)
            if self.sim.arms is not None:      # arm bodies (#25): the simulated servos hold them here too
                arms = self.sim.arms
                arms.apply(d)
                if self.arm_off is not None:   # some servos of the emulated chain torque off: no drive on them
                    arms.pwm[self.arm_off] = 0.0
                    arms.tau_drive[self.arm_off] = 0.0
                    d.ctrl[arms.aid[self.arm_off]] = 0.0
            self._mj.mj_step(m, d)
            self.sim.check_divergence(t_before)
        self.steps += n

    def advance(self, dt: float) -> None:
        """Lockstep: advance the simulation by ``dt`` seconds under the drive latched by the last exchange."""
        with self.lock:
            self._step_physics(int(round(dt / self.dt)))

    def exchange(self, t_ns: int, drive: MotorDrive) -> MotorState:
        if self.lockstep:
            with self.lock:
                self._drive = drive
                return self._motor_state()
        with self.lock:
            if self._t_ns is None:
                self._t_ns = t_ns
            gap = (t_ns - self._t_ns) * 1e-9
            if gap > self.max_gap_s:
                self.dilated_s += gap - self.max_gap_s
                gap = self.max_gap_s
            n = int(gap / self.dt)
            dr = self._drive
            if self.hold_until_enabled and not self.released:
                if not np.any(dr.tau_max > 0):
                    n = 0  # still held in the stand (motors unpowered): the simulation waits
                else:
                    self.released = True
            self._step_physics(n)
            if n:
                self._t_ns += int(n * self.dt * 1e9)
                p, R = self.sim.base_pose()
                v, w = self.sim.base_twist()
                self.metrics.update(self.sim.t, self.sim.com(), R, v, w, bool(self.walking()))
            if gap >= self.max_gap_s:
                self._t_ns = t_ns
            self._drive = drive
            return self._motor_state()

    def imu_source(self, t_ns: int):
        with self.lock:
            acc, gyro, contacts = self.sim.read_sense()
        return acc, gyro, contacts

    def base(self) -> tuple[np.ndarray, np.ndarray]:
        with self.lock:
            return self.sim.base_pose()

    def arm_chain(self, s: DynamixelSettings, faults: Faults | None = None) -> DynamixelChainEmulator:
        """The arms' emulated Dynamixel chain (``s.ids`` on a pty, not started) backed by MuJoCo's arms
        (:class:`HilArmPhysics`); needs arm bodies."""
        return DynamixelChainEmulator(s.ids, faults, physics=HilArmPhysics(self, s))


class HilArmPhysics:
    """MuJoCo's arm joints behind an emulated Dynamixel chain (:class:`bruce.hw.dynamixel_emulator.ServoPhysics`):
    the servo model of :class:`bruce.sim.arm_servos.ArmServos` in the physics steps of :class:`MujocoHil`.

    Units: the driver's joint convention inverted (``config/hardware.toml [dynamixel]``, servo order = joint order
    of ``robot.toml [arms]``): raw servo angle ``sign * q + offset`` [rad] -> ticks (``rad_per_tick``), velocity
    ``sign * dq`` -> ticks/s, current ``sign * I`` [A] -> present-current units (``amp_per_unit``), so the driver's
    readings are MuJoCo's joints to one tick. Every call takes the physics' lock (the chain's device thread beside
    the thread that steps the physics)."""

    def __init__(self, hil: MujocoHil, s: DynamixelSettings) -> None:
        servos = hil.sim.arms
        if servos is None:
            raise ValueError("the HIL model has no arm bodies (robot.toml [arms] model = 'lumped')")
        if len(s.ids) != len(servos.goal):
            raise ValueError(f"{len(s.ids)} Dynamixel ids for {len(servos.goal)} arm joints")
        self.hil = hil
        self.servos = servos
        self.sign = np.asarray(s.signs, float)
        self.offset = np.asarray(s.offsets_rad, float)
        self.rad_per_tick = float(s.rad_per_tick)
        self.amp_per_unit = float(s.amp_per_unit)
        self.on = np.zeros(len(s.ids), bool)
        self._goal = np.full(len(s.ids), np.nan)
        with hil.lock:
            self._set_drive()

    def _set_drive(self) -> None:
        self.servos.torque_on = bool(self.on.any())
        self.hil.arm_off = None if self.on.all() else ~self.on

    def drive(self, k: int, on: bool, goal_ticks: int) -> None:
        with self.hil.lock:
            g = self._goal
            g[:] = np.nan                      # ArmServos.set_goal keeps a NaN joint's goal: only servo k changes
            g[k] = self.sign[k] * (goal_ticks * self.rad_per_tick - self.offset[k])
            self.servos.set_goal(g)
            if bool(on) != bool(self.on[k]):
                self.on[k] = on
                self._set_drive()

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self.hil.lock:
            q, dq, current, _tau = self.servos.read(self.hil.sim.data)
        return ((self.sign * q + self.offset) / self.rad_per_tick, self.sign * dq / self.rad_per_tick,
                self.sign * current / self.amp_per_unit)
