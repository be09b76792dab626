"""The MuJoCo driver: physics, sensors, and joint commands applied the way the BEAR actuators apply them.

Per control tick (``settings.control_dt``, 2 ms at 500 Hz) the driver runs ``settings.substeps`` physics steps
(0.5 ms each). In every physics step the joint torque is evaluated from the latest command, like the BEAR's 2 kHz
internal loop:

- ``MODE_TORQUE``: ``tau = tau_ff``
- ``MODE_PD``: ``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` (BEAR "force" mode)
- ``MODE_DAMPING`` (also used when the command is older than ``command_deadline_s`` or never arrived):
  ``tau = -damping_kd * dq``

and clamped to ``robot.actuators.torque_max``. All joint quantities are DH joint space (package docstring).
Pushes are applied at the torso's centre of mass in the heading frame (0 deg forward, 90 deg left).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bruce.config import RobotConfig
from bruce.model.mjcf import build_mjcf
from bruce.model.structure import CONTACT_POINTS
from bruce.sim.push import Push  # noqa: F401  (re-exported: bruce.sim.driver.Push)
from bruce.sim.settings import SimSettings
from bruce.sim.terrain import terrain_xml

from bruce.shm.schemas import CommandMode  # noqa: E402  (the one numbering of command modes)

MODE_DAMPING = int(CommandMode.DAMPING)
MODE_TORQUE = int(CommandMode.TORQUE)
MODE_PD = int(CommandMode.PD_TORQUE)


@dataclass
class JointTarget:
    """A joint command as the driver receives it (DH joint space, 10 joints, right leg first).

    ``stamp`` [s] is the (simulated) time the command was computed; it is stale after ``command_deadline_s``.
    """

    mode: int
    tau_ff: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    stamp: float


class MujocoDriver:
    """Owns a MuJoCo model and data; produces sensor readings, applies joint commands."""

    def __init__(self, robot: RobotConfig, settings: SimSettings, terrain: str = "flat",
                 pushes: tuple[Push, ...] = ()) -> None:
        self.robot = robot
        self.settings = settings
        world, act, self.ground_height = terrain_xml(terrain, settings.terrain)
        self.xml = build_mjcf(robot, timestep=settings.timestep, extra_world=world, extra_actuator=act,
                              contact_solref=settings.contact_solref)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.terrain = terrain
        self.pushes = tuple(sorted(pushes, key=lambda p: p.t))
        self._rng = np.random.default_rng(settings.seed)
        m = self.model
        self._base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
        self._foot_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{p}_{leg}")
                                     for p, leg in CONTACT_POINTS])
        self._switch_N = np.array([robot.foot.toe_switch_N if p == "toe" else robot.foot.heel_switch_N
                                   for p, _ in CONTACT_POINTS])
        acc = m.sensor("imu_acc")
        gyr = m.sensor("imu_gyro")
        self._acc_adr = slice(acc.adr[0], acc.adr[0] + 3)
        self._gyr_adr = slice(gyr.adr[0], gyr.adr[0] + 3)
        self._tau_max = robot.actuators.torque_max
        self._cmd: JointTarget | None = None
        self._f6 = np.zeros(6)
        self.tau_applied = np.zeros(10)
        self.stale_ticks = 0
        self.damping_since: float | None = None   # sim time the driver entered damping (None while commanded)
        self.seesaw_target = 0.0
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def reset(self, legs: np.ndarray | None = None) -> None:
        """Put the robot upright with both legs in ``legs`` (DH, 5 values, default ``joints.stand``), soles on the
        ground, at rest."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        legs = self.robot.joints.stand if legs is None else np.asarray(legs, float)
        d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        d.qpos[7:12] = legs
        d.qpos[12:17] = legs
        d.qpos[2] = 0.0
        mujoco.mj_kinematics(m, d)
        z_sole = min(d.site(f"{p}_{leg}").xpos[2] for p, leg in CONTACT_POINTS)
        d.qpos[2] = self.ground_height - z_sole + self.settings.start_height_margin
        mujoco.mj_forward(m, d)
        self._cmd = None
        self.damping_since = 0.0

    # ------------------------------------------------------------------ commands
    def apply(self, cmd: JointTarget | None) -> None:
        """Latch a new joint command (``None`` keeps the previous one)."""
        if cmd is not None:
            self._cmd = cmd

    def _torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        c = self._cmd
        t = self.t
        if c is None or c.mode == MODE_DAMPING or (t - c.stamp) > self.settings.command_deadline_s + 1e-9:
            if c is not None and c.mode != MODE_DAMPING and self.damping_since is None:
                self.stale_ticks += 1
            if self.damping_since is None:
                self.damping_since = t
            return -self.settings.damping_kd * dq
        self.damping_since = None
        if c.mode == MODE_PD:
            tau = c.tau_ff + c.kp * (c.q_ref - q) + c.kd * (c.dq_ref - dq)
        else:
            tau = c.tau_ff
        return np.clip(tau, -self._tau_max, self._tau_max)

    def _push_force(self, t: float) -> np.ndarray:
        f = np.zeros(3)
        for p in self.pushes:
            if p.t <= t < p.t + p.duration:
                R = self.data.xmat[self._base].reshape(3, 3)
                yaw = np.arctan2(R[1, 0], R[0, 0])
                a = yaw + np.deg2rad(p.angle_deg)
                f += p.force * np.array([np.cos(a), np.sin(a), 0.0])
        return f

    def step(self) -> None:
        """Advance one control period, evaluating the joint command at every physics step."""
        m, d = self.model, self.data
        for _ in range(self.settings.substeps):
            q = d.qpos[7:17]
            dq = d.qvel[6:16]
            tau = self._torque(q, dq)
            d.ctrl[:10] = tau
            self.tau_applied[:] = tau
            if m.nu > 10:
                d.ctrl[10] = self.seesaw_target
            d.xfrc_applied[self._base, :3] = self._push_force(d.time)
            mujoco.mj_step(m, d)

    # ------------------------------------------------------------------ readings
    def contact_forces(self) -> np.ndarray:
        """Normal force [N] on each contact geom (toe_r, heel_r, toe_l, heel_l)."""
        m, d = self.model, self.data
        out = np.zeros(4)
        for i in range(d.ncon):
            c = d.contact[i]
            for k, g in enumerate(self._foot_geoms):
                if c.geom1 == g or c.geom2 == g:
                    mujoco.mj_contactForce(m, d, i, self._f6)
                    out[k] += abs(self._f6[0])
        return out

    def read_sense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(accel [m/s^2], gyro [rad/s], contacts[4] bool)``: IMU specific force and rate in the IMU (= base) frame
        with configured noise and bias, and the foot switches (toe_r, heel_r, toe_l, heel_l)."""
        s = self.settings
        acc = self.data.sensordata[self._acc_adr] + s.accel_bias
        gyr = self.data.sensordata[self._gyr_adr] + s.gyro_bias
        if s.accel_noise_std > 0:
            acc = acc + self._rng.normal(0.0, s.accel_noise_std, 3)
        if s.gyro_noise_std > 0:
            gyr = gyr + self._rng.normal(0.0, s.gyro_noise_std, 3)
        return acc.copy(), gyr.copy(), self.contact_forces() >= self._switch_N

    def read_joints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, dq, tau)`` of the ten leg joints (DH joint space; tau is the torque applied in the last step)."""
        d = self.data
        return d.qpos[7:17].copy(), d.qvel[6:16].copy(), self.tau_applied.copy()

    # ------------------------------------------------------------------ ground truth (for summaries and tests)
    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p_wb, R_wb)``: true base position and orientation."""
        return self.data.qpos[:3].copy(), self.data.xmat[self._base].reshape(3, 3).copy()

    def base_twist(self) -> tuple[np.ndarray, np.ndarray]:
        """``(v_wb world, w_bb base)``."""
        return self.data.qvel[:3].copy(), self.data.qvel[3:6].copy()

    def com(self) -> np.ndarray:
        """True whole-body CoM in world [m]."""
        return self.data.subtree_com[self._base].copy()
