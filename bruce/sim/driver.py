"""The MuJoCo driver: physics, sensors, and joint commands applied the way the BEAR actuators apply them.

Per control tick (``settings.control_dt``, 2 ms at 500 Hz) the driver runs ``settings.substeps`` physics steps
(0.5 ms each). What a command means is decided once per tick by the one command interpretation every driver uses
(:mod:`bruce.control.joint_command`: modes, finite checks, torque limits, freshness from the blackboard's write time
on the receiver's clock, damping past ``command_deadline_s``); the resulting
:class:`~bruce.control.joint_command.Action` is evaluated in every physics step, like the BEAR's 2 kHz internal
loop:

- ``MODE_TORQUE``: ``tau = tau_ff``
- ``MODE_PD``: ``tau = tau_ff + kp (q_ref - q) + kd (dq_ref - dq)`` (BEAR "force" mode)
- damping (``MODE_DAMPING``, a stale command, none yet, or forced): ``tau = -damping_kd * dq``

clamped to ``robot.actuators.torque_max`` (and, with the realism's ``motor_limits``, per BEAR motor in actuator
space: :func:`bruce.sim.realism.clip_motor_torques`). With the realism's ``perturbed_plant`` the MuJoCo model is
built from a perturbed copy of ``robot`` (:func:`bruce.sim.realism.plant`); everything else the driver does (stand
pose, foot switches, limits) uses the nominal ``robot``. All joint quantities are DH joint space (package docstring).
Pushes are applied at the centre of mass of their link (torso by default, :mod:`bruce.sim.push`), horizontal in the
heading frame (0 deg forward, 90 deg left).

Divergence: when MuJoCo finds a NaN, inf or huge value in the state (its "Nan, Inf or huge value in QACC" warning,
after which it resets the data and time rewinds), the driver records :attr:`MujocoDriver.diverged` (simulated time
and MuJoCo's message) and stops advancing: the run is failed with that reason
(:meth:`bruce.sim.metrics.Metrics.diverge`), never "stayed up".
"""

from __future__ import annotations

import mujoco
import numpy as np

from bruce.config import RobotConfig
from bruce.control.joint_command import (MODE_DAMPING, MODE_PD, MODE_TORQUE, Action,  # noqa: F401 (re-exported)
                                         CommandInterpreter, CommandRules, JointCommand, Reason)
from bruce.model.mjcf import build_mjcf
from bruce.model.structure import CONTACT_POINTS
from bruce.sim.arm_servos import ArmServos
from bruce.sim.push import PUSH_BODIES, Push, push_bodies, push_forces  # Push re-exported: bruce.sim.driver.Push
from bruce.sim.realism import Realism, RealismParams, clip_motor_torques, load_realism, motor_torque_max, plant
from bruce.sim.settings import SimSettings
from bruce.sim.terrain import terrain_model

_DIVERGED = {int(mujoco.mjtWarning.mjWARN_BADQPOS): "QPOS", int(mujoco.mjtWarning.mjWARN_BADQVEL): "QVEL",
             int(mujoco.mjtWarning.mjWARN_BADQACC): "QACC"}


def command_rules(robot: RobotConfig, settings: SimSettings) -> CommandRules:
    """The MuJoCo driver's command rules (``config/sim.toml`` ``[driver]``, ``robot.toml`` torque limit)."""
    return CommandRules.from_settings(settings.command_deadline_s, settings.damping_kd, robot.actuators.torque_max,
                                      robot.joints.lower, robot.joints.upper)


