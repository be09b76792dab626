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
"""

from __future__ import annotations

import threading

import numpy as np

from bruce.config import RobotConfig
from bruce.hw.joint_map import JointMap
from bruce.hw.physics import MotorDrive, MotorState
from bruce.sim.metrics import Metrics
from bruce.sim.settings import load_sim_settings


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
                self.sim.arms.apply(d)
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
