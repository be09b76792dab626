"""The arms' Dynamixel servos in MuJoCo (issue 25): position mode as the X series runs it, per physics step.

Only with ``[arms] model = "bodies"`` in ``config/robot.toml`` (the generated model then has the six arm joints and
their motors, :mod:`bruce.model.mjcf`); :meth:`ArmServos.attach` returns None for a model without them.

Servo model (per joint, right arm first: shoulder pitch, shoulder roll, elbow; angles in the arm joint convention of
:mod:`bruce.model.arms`):

- the position loop is the X series' P controller from position error to PWM, with the P gain the driver writes
  (``config/hardware.toml [dynamixel] position_p_gain``, 800 [robot data 3]; I = D = 0):
  ``pwm = clip(KPP * e_ticks, +-pwm_limit)`` with ``KPP = P / kpp_divisor`` and ``e_ticks = (goal - q) /
  rad_per_tick``; the goal is clamped into the joint limits first (as the driver clamps it);
- the DC motor turns the duty into torque: ``tau = stall_torque * pwm / pwm_limit - b * dq`` with the back-EMF
  ``b = stall_torque / no_load_speed``. So the stiffness is ``stall_torque * KPP / (pwm_limit * rad_per_tick)``
  (13.8 N m/rad at P 800 for the XM430-W210), the torque limit the stall torque (3.0 N m), the speed limit the
  no-load speed (8.06 rad/s), and the damping the back-EMF (0.37 N m s/rad). The back-EMF term is the joint's
  ``damping`` in the MJCF (implicit in MuJoCo's integrator: the light forearm, ~1e-4 kg m^2, would make an explicit
  0.37 N m s/rad unstable at 0.5 ms); this module writes the duty term into the motor's ``ctrl``;
- current [A] = total torque / (stall_torque / stall_current).

Its overdamped closed loop (pole at stiffness / b = 37 rad/s, time constant 27 ms) matches the emulator's first
order lag at P 800 (20 ms, :mod:`bruce.hw.dynamixel_emulator`). Not modelled: gear backlash and friction, the rotor's
reflected inertia (not in the robot data), the current limit, the profile velocity/acceleration (0 = off on BRUCE).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from bruce.config import RobotConfig, load_toml, number
from bruce.control.arm_swing import goals_from_command
from bruce.errors import ConfigError
from bruce.model.arms import N_ARM_JOINTS, ArmsConfig, load_arms

# goals_from_command is the one rule of bruce.control.arm_swing (the arms process uses it too), re-exported
__all__ = ["ArmServos", "goals_from_command", "load_servo_gain"]


def load_servo_gain(path: str = "hardware") -> tuple[float, float]:
    """``(position_p_gain, rad_per_tick)`` of ``config/hardware.toml [dynamixel]`` (what the driver writes)."""
    d = load_toml(path).get("dynamixel")
    if not isinstance(d, dict):
        raise ConfigError("hardware.toml: no [dynamixel] table (the arm servos' P gain)")
    return (float(number(d, "position_p_gain", "dynamixel", lo=0.0)),
            float(number(d, "rad_per_tick", "dynamixel", lo=0.0, lo_open=True)))


@njit(cache=True)
def _drive(goal, q, kpp, pwm_limit, pwm_to_tau, pwm, tau, ctrl):
    """pwm = clip(kpp (goal - q), +-pwm_limit); tau = ctrl = pwm_to_tau pwm (one call per physics step: the numpy
    version cost ~6 ufunc dispatches a step)."""
    for i in range(goal.shape[0]):
        u = (goal[i] - q[i]) * kpp
        u = min(max(u, -pwm_limit), pwm_limit)
        pwm[i] = u
        tau[i] = u * pwm_to_tau
        ctrl[i] = tau[i]


class ArmServos:
    """The six arm servos of one MuJoCo model/data pair. ``goal`` [rad] (6) is what they hold (``arms.hold`` until
    :meth:`set_goal`); :meth:`apply` before every physics step; :meth:`read` the measured state."""

    def __init__(self, model: mujoco.MjModel, arms: ArmsConfig, p_gain: float, rad_per_tick: float) -> None:
        self.arms = arms
        s = arms.servo
        names = arms.names
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        aid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names]
        if min(jid) < 0 or min(aid) < 0:
            raise ValueError("the MuJoCo model has no arm joints/motors (arms.model = 'lumped'?)")
        self.qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self.dadr = np.array([model.jnt_dofadr[j] for j in jid])
        self.aid = np.array(aid)
        self.kpp = p_gain / s.kpp_divisor / rad_per_tick          # PWM units per rad of position error
        self.stiffness = s.stall_torque * self.kpp / s.pwm_limit  # N m/rad (below the PWM limit)
        self.damping = s.back_emf_damping                          # N m s/rad
        self.lower, self.upper = arms.lower, arms.upper
        self.goal = arms.hold.copy()
        self.torque_on = True     # False: no drive (the arms' safe state, bruce.control.arm_swing.ArmSafety)
        self.pwm = np.zeros(N_ARM_JOINTS)
        self.tau_drive = np.zeros(N_ARM_JOINTS)
        self._pwm_to_tau = s.stall_torque / s.pwm_limit
        self._pwm_limit = float(s.pwm_limit)
        self._data: mujoco.MjData | None = None   # the data whose buffers the views below look into
        self._q: np.ndarray | None = None
        self._ctrl: np.ndarray | None = None

    def _bind(self, data: mujoco.MjData) -> None:
        """Views into ``data``'s buffers (stable for its life) when the arm joints and motors are consecutive, as in
        the generated model (they come last): apply() runs every physics step, and fancy indexing there cost
        ~40 us a call on the shared machine, more than the physics step. Otherwise None (indexed each step)."""
        def view(buf: np.ndarray, idx: np.ndarray) -> np.ndarray | None:
            ok = np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx)))
            return buf[int(idx[0]):int(idx[0]) + len(idx)] if ok else None

        self._data = data
        self._q, self._ctrl = view(data.qpos, self.qadr), view(data.ctrl, self.aid)

    @classmethod
    def attach(cls, model: mujoco.MjModel, robot: RobotConfig) -> ArmServos | None:
        """The servos of ``model``, or None when it has no arm joints (lumped arms)."""
        if not robot.arms or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "elbow_l") < 0:
            return None
        return cls(model, load_arms(robot), *load_servo_gain())

    def set_goal(self, q: np.ndarray) -> None:
        """New goal positions [rad] (6, right arm first), clamped into the joint limits; a non-finite entry keeps
        that joint's previous goal (the driver never sends one)."""
        q = np.asarray(q, float)
        ok = np.isfinite(q)
        self.goal[ok] = np.clip(q[ok], self.lower[ok], self.upper[ok])

    def reset(self, data: mujoco.MjData) -> None:
        """Arms at rest at the goal (call before ``mj_forward``)."""
        data.qpos[self.qadr] = self.goal
        data.qvel[self.dadr] = 0.0

    def apply(self, data: mujoco.MjData) -> None:
        """Write the motors' drive torque for the next physics step (the back-EMF is the joints' damping); zero
        with the torque off (the back-EMF damping stays: not modelled away, see the module)."""
        if not self.torque_on:
            self.pwm[:] = 0.0
            self.tau_drive[:] = 0.0
            data.ctrl[self.aid] = 0.0
            return
        if data is not self._data:
            self._bind(data)
        if self._q is None or self._ctrl is None:   # not consecutive (a hand-written model): indexed copies
            ctrl = np.zeros(N_ARM_JOINTS)
            _drive(self.goal, data.qpos[self.qadr], self.kpp, self._pwm_limit, self._pwm_to_tau, self.pwm,
                   self.tau_drive, ctrl)
            data.ctrl[self.aid] = ctrl
        else:
            _drive(self.goal, self._q, self.kpp, self._pwm_limit, self._pwm_to_tau, self.pwm, self.tau_drive,
                   self._ctrl)

    def read(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(q [rad], dq [rad/s], current [A], torque [N m])`` per joint: the torque the motor delivers (drive
        minus back-EMF) and the current that makes it."""
        q = data.qpos[self.qadr].copy()
        dq = data.qvel[self.dadr].copy()
        tau = self.tau_drive - self.damping * dq
        return q, dq, tau / self.arms.servo.torque_constant, tau
