"""The walking state machine of the high level: balance <-> walking, step switching, and the WBC references.

Pure component (no I/O, no clock): :meth:`WalkingController.step` takes the time, the estimated state and the
operator's command, and returns a :class:`WalkingOutput` holding the :class:`~bruce.control.wbc.WbcReferences` for the
whole-body controller and the bookkeeping published in the ``plan`` segment.

Modes
    ``DAMPING``: the operator asked for damping (or e-stop): references hold the pose, the low level damps.
    ``BALANCE``: double support, the CoM over the midpoint of the feet at ``com_height + dz`` above them.
    ``SHIFT``: the operator asked to walk; over ``shift_time`` the CoM moves ``shift_fraction`` of the way toward the
    first stance foot (as the vendor's stack does) before the first lift-off.
    ``WALK``: single stance; the DCM footstep planner (:class:`~bruce.control.dcm.footstep_qp.FootstepPlanner`, N
    preview steps, timing optimized) re-plans every tick from the measured DCM; the swing ankle follows a quintic
    re-generated every tick (:class:`~bruce.control.swing.SwingTrajectory`). Touchdown = a foot switch of the swing
    foot closes after ``T_s_min`` (dissertation 4.5 / vendor rule); the swing keeps descending until it does.
    Walking stops (back to ``BALANCE``) at the first touchdown after the operator clears ``walk``.

Frames: world ``w``; the heading frame is the world rotated by the yaw reference. Legs: ``"r"``/``"l"``, indices 0/1.
The CoM reference in single stance tracks the commanded velocity; its horizontal position gain is zero in the WBC's
stance tables, so foot placement (the planner), not the CoM task, keeps the robot balanced (dissertation 4.4.2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from bruce.control.contact import Phase
from bruce.control.dcm.footstep_qp import FootstepPlanner, StepPlan
from bruce.control.dcm.params import GaitParams
from bruce.control.rotations import rot_x, rot_y, rot_z, yaw_of
from bruce.control.swing import SwingTrajectory
from bruce.control.wbc.references import WbcReferences

LEG_INDEX = {"r": 0, "l": 1}
OTHER = {"r": "l", "l": "r"}


class WalkMode(IntEnum):
    DAMPING = 0
    BALANCE = 1
    SHIFT = 2
    WALK = 3


@dataclass(frozen=True)
class WalkingParams:
    """Parameters of the state machine that are not gait parameters (``[walking]`` of config/gait.toml)."""

    shift_time: float = 0.4          # s, CoM shift toward the first stance foot before walking
    shift_fraction: float = 0.6      # of the way from the feet midpoint to the stance foot
    first_stance: str = "l"          # first stance leg when walking straight or turning (lateral command decides)
    settle_time: float = 0.3         # s, after stopping, the CoM moves back over the feet midpoint in this time
    vx_max: float = 0.4              # m/s, clamp of the operator's command (the gait's step limits bound it further)
    vy_max: float = 0.2
    yaw_rate_max: float = 1.0        # rad/s
    early_touchdown: float = 0.02    # s, a swing-foot contact counts as touchdown from T_s* - this (and >= T_s_min)
    velocity_ki: float = 0.3         # per step: integral gain of the velocity calibration (0 disables it)
    velocity_corr_max: float = 0.3   # m/s, bound of the calibration term
    velocity_err_gate: float = 0.1   # m/s, per-step velocity error is clipped to this before integration


@dataclass
class OperatorCommand:
    """What the operator asks (the ``user`` segment, validated upstream)."""

    mode: int = 1          # 0 damping, 1 stand/walk
    walk: bool = False
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    dz_com: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    estop: bool = False


@dataclass
class WalkingOutput:
    """One tick of the high level. ``refs`` is owned by the controller and overwritten next tick."""

    mode: int = int(WalkMode.BALANCE)
    refs: WbcReferences = field(default_factory=WbcReferences)
    stance_leg: int = -1              # 0 right, 1 left, -1 double support
    step_count: int = 0
    t_in_step: float = 0.0
    T_step: float = 0.0
    p_w_stance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p_w_target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_target: float = 0.0
    dcm_ref: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_ref: float = 0.0
    torso_rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    qp_failures: int = 0
    T_flight: float = 0.0
    plan: StepPlan | None = None


def _smooth(s: float) -> float:
    """Cubic ease 0 -> 1 on s in [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class WalkingController:
    """Balance/walking state machine driving the footstep planner and the swing trajectories."""

    def __init__(self, gait: GaitParams, params: WalkingParams | None = None, a5: float = 0.024) -> None:
        self.gait = gait
        self.params = params or WalkingParams()
        self.a5 = float(a5)           # ankle axis above the sole [m] (config/robot.toml kinematics.a5)
        self.planner = FootstepPlanner(gait)
        self.swing = SwingTrajectory(gait.swing_t_apex, gait.swing_descent_speed)
        self.out = WalkingOutput()
        self.mode = WalkMode.BALANCE
        self._t_prev: float | None = None
        self._t_mode = 0.0            # time the current mode started
        self._leg = "l"
        self._t_step0 = 0.0
        self._yaw_ref: float | None = None
        self._com_from = np.zeros(3)
        self._stop_requested = False
        self.touchdowns = 0
        self._v_corr = np.zeros(2)    # velocity calibration (heading frame) added to the planner's command
        self._com_td: np.ndarray | None = None
        self._t_td = 0.0

    # ------------------------------------------------------------------ helpers
    def _set_mode(self, mode: WalkMode, t: float, est) -> None:
        self.mode = mode
        self._t_mode = t
        self._com_from = np.asarray(est.p_com, float).copy()

    def _feet_mid(self, est) -> np.ndarray:
        return np.asarray(est.p_wm, float).mean(axis=0)

    def _torso(self, cmd: OperatorCommand) -> None:
        r = self.out.refs
        yaw = float(self._yaw_ref) + cmd.yaw
        r.R_torso[:] = rot_z(yaw) @ rot_y(cmd.pitch) @ rot_x(cmd.roll)
        r.w_torso[:] = 0.0
        r.w_torso[2] = cmd.yaw_rate if self.mode == WalkMode.WALK else 0.0
        r.dw_torso[:] = 0.0
        self.out.torso_rpy[:] = (cmd.roll, cmd.pitch, yaw)

    def _clamped(self, cmd: OperatorCommand) -> tuple[float, float, float]:
        p = self.params
        return (float(np.clip(cmd.vx, -p.vx_max, p.vx_max)), float(np.clip(cmd.vy, -p.vy_max, p.vy_max)),
                float(np.clip(cmd.yaw_rate, -p.yaw_rate_max, p.yaw_rate_max)))

    # ------------------------------------------------------------------ the tick
    def step(self, t: float, est, cmd: OperatorCommand) -> WalkingOutput:
        """One tick. ``est`` provides (world frame) ``p_wm`` (2, 3) mid-feet, ``p_wa`` (2, 3) ankles, ``R_wf``
        (2, 3, 3), ``p_com``, ``v_com``, ``dcm``, ``R_wb`` and ``contacts`` (4 bools toe_r, heel_r, toe_l, heel_l)."""
        o, g = self.out, self.gait
        dt = 0.0 if self._t_prev is None else max(float(t) - self._t_prev, 0.0)
        self._t_prev = float(t)
        if self._yaw_ref is None:
            self._yaw_ref = yaw_of(np.asarray(est.R_wb))
            self._set_mode(self.mode, t, est)
        vx, vy, wz = self._clamped(cmd)
        damp = cmd.estop or cmd.mode == 0
        if damp and self.mode != WalkMode.DAMPING:
            self._set_mode(WalkMode.DAMPING, t, est)
        elif not damp and self.mode == WalkMode.DAMPING:
            self._set_mode(WalkMode.BALANCE, t, est)
        if self.mode == WalkMode.BALANCE and cmd.walk:
            self._leg = ("r" if vy > 0 else "l") if vy != 0 else self.params.first_stance
            self._set_mode(WalkMode.SHIFT, t, est)
        if self.mode == WalkMode.SHIFT and not cmd.walk:
            self._set_mode(WalkMode.BALANCE, t, est)
        if self.mode == WalkMode.SHIFT and t - self._t_mode >= self.params.shift_time:
            self._begin_walk(t, est)
        if self.mode == WalkMode.WALK:
            self._stop_requested = not cmd.walk
            self._yaw_ref += wz * dt
            self._walk_tick(t, est, (vx, vy, wz))
        else:
            self._double_support(t, est, cmd)
        self._torso(cmd)
        o.mode = int(self.mode)
        o.yaw_ref = float(self._yaw_ref)
        o.qp_failures = self.planner.fail_count
        return o

    # ------------------------------------------------------------------ double support (balance / shift / damping)
    def _double_support(self, t: float, est, cmd: OperatorCommand) -> None:
        o, r, g = self.out, self.out.refs, self.gait
        mid = self._feet_mid(est)
        target = mid.copy()
        if self.mode == WalkMode.SHIFT:
            stance = np.asarray(est.p_wm, float)[LEG_INDEX[self._leg]]
            target[:2] = mid[:2] + self.params.shift_fraction * (stance[:2] - mid[:2])
            s = _smooth((t - self._t_mode) / self.params.shift_time)
        else:
            s = _smooth((t - self._t_mode) / self.params.settle_time)
        r.phase = int(Phase.DOUBLE)
        r.p_com[:2] = self._com_from[:2] + s * (target[:2] - self._com_from[:2])
        r.p_com[2] = mid[2] + g.com_height + cmd.dz_com
        r.v_com[:] = 0.0
        r.a_com[:] = 0.0
        r.p_ankle[:] = est.p_wa
        r.v_ankle[:] = 0.0
        r.a_ankle[:] = 0.0
        for i in range(2):
            r.foot_yaw[i] = yaw_of(np.asarray(est.R_wf[i]))
        r.foot_yaw_rate[:] = 0.0
        r.foot_pitch[:] = 0.0
        o.stance_leg = -1
        o.t_in_step = 0.0
        o.T_step = 0.0
        o.p_w_stance[:] = mid
        o.p_w_target[:] = mid
        o.dcm_ref[:2] = r.p_com[:2]
        o.dcm_ref[2] = r.p_com[2]

    # ------------------------------------------------------------------ walking
    def _begin_walk(self, t: float, est) -> None:
        i = LEG_INDEX[self._leg]
        p_st = np.asarray(est.p_wm, float)[i]
        self.planner.start_step(self._leg, p_st[:2])
        self.swing.start(np.asarray(est.p_wa, float)[1 - i])
        self._t_step0 = t
        self._stance_z = float(p_st[2])
        self._com_td = None
        self._set_mode(WalkMode.WALK, t, est)
        self.out.step_count = 0

    def _walk_tick(self, t: float, est, vel: tuple[float, float, float]) -> None:
        o, r, g = self.out, self.out.refs, self.gait
        leg = self._leg
        i = LEG_INDEX[leg]
        sw = 1 - i
        tau = t - self._t_step0
        contacts = np.asarray(est.contacts, bool)
        swing_contact = bool(contacts[2 * sw] or contacts[2 * sw + 1])
        plan_prev = self.planner.plan
        t_min = g.T_s_min if plan_prev is None else max(g.T_s_min, plan_prev.T_s - self.params.early_touchdown)
        if tau >= t_min and swing_contact:
            self._calibrate(t, est, vel)
            self._touchdown(t, est)
            if self.mode != WalkMode.WALK:
                self._double_support(t, est, OperatorCommand())
                return
            leg, i, sw, tau = self._leg, LEG_INDEX[self._leg], 1 - LEG_INDEX[self._leg], 0.0
        p_wm = np.asarray(est.p_wm, float)
        p_st = p_wm[i]
        vel_plan = (vel[0] + self._v_corr[0], vel[1] + self._v_corr[1], vel[2])
        plan = self.planner.update(tau, leg, p_st[:2], np.asarray(est.dcm, float)[:2], float(self._yaw_ref), vel_plan,
                                   np.asarray(est.p_com, float)[:2], np.asarray(est.v_com, float)[:2])
        o.plan = plan
        z_ankle = self._stance_z + self.a5
        p, v, a = self.swing.update(tau, plan.p_next, plan.T_s, z_ankle + g.swing_apex, z_ankle + g.swing_z_land)
        r.phase = int(Phase.RIGHT_STANCE if leg == "r" else Phase.LEFT_STANCE)
        r.p_ankle[sw], r.v_ankle[sw], r.a_ankle[sw] = p, v, a
        r.p_ankle[i] = est.p_wa[i]
        r.v_ankle[i] = 0.0
        r.a_ankle[i] = 0.0
        yaw_next = float(plan.yaw[0]) if len(plan.yaw) else float(self._yaw_ref)
        r.foot_yaw[sw] = yaw_next
        r.foot_yaw[i] = yaw_of(np.asarray(est.R_wf[i]))
        r.foot_yaw_rate[:] = 0.0
        r.foot_pitch[:] = 0.0
        c = rot_z(float(self._yaw_ref))
        r.p_com[:2] = np.asarray(est.p_com, float)[:2]
        r.p_com[2] = self._stance_z + g.com_height
        r.v_com[:2] = (c @ np.array([vel[0], vel[1], 0.0]))[:2]
        r.v_com[2] = 0.0
        r.a_com[:] = 0.0
        o.stance_leg = i
        o.t_in_step = tau
        o.T_step = plan.T_s
        o.T_flight = plan.T_f
        o.p_w_stance[:] = p_st
        o.p_w_target[:2] = plan.p_next
        o.p_w_target[2] = self._stance_z
        o.yaw_target = yaw_next
        o.dcm_ref[:2] = plan.xi_touchdown
        o.dcm_ref[2] = r.p_com[2]

    def _calibrate(self, t: float, est, vel: tuple[float, float, float]) -> None:
        """Velocity calibration (dissertation 4.5.1 notes one is needed): integrate, per step, the difference between
        the commanded and the achieved mean CoM velocity (heading frame) into the planner's command."""
        com = np.asarray(est.p_com, float)[:2].copy()
        if self._com_td is not None and t > self._t_td:
            v_w = (com - self._com_td) / (t - self._t_td)
            c, s = np.cos(self._yaw_ref), np.sin(self._yaw_ref)
            v_h = np.array([c * v_w[0] + s * v_w[1], -s * v_w[0] + c * v_w[1]])
            # bounded per-step error: a push or a recovery step moves the calibration only a little
            gate = self.params.velocity_err_gate
            err = np.clip(np.array(vel[:2]) - v_h, -gate, gate)
            self._v_corr += self.params.velocity_ki * err
            np.clip(self._v_corr, -self.params.velocity_corr_max, self.params.velocity_corr_max, out=self._v_corr)
        self._com_td, self._t_td = com, t

    def _touchdown(self, t: float, est) -> None:
        self.touchdowns += 1
        self.out.step_count += 1
        new_leg = OTHER[self._leg]
        j = LEG_INDEX[new_leg]
        p_new = np.asarray(est.p_wm, float)[j]
        if self._stop_requested:
            self._set_mode(WalkMode.BALANCE, t, est)
            return
        self.planner.touchdown(p_new[:2])
        self.swing.start(np.asarray(est.p_wa, float)[1 - j])
        self._leg = new_leg
        self._t_step0 = t
        self._stance_z = float(p_new[2])