class MujocoDriver:
    """Owns a MuJoCo model and data; produces sensor readings, applies joint commands."""

    def __init__(self, robot: RobotConfig, settings: SimSettings, terrain: str = "flat",
                 pushes: tuple[Push, ...] = (), realism: RealismParams | None = None) -> None:
        self.robot = robot
        self.settings = settings
        # sensor noise, quantization, latency, motor limits, perturbed plant ([realism] unless given; off: unchanged)
        self.realism = Realism(load_realism() if realism is None else realism)
        self.plant_robot, plant_joints = plant(robot, self.realism.p)
        tr = terrain_model(terrain, settings.terrain)
        self.ground_height = tr.ground_height
        self.xml = build_mjcf(self.plant_robot, timestep=settings.timestep, contact_solref=settings.contact_solref,
                              **tr.mjcf_kwargs())
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        if plant_joints is not None:     # the leg joints' dofs are 6..15 (after the free joint), package order
            for k, v in plant_joints.items():
                getattr(self.model, f"dof_{k}")[6:16] = v
        self.data = mujoco.MjData(self.model)
        self.terrain = terrain
        self.pushes = tuple(sorted(pushes, key=lambda p: p.t))
        self._rng = np.random.default_rng(settings.seed)
        m = self.model
        self._base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
        self._push_targets = push_bodies(self.pushes) or ("torso",)
        self._push_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PUSH_BODIES[b])
                                   for b in self._push_targets])
        self._foot_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{p}_{leg}")
                                     for p, leg in CONTACT_POINTS])
        self._foot_index = {int(g): k for k, g in enumerate(self._foot_geoms)}   # geom id -> contact point
        self._pyramidal = m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        self._switch_N = np.array([robot.foot.toe_switch_N if p == "toe" else robot.foot.heel_switch_N
                                   for p, _ in CONTACT_POINTS])
        acc = m.sensor("imu_acc")
        gyr = m.sensor("imu_gyro")
        self._acc_adr = slice(acc.adr[0], acc.adr[0] + 3)
        self._gyr_adr = slice(gyr.adr[0], gyr.adr[0] + 3)
        self.commands = CommandInterpreter(command_rules(robot, settings))
        self.action: Action = self.commands.decide(0)   # nothing received yet: damping
        self._f6 = np.zeros(6)
        self.tau_applied = np.zeros(10)
        # per physics step: views into MuJoCo's buffers (stable for the life of ``data``; mj_resetData keeps them)
        # and scratch, so that a step allocates nothing and reads no attribute twice (each MjData attribute read
        # builds a new array object, ~0.5-2 us)
        d = self.data
        self._q, self._dq, self._ctrl = d.qpos[7:17], d.qvel[6:16], d.ctrl[:10]
        self._tau_tmp = np.zeros(10)
        self._motor_limits = self.realism.motor_limits
        self._motor_max = motor_torque_max(robot)
        self._kappa = np.zeros(10)
        self.motor_clipped = 0            # physics steps in which a motor limit clipped the applied torques
        self._acc, self._gyr = d.sensordata[self._acc_adr], d.sensordata[self._gyr_adr]
        self._p_wb, self._R_wb = d.qpos[:3], d.xmat[self._base].reshape(3, 3)
        self._v_wb, self._w_bb, self._com = d.qvel[:3], d.qvel[3:6], d.subtree_com[self._base]
        self._control_dt = settings.control_dt
        self._warnings = d.warning.number
        self._substeps = int(settings.substeps)
        self._seesaw = m.nu > 10
        self._push_windows = tuple((p.t, p.t + p.duration) for p in self.pushes)
        self._push_zero = np.zeros((len(self._push_ids), 3))
        self._push_written = True         # False while the push forces last written are zeros (nothing to rewrite)
        self._contacts: np.ndarray | None = None   # contact_forces() of the current physics state (None: not yet)
        self.stale_ticks = 0
        self.damping_since: float | None = None   # sim time the driver entered damping (None while commanded)
        self.diverged: tuple[float, str] | None = None   # (sim time, MuJoCo's message) once the physics diverged
        self.seesaw_target = 0.0
        self.arms = ArmServos.attach(self.model, robot)   # the arm servos (issue 25); None with lumped arms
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
        if self.arms is not None:
            self.arms.reset(d)
        d.qpos[2] = 0.0
        mujoco.mj_kinematics(m, d)
        z_sole = min(d.site(f"{p}_{leg}").xpos[2] for p, leg in CONTACT_POINTS)
        d.qpos[2] = self.ground_height - z_sole + self.settings.start_height_margin
        mujoco.mj_forward(m, d)
        self._contacts = None
        self._push_written = True
        self.commands = CommandInterpreter(self.commands.rules)
        self.action = self.commands.decide(0)
        self.damping_since = 0.0
        self.diverged = None

    # ------------------------------------------------------------------ commands
    def command(self, cmd: JointCommand | np.void | None, written_ns: int, now_ns: int,
                force_damping: bool = False) -> Action:
        """Interpret the current ``command_joints`` record (``cmd``; ``None``: nothing published) written at
        ``written_ns`` by the blackboard's clock, at the receiver's ``now_ns`` (same clock), and latch the resulting
        action for the next :meth:`step`. ``force_damping``: supervisor verdict / latched e-stop."""
        return self.apply(self.commands.step(cmd, written_ns, now_ns, force_damping))

    def apply(self, action: Action) -> Action:
        """Latch an interpreted action for the next :meth:`step` (bookkeeping of the damping episodes); with the
        realism latency on, the action latched is the one of ``latency_cycles`` calls ago."""
        action = self.realism.commands.push(action)
        self.action = action
        if action.damping:
            if self.damping_since is None:
                self.damping_since = self.t
                self.stale_ticks += action.reason == Reason.STALE
        else:
            self.damping_since = None
        return action

    def _push_force(self, t: float) -> np.ndarray:
        """Forces [N] on the push targets' COMs (rows of ``_push_ids``), horizontal in the base's heading frame."""
        R = self.data.xmat[self._base].reshape(3, 3)
        return push_forces(self.pushes, self._push_targets, t, float(np.arctan2(R[1, 0], R[0, 0])))

    def _apply_pushes(self, t: float) -> None:
        """Write the push forces at ``t`` [s] into ``xfrc_applied``. Outside every push window they are zeros
        (:func:`bruce.sim.push.push_forces` with no push active, the same test), written once: MuJoCo never
        changes ``xfrc_applied``, so rewriting zeros each step only costs the heading and the array."""
        if any(t0 <= t < t1 for t0, t1 in self._push_windows):
            self.data.xfrc_applied[self._push_ids, :3] = self._push_force(t)
            self._push_written = True
        elif self._push_written:
            self.data.xfrc_applied[self._push_ids, :3] = self._push_zero
            self._push_written = False

    def step(self) -> None:
        """Advance one control period, evaluating the latched action at every physics step. After a divergence the
        physics no longer advances (its state was reset by MuJoCo and is meaningless)."""
        m, d = self.model, self.data
        tau, ctrl = self.tau_applied, self._ctrl
        for _ in range(self._substeps):
            if self.diverged is not None:
                return
            t_before = d.time
            self.action.torque(self._q, self._dq, out=tau, tmp=self._tau_tmp)   # tau_applied: the applied torque
            if self._motor_limits and clip_motor_torques(tau, self._motor_max, self._kappa):
                self.motor_clipped += 1
            ctrl[:] = tau
            if self._seesaw:
                d.ctrl[10] = self.seesaw_target
            self._apply_pushes(t_before)
            if self.arms is not None:
                self.arms.apply(d)
            mujoco.mj_step(m, d)
            self.check_divergence(t_before)

    def check_divergence(self, t_before: float) -> None:
        """After a physics step that began at ``t_before`` [s]: record MuJoCo's divergence (its warnings, or a
        rewound clock) in :attr:`diverged` and keep the clock from running backwards. Also used by the HIL physics."""
        d = self.data
        self._contacts = None          # the physics state changed
        wn = self._warnings
        for w, what in _DIVERGED.items():
            if wn[w]:
                self.diverged = (float(t_before), f"MuJoCo diverged at t = {t_before:.4f} s: Nan, Inf or huge value "
                                 f"in {what} at DOF {int(d.warning[w].lastinfo)} (MuJoCo reset the state)")
                break
        else:
            if d.time >= t_before:
                return
            self.diverged = (float(t_before), f"MuJoCo reset the simulation at t = {t_before:.4f} s")
        d.time = t_before          # the stack's clock never runs backwards (MuJoCo's reset rewound it)

    # ------------------------------------------------------------------ readings
    def contact_forces(self) -> np.ndarray:
        """Normal force [N] on each contact geom (toe_r, heel_r, toe_l, heel_l), read-only: computed once per
        physics state (the sensors, the metrics and the log read it each tick; every MuJoCo step clears it).

        A contact's normal force is what ``mj_contactForce`` decodes: with the pyramidal cone and condim 3 (every
        geom of the generated model) the sum of its four facet forces in ``efc_force``, added in the order of
        ``mju_decodePyramid`` (its leading ``0 +`` changes at most the sign of a zero, which ``abs`` removes), so the
        values are bit for bit those of the call (``tests/sim/test_driver.py`` compares them at every tick); any
        other contact goes through ``mj_contactForce`` itself. The forces are
        added per foot geom in contact order, as the former loop over ``data.contact[i]`` did (~100 us a tick)."""
        if self._contacts is None:
            out = [0.0, 0.0, 0.0, 0.0]
            if self.data.ncon:
                # Python lists and floats (the same IEEE additions): for a handful of contacts, cheaper than numpy's
                # small-array indexing and than one mj_contactForce call per contact
                m, d, foot = self.model, self.data, self._foot_index
                con = d.contact
                efc = d.efc_force.tolist()
                for i, ((g1, g2), adr, dim) in enumerate(zip(con.geom.tolist(), con.efc_address.tolist(),
                                                             con.dim.tolist())):
                    k1, k2 = foot.get(g1), foot.get(g2)
                    if k1 is None and k2 is None:
                        continue
                    if self._pyramidal and dim == 3 and adr >= 0:
                        f = abs(((efc[adr] + efc[adr + 1]) + efc[adr + 2]) + efc[adr + 3])
                    else:
                        mujoco.mj_contactForce(m, d, i, self._f6)
                        f = abs(float(self._f6[0]))
                    if k1 is not None:
                        out[k1] += f
                    if k2 is not None and k2 != k1:
                        out[k2] += f
            forces = np.array(out)
            forces.flags.writeable = False
            self._contacts = forces
        return self._contacts

    def read_sense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(accel [m/s^2], gyro [rad/s], contacts[4] bool)``: IMU specific force and rate in the IMU (= base) frame
        with configured noise and bias, and the foot switches (toe_r, heel_r, toe_l, heel_l)."""
        s = self.settings
        acc = self._acc + s.accel_bias          # new arrays: the caller owns them (no copy needed below)
        gyr = self._gyr + s.gyro_bias
        if s.accel_noise_std > 0:
            acc = acc + self._rng.normal(0.0, s.accel_noise_std, 3)
        if s.gyro_noise_std > 0:
            gyr = gyr + self._rng.normal(0.0, s.gyro_noise_std, 3)
        acc, gyr = self.realism.imu(acc, gyr, self._control_dt)
        return acc, gyr, self.contact_forces() >= self._switch_N

    def read_joints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, dq, tau)`` of the ten leg joints (DH joint space; tau is the torque applied in the last step)."""
        q, dq = self.realism.encoders(self._q.copy(), self._dq.copy())
        return q, dq, self.tau_applied.copy()

    # ------------------------------------------------------------------ ground truth (for summaries and tests)
    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p_wb, R_wb)``: true base position and orientation."""
        return self._p_wb.copy(), self._R_wb.copy()

    def base_twist(self) -> tuple[np.ndarray, np.ndarray]:
        """``(v_wb world, w_bb base)``."""
        return self._v_wb.copy(), self._w_bb.copy()

    def com(self) -> np.ndarray:
        """True whole-body CoM in world [m]."""
        return self._com.copy()
