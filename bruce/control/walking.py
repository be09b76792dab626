"""The walking state machine of the high level: balance <-> locomotion, step switching, flight phases, gait switching,
and the WBC references.

Pure component (no I/O, no clock): :meth:`WalkingController.step` takes the time, the estimated state and the
operator's command, and returns a :class:`WalkingOutput` holding the :class:`~bruce.control.wbc.WbcReferences` for the
whole-body controller and the bookkeeping published in the ``plan`` segment.

Modes
    ``DAMPING``: the operator asked for damping (or e-stop): references hold the pose, the low level damps.
    ``BALANCE``: double support, the CoM over the midpoint of the feet at ``com_height + dz`` above them.
    ``SHIFT``: the operator asked to walk; over ``shift_time`` the CoM moves ``shift_fraction`` of the way toward the
    first stance foot (as the vendor's stack does) before the first lift-off.
    ``WALK``: locomotion; the DCM footstep planner (:class:`~bruce.control.dcm.footstep_qp.FootstepPlanner`, N
    preview steps, timing optimized) re-plans every tick from the measured DCM; swing ankles follow quintics
    re-generated every tick (:class:`~bruce.control.swing.SwingTrajectory`). Touchdown = a foot switch of the landing
    foot closes (in stance: after ``T_s_min``, dissertation 4.5 / vendor rule); the swing keeps descending until it
    does. Walking stops (back to ``BALANCE``) at the first touchdown after the operator clears ``walk``.
    Within ``WALK`` the locomotion state (:mod:`bruce.control.gait_fsm`: STANCE, FLIGHT, LANDING, STOPPING, and
    DOUBLE_SUPPORT outside ``WALK``) moves only along that module's transition table; what the gait kinds do at each
    point is their strategy (:mod:`bruce.control.gait_kinds`: Biped, Hop1, Hop2).

Gaits (:mod:`bruce.control.gaits`; dissertation 4.5.1: one planner, one WBC, only the nominal gait changes)
    ``biped`` (walk, run, dance): alternating stance legs. With ``T_f_max > 0`` the stance ends at the planned
    ``T_s`` and a FLIGHT phase follows (WBC flight column of Table 4.1: torso and both ankles only); the lift-off leg
    starts its next swing at lift-off, the other one lands on the planned foothold. A swing foot that touches down
    before the planned lift-off (after ``T_s_min``) skips the flight (walking-compatible running).
    ``hop1``: single-legged hopping, the planner's stance legs are virtual (``d_y = 0``), the hop leg is always the
    physical stance leg; the other foot is held ``hold_height`` above the stance ankle beside it. Options of its
    style (:mod:`bruce.control.gaits`): the hop foot's flight path relative to the estimated CoM
    (``flight_relative``), a minimum switch-open time before a touchdown counts (``min_open_time``), the velocity
    calibration from the mean CoM velocity (``calib_from_velocity``). The WBC uses hop1's own phase tables
    (``[gait.hop1.phase.*]`` of config/wbc.toml, chosen by the plan's gait id).
    ``hop2``: double-legged hopping: stance = double support, the midpoint of the feet is the CoP / planner foothold,
    both feet land ``feet_width`` apart about it.
    The CoM height reference in stance is constant (dissertation 4.5.1: enough, thanks to the WBC's compliance).
    Gait switches (operator ``gait`` id) take effect at a touchdown between biped gaits; to or from a hopping gait
    the robot first stops (back to ``BALANCE``; hop1 puts its held foot down) and then starts the new gait.

Frames: world ``w``; the heading frame is the world rotated by the yaw reference. Legs: ``"r"``/``"l"``, indices 0/1.
The CoM reference in single stance tracks the commanded velocity; its horizontal position gain is zero in the WBC's
stance tables, so foot placement (the planner), not the CoM task, keeps the robot balanced (dissertation 4.4.2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from bruce import GRAVITY
from bruce.control.dcm.footstep_qp import FootstepPlanner, StepPlan
from bruce.control.dcm.params import GaitParams, gait_set_names, load_gait, load_gait_table
from bruce.control.gait_fsm import FLIGHT_STATES, Event, WalkState, next_state
from bruce.control.gait_kinds import GAIT_KINDS, LEG_INDEX, OTHER, GaitKind, _smooth
from bruce.control.gaits import GAIT_NAMES, GaitStyle, gait_id, gait_name, load_style
from bruce.control.rotations import rot_x, rot_y, rot_z, yaw_of
from bruce.control.swing import SwingTrajectory, quintic_coeffs, quintic_eval
from bruce.control.walking_params import WalkingParams
from bruce.control.wbc.references import WbcReferences
from bruce.enums import LEGS, Phase, UserMode, WalkMode


@dataclass
class OperatorCommand:
    """What the operator asks (the ``user`` segment, validated upstream). ``gait``: gait id
    (:func:`bruce.control.gaits.gait_id`, 0 = the gait the controller was built with)."""

    mode: int = int(UserMode.STAND)
    walk: bool = False
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    dz_com: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    estop: bool = False
    gait: int = 0


@dataclass
class WalkingOutput:
    """One tick of the high level. ``refs`` is owned by the controller and overwritten next tick."""

    mode: int = int(WalkMode.BALANCE)
    refs: WbcReferences = field(default_factory=WbcReferences)
    stance_leg: int = -1              # 0 right, 1 left, -1 double support (or hop2 flight)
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
    gait: int = 0                     # active gait id (bruce.control.gaits)
    flight: bool = False              # in a flight phase


@dataclass
class _Gait:
    name: str
    params: GaitParams
    style: GaitStyle
    planner: FootstepPlanner
    kind: GaitKind


def _gait_entry(name: str, params: GaitParams, style: GaitStyle) -> _Gait:
    return _Gait(name, params, style, FootstepPlanner(params), GAIT_KINDS[style.kind])


class WalkingController:
    """Balance/locomotion state machine driving the footstep planner and the swing trajectories.

    ``gait`` (with ``style``, default biped) is the launch gait named ``name``; ``gaits`` optionally maps further gait
    names to ``(GaitParams, GaitStyle)`` the operator may switch to (:meth:`from_config` loads every known set)."""

    def __init__(self, gait: GaitParams, params: WalkingParams, *, a5: float,
                 style: GaitStyle, name: str = "walk",
                 gaits: Mapping[str, tuple[GaitParams, GaitStyle]] | None = None) -> None:
        self.params = params
        self.a5 = float(a5)           # ankle axis above the sole [m] (config/robot.toml kinematics.a5)
        self._gaits: dict[str, _Gait] = {name: _gait_entry(name, gait, style)}
        for n, (gp, gs) in (gaits or {}).items():
            if n not in self._gaits:
                self._gaits[n] = _gait_entry(n, gp, gs)
        self.default_gait = name
        self._use(name)
        self.out = WalkingOutput()
        self.mode = WalkMode.BALANCE
        self._t_prev: float | None = None
        self._t_mode = 0.0            # time the current mode started
        self._leg = "l"               # physical stance leg (biped, hop1)
        self._vleg = "l"              # the planner's stance leg (virtual for hopping)
        self._t_step0 = 0.0
        self._yaw_ref: float | None = None
        self._com_from = np.zeros(3)
        self._stop_requested = False
        self.touchdowns = 0
        self._v_corr = np.zeros(2)    # velocity calibration (heading frame) added to the planner's command
        self._com_td: np.ndarray | None = None
        self._t_td = 0.0
        self._t_calib_hold = -np.inf  # no step ending before this time is integrated (after a disturbed step)
        self.swings = [SwingTrajectory(self.gait.swing_t_apex, self.gait.swing_descent_speed) for _ in LEGS]
        self._t_sw0 = np.zeros(2)     # lift-off time of each leg's current swing
        self.state = WalkState.DOUBLE_SUPPORT  # locomotion state (bruce.control.gait_fsm)
        self._t_lift = 0.0
        self._seen_open = np.zeros(2, bool)
        self._open_t = np.zeros(2)    # how long each foot switch has been open in this flight [s]
        self._p_st = np.zeros(3)      # stance foot (CoP) at the start of the cycle, world
        self._stance_z = 0.0
        self._hold_from = np.zeros(3)
        self._t_hold0 = 0.0
        self._want = name
        self.flight_ticks = 0
        self._zc: np.ndarray | None = None  # stance CoM height quintic (gaits with flight)
        self._zc_t0 = 0.0
        self._z_td = (0.0, 0.0)              # CoM height and vertical velocity at the last touchdown
        self._vf: np.ndarray | None = None   # filtered CoM velocity (gaits with flight)
        self._zv_lo = 0.0                    # planned lift-off vertical CoM velocity of the current stance
        self._t_vf = 0.0
        self._v_int = np.zeros(2)            # integral of the estimated CoM velocity since the last touchdown
        self._t_int = 0.0
        self._dt = 0.0                       # duration of the current tick
        self._landing = False                # a touchdown started the current stance (gaits without flight)
        self._xi_land = np.zeros(2)          # DCM minus stance foot (world xy) at the touchdown's first re-plan
        self._hop_rel = SwingTrajectory(self.gait.swing_t_apex)  # hop1: hop ankle relative to the CoM in flight

    @classmethod
    def from_config(cls, gait: str, params: WalkingParams, *, a5: float) -> "WalkingController":
        """The controller with launch gait ``gait`` and every gait of :data:`GAIT_NAMES` found in config/gait.toml
        (``a5`` [m]: ankle axis above the sole, ``RobotConfig.kin.a5``)."""
        name = gait.removeprefix("bruce.")
        have = set(gait_set_names(load_gait_table()))
        # a set missing from a custom gait file is not switchable; a set that is there but wrong is an error
        others = {n: (load_gait(f"bruce.{n}"), load_style(f"bruce.{n}")) for n in GAIT_NAMES
                  if n != name and f"bruce.{n}" in have}
        return cls(load_gait(f"bruce.{name}"), params, a5=a5, style=load_style(f"bruce.{name}"), name=name,
                   gaits=others)

    def set_preview(self, n: int) -> None:
        """Plan ``n`` preview steps in every gait (``bruce sim --preview``, fig. 4.5): fresh planners, so call it
        before the first tick."""
        for g in self._gaits.values():
            g.params = g.params.with_overrides(preview=int(n))
            g.planner = FootstepPlanner(g.params)
        self._use(self.gait_name)

    # ------------------------------------------------------------------ helpers
    def _use(self, name: str) -> None:
        g = self._gaits[name]
        self.gait, self.style, self.planner, self.gait_name = g.params, g.style, g.planner, name
        self.kind = g.kind
        for sw in getattr(self, "swings", ()):
            sw.t_apex = float(g.params.swing_t_apex)
            sw.descent_speed = float(g.params.swing_descent_speed)

    @property
    def swing(self) -> SwingTrajectory:
        """The swing trajectory of the current swing leg (biped gaits)."""
        return self.swings[1 - LEG_INDEX[self._leg]]

    @property
    def _yaw(self) -> float:
        """The heading reference [rad, world z]: ``_yaw_ref``, set by the first :meth:`update` (None before), which
        every reader follows."""
        assert self._yaw_ref is not None, "heading reference read before the first update()"
        return self._yaw_ref

    def _set_mode(self, mode: WalkMode, t: float, est) -> None:
        if mode != WalkMode.WALK:                # leaving locomotion (a stop, or damping) ends in double support
            self.state = next_state(self.state, Event.HALT)
        self.mode = mode
        self._t_mode = t
        self._com_from = np.asarray(est.p_com, float).copy()

    def _feet_mid(self, est) -> np.ndarray:
        return np.asarray(est.p_wm, float).mean(axis=0)

    def _torso(self, cmd: OperatorCommand) -> None:
        r = self.out.refs
        yaw = float(self._yaw) + cmd.yaw
        r.R_torso[:] = rot_z(yaw) @ rot_y(cmd.pitch) @ rot_x(cmd.roll)
        r.w_torso[:] = 0.0
        r.w_torso[2] = cmd.yaw_rate if self.mode == WalkMode.WALK else 0.0
        r.dw_torso[:] = 0.0
        self.out.torso_rpy[:] = (cmd.roll, cmd.pitch, yaw)

    def _clamped(self, cmd: OperatorCommand) -> tuple[float, float, float]:
        p = self.params
        return (float(np.clip(cmd.vx, -p.vx_max, p.vx_max)), float(np.clip(cmd.vy, -p.vy_max, p.vy_max)),
                float(np.clip(cmd.yaw_rate, -p.yaw_rate_max, p.yaw_rate_max)))

    def _requested(self, cmd: OperatorCommand) -> str:
        n = gait_name(int(cmd.gait)) or self.default_gait
        return n if n in self._gaits else self.gait_name

    def _shift_params(self) -> tuple[float, float]:
        s = self.style
        return (self.params.shift_fraction if s.shift_fraction is None else s.shift_fraction,
                self.params.shift_time if s.shift_time is None else s.shift_time)

    def _first_leg(self, vy: float) -> str:
        return self.kind.first_leg(self, vy)

    # ------------------------------------------------------------------ the tick
    def step(self, t: float, est, cmd: OperatorCommand) -> WalkingOutput:
        """One tick. ``est`` provides (world frame) ``p_wm`` (2, 3) mid-feet and ``v_wm`` their velocities,
        ``p_wa`` (2, 3) ankles, ``R_wf`` (2, 3, 3), ``p_com``, ``v_com``, ``dcm``, ``R_wb`` and ``contacts`` (4 bools
        toe_r, heel_r, toe_l, heel_l)."""
        o = self.out
        dt = 0.0 if self._t_prev is None else max(float(t) - self._t_prev, 0.0)
        self._t_prev = float(t)
        self._dt = dt
        if self._yaw_ref is None:
            self._yaw_ref = yaw_of(np.asarray(est.R_wb))
            self._set_mode(self.mode, t, est)
        vx, vy, wz = self._clamped(cmd)
        self._want = self._requested(cmd)
        if self.mode in (WalkMode.BALANCE, WalkMode.DAMPING) and self._want != self.gait_name:
            self._use(self._want)
        damp = cmd.estop or cmd.mode == UserMode.DAMPING
        if damp and self.mode != WalkMode.DAMPING:
            self._set_mode(WalkMode.DAMPING, t, est)
        elif not damp and self.mode == WalkMode.DAMPING:
            self._set_mode(WalkMode.BALANCE, t, est)
        if self.mode == WalkMode.BALANCE and cmd.walk and t - self._t_mode >= self._min_balance():
            self._leg = self._first_leg(vy)
            self._set_mode(WalkMode.SHIFT, t, est)
        if self.mode == WalkMode.SHIFT and not cmd.walk:
            self._set_mode(WalkMode.BALANCE, t, est)
        if self.mode == WalkMode.SHIFT and t - self._t_mode >= self._shift_params()[1]:
            self._begin_walk(t, est)
        if self.mode == WalkMode.WALK:
            switch_kind = (self._want != self.gait_name and
                           (self.style.kind != "biped" or self._gaits[self._want].style.kind != "biped"))
            self._stop_requested = (not cmd.walk) or switch_kind
            self._yaw_ref += wz * dt
            self._walk_tick(t, est, (vx, vy, wz))
        else:
            self._double_support(t, est, cmd)
        self._torso(cmd)
        o.mode = int(self.mode)
        o.yaw_ref = float(self._yaw)
        o.qp_failures = sum(g.planner.fail_count for g in self._gaits.values())
        o.gait = gait_id(self.gait_name)
        o.refs.gait = o.gait
        o.flight = self.state in FLIGHT_STATES and self.mode == WalkMode.WALK
        if o.flight:
            self.flight_ticks += 1
        return o

    def _min_balance(self) -> float:
        """After a stop, settle in double support this long before starting again (only matters for restarts)."""
        return self.params.settle_time if self.touchdowns else 0.0

    # ------------------------------------------------------------------ double support (balance / shift / damping)
    def _double_support(self, t: float, est, cmd: OperatorCommand) -> None:
        o, r, g = self.out, self.out.refs, self.gait
        mid = self._feet_mid(est)
        target = mid.copy()
        if self.mode == WalkMode.SHIFT:
            frac, T = self._shift_params()
            stance = np.asarray(est.p_wm, float)[LEG_INDEX[self._leg]]
            target[:2] = mid[:2] + frac * (stance[:2] - mid[:2])
            s = _smooth((t - self._t_mode) / T)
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

    # ------------------------------------------------------------------ locomotion
    def _stance_point(self, est) -> np.ndarray:
        """The CoP of the current stance (world): the stance mid-foot, or the feet midpoint for hop2."""
        return self.kind.stance_point(self, est)

    def _begin_walk(self, t: float, est) -> None:
        self._vleg = self._leg
        p_st = self._stance_point(est)
        self.planner.start_step(self._vleg, p_st[:2])
        self.kind.begin(self, t, est)
        self._t_step0 = t
        self._p_st = p_st
        self._stance_z = float(p_st[2])
        self._com_td = None
        self._landing = False                # the first stance starts from double support, not a touchdown
        self.state = next_state(self.state, Event.START)
        self._start_vertical(est)
        self._set_mode(WalkMode.WALK, t, est)
        self.out.step_count = 0

    def _walk_tick(self, t: float, est, vel: tuple[float, float, float]) -> None:
        if self.style.calib_from_velocity:
            self._v_int += self._dt * np.asarray(est.v_com, float)[:2]
            self._t_int += self._dt
        contacts = np.asarray(est.contacts, bool)
        foot_c = np.array([contacts[0] or contacts[1], contacts[2] or contacts[3]])
        if self.state in FLIGHT_STATES:
            tf = t - self._t_lift
            legs = self.kind.landing_legs(self)
            for j in legs:
                self._open_t[j] = 0.0 if foot_c[j] else self._open_t[j] + self._dt
                if not foot_c[j] and self._open_t[j] >= self.style.min_open_time:
                    self._seen_open[j] = True
            plan_prev = self.planner.plan
            T_f = plan_prev.T_f if plan_prev is not None else self.gait.T_f
            # biped: the landing foot is not the lift-off foot, any contact is a touchdown; hopping: the lift-off
            # foot lands again, its switch must have opened first (or the flight is overdue)
            late = self.kind.alternates or tf >= T_f + self.params.flight_timeout
            if any(foot_c[j] and (self._seen_open[j] or late) for j in legs):
                self._calibrate(t, est, vel)
                self._touchdown(t, est)
                if self.mode != WalkMode.WALK:
                    self._double_support(t, est, OperatorCommand())
                    return
            else:
                self._flight_tick(t, est, vel, tf)
                return
        tau = t - self._t_step0
        stopping = self.state == WalkState.STOPPING
        plan_prev = self.planner.plan
        if stopping or self.kind.alternates:     # the free foot may land during this stance
            sw = 1 - LEG_INDEX[self._leg]
            t_min = (self.gait.T_s_min if plan_prev is None or stopping
                     else max(self.gait.T_s_min, plan_prev.T_s - self.params.early_touchdown))
            if stopping:
                t_min = self.style.min_open_time  # hop1 stop: the held foot was up, any contact is its landing
            if tau >= t_min and foot_c[sw]:
                self._calibrate(t, est, vel)
                self._touchdown(t, est)
                if self.mode != WalkMode.WALK:
                    self._double_support(t, est, OperatorCommand())
                    return
                tau = 0.0
        has_flight = self.gait.T_f_max > 0.0 and self.state != WalkState.STOPPING
        plan_prev = self.planner.plan
        if has_flight and plan_prev is not None and plan_prev.stance_leg == self._vleg and tau > 0.0 \
                and tau >= plan_prev.T_s:
            self._lift_off(t, est)
            self._flight_tick(t, est, vel, 0.0)
            return
        self._stance_tick(t, est, vel, tau)

    def _vel_plan(self, vel: tuple[float, float, float]) -> tuple[float, float, float]:
        return (vel[0] + self._v_corr[0], vel[1] + self._v_corr[1], vel[2])

    def _replan(self, tau: float, est, vel, flight: bool) -> StepPlan:
        xi, cd = np.asarray(est.dcm, float)[:2], np.asarray(est.v_com, float)[:2]
        if self.gait.T_f_max > 0.0 and self.params.dcm_filter_tc > 0.0:
            xi, cd = self._filtered_dcm(est)
        elif self._landing and not flight:
            xi = self._landing_dcm(tau, xi)
        return self.planner.update(tau, self._vleg, self._p_st[:2], xi, float(self._yaw), self._vel_plan(vel),
                                   np.asarray(est.p_com, float)[:2], cd, flight=flight)

    def _landing_dcm(self, tau: float, xi: np.ndarray) -> np.ndarray:
        """Gaits without flight, the first ``landing_predict`` seconds of a stance that began with a touchdown of a
        foot whose estimated speed was ``landing_predict_speed`` or more: the DCM the planner sees is the LIP
        prediction ``p + (xi_0 - p) exp(omega tau)`` from the DCM estimated at the touchdown (``xi_0 - p`` kept
        relative to the measured stance foot ``p``), not the estimate.

        Why: right after a touchdown the estimated CoM velocity is wrong by 0.1-0.3 m/s for ~60 ms when the landing
        foot still moves relative to the base (backward walking: the leg odometry of the new stance leg uses joint
        velocities low-passed over ~20 ms, eq. 4.5, which still hold the swing). The planner turned that error into a
        10-20 cm forward jump of the next foothold at every step, the swing foot went forward and came back, landed
        moving, and backward walking reached -0.08 of a -0.2 m/s command (docs/dev/issue-23-backward.md). The
        landing foot's estimated speed at touchdown (the filtered swing rates the odometry still holds) tells when:
        0.8-1.1 m/s walking backward, at most 0.28 forward (0.3 m/s) and 0.41 in place. The window is short enough
        that a push during it is seen at its end (0.06 s lost the 12 N forward push of the push scenario)."""
        p = self._p_st[:2]
        if tau <= 0.0:
            self._xi_land = xi - p
            return xi
        if tau >= self.params.landing_predict:
            self._landing = False
            return xi
        return p + self._xi_land * np.exp(self.gait.omega * tau)

    def _filtered_dcm(self, est) -> tuple[np.ndarray, np.ndarray]:
        """Gaits with flight: DCM from a first-order low-pass (``dcm_filter_tc``) of the estimated CoM velocity; the
        landing impacts put ~0.1 m/s spikes into the estimate, which the planner would turn into misplaced steps."""
        v = np.asarray(est.v_com, float)[:2]
        t = float(self._t_prev or 0.0)
        if self._vf is None:
            self._vf = v.copy()
        else:
            dt = max(t - self._t_vf, 0.0)
            a = dt / (self.params.dcm_filter_tc + dt)
            self._vf += a * (v - self._vf)
        self._t_vf = t
        return np.asarray(est.p_com, float)[:2] + self._vf / self.gait.omega, self._vf.copy()

    def _hold_offset(self, i_st: int) -> np.ndarray:
        """hop1: the held ankle relative to the stance ankle (world): beside it at the nominal width, raised."""
        side = 1.0 if i_st == 0 else -1.0            # right stance: held (left) foot to the left
        off = rot_z(float(self._yaw)) @ np.array([0.0, side * self.style.feet_width, 0.0])
        off[2] = self.style.hold_height
        return off

    def _foot_offset(self, i: int) -> np.ndarray:
        """hop2: mid-foot of leg ``i`` relative to the feet midpoint (world xy)."""
        side = -0.5 if i == 0 else 0.5
        return (rot_z(float(self._yaw)) @ np.array([0.0, side * self.style.feet_width, 0.0]))[:2]

    def _z_ankle(self) -> float:
        return self._stance_z + self.a5

    def _stance_tick(self, t: float, est, vel: tuple[float, float, float], tau: float) -> None:
        o, r, g = self.out, self.out.refs, self.gait
        stopping = self.state == WalkState.STOPPING
        if stopping:
            plan = self.planner.plan
            assert plan is not None
        else:
            self._p_st = self._stance_point(est)     # the measured stance foot (CoP) every stance tick
            if self.gait.T_f_max > 0.0 and tau < self.params.landing_blank and self.planner.plan is not None:
                plan = self.planner.plan             # landing transient: the estimated DCM is not trusted yet
            else:
                plan = self._replan(tau, est, vel, False)
        o.plan = plan
        z_ankle = self._z_ankle()
        p_wa = np.asarray(est.p_wa, float)
        r.p_ankle[:] = p_wa
        r.v_ankle[:] = 0.0
        r.a_ankle[:] = 0.0
        r.foot_yaw_rate[:] = 0.0
        r.foot_pitch[:] = 0.0
        for k in range(2):
            r.foot_yaw[k] = yaw_of(np.asarray(est.R_wf[k]))
        yaw_next = float(plan.yaw[0]) if len(plan.yaw) else float(self._yaw)
        self.kind.stance_feet(self, t, est, plan, tau, z_ankle, p_wa, yaw_next)
        c = rot_z(float(self._yaw))
        r.p_com[:2] = np.asarray(est.p_com, float)[:2]
        r.p_com[2] = self._stance_z + g.com_height
        r.v_com[:2] = (c @ np.array([vel[0], vel[1], 0.0]))[:2]
        r.v_com[2] = 0.0
        r.a_com[:] = 0.0
        if g.T_f_max > 0.0 and self.style.liftoff_speed > 0.0 and not stopping:
            self._vertical(tau, plan, r)
        self._outputs(plan, tau, yaw_next)

    def _vertical(self, tau: float, plan: StepPlan, r: WbcReferences) -> None:
        """Stance CoM height of the gaits with flight: a quintic re-generated every tick from the current reference
        (starting at the touchdown height and velocity) to the nominal height with the lift-off velocity
        ``min(liftoff_speed, g T_f / 2)`` at the planned end of stance (a ballistic flight of the planned ``T_f``)."""
        z_nom = self._stance_z + self.gait.com_height
        v_lo = min(self.style.liftoff_speed, 0.5 * GRAVITY * plan.T_f)
        c = self._zc
        if c is None:                                # first stance tick of the cycle
            c = self._zc = quintic_coeffs(self._z_td[0], self._z_td[1], 0.0, z_nom, v_lo, 0.0,
                                          max(plan.T_s, 0.05))
            self._zc_t0 = 0.0
        p, v, a = quintic_eval(c, tau - self._zc_t0)
        h = plan.T_s - tau
        if h > 0.01:
            self._zc = quintic_coeffs(p, v, a, z_nom, v_lo, 0.0, h)
            self._zc_t0 = tau
        elif h <= 0.0:
            p, v, a = z_nom + v_lo * (-h), v_lo, 0.0
        r.p_com[2], r.v_com[2], r.a_com[2] = p, v, a
        self._zv_lo = v_lo

    def _outputs(self, plan: StepPlan, tau: float, yaw_next: float) -> None:
        o, r = self.out, self.out.refs
        o.t_in_step = tau
        o.T_step = plan.T_s
        o.T_flight = plan.T_f
        o.p_w_stance[:] = self._p_st
        o.p_w_target[:2] = plan.p_next
        o.p_w_target[2] = self._stance_z
        o.yaw_target = yaw_next
        o.dcm_ref[:2] = plan.xi_touchdown
        o.dcm_ref[2] = r.p_com[2]

    def _lift_off(self, t: float, est) -> None:
        """End of the planned stance: flight begins; the lift-off leg(s) start their swing."""
        self.state = next_state(self.state, Event.LIFT_OFF_LAST if self.kind.last_flight(self) else Event.LIFT_OFF)
        self._t_lift = t
        self._seen_open[:] = False
        self._open_t[:] = 0.0
        p_wa = np.asarray(est.p_wa, float)
        # the lifting foot starts with the CoM's upward velocity (else it trails and stays on the ground)
        v0 = np.array([0.0, 0.0, self.style.liftoff_vfoot * self._zv_lo])
        for i in self.kind.lift_off_legs(self):
            self.swings[i].start(p_wa[i], v0)
            self._t_sw0[i] = t
        self.kind.lift_off(self, est)

    def _flight_tick(self, t: float, est, vel: tuple[float, float, float], tf: float) -> None:
        o, r, g = self.out, self.out.refs, self.gait
        plan = self._replan(tf, est, vel, True)
        o.plan = plan
        z_ankle = self._z_ankle()
        z_apex, z_land = z_ankle + g.swing_apex, z_ankle + g.swing_z_land
        r.phase = int(Phase.FLIGHT)
        r.foot_yaw_rate[:] = 0.0
        r.foot_pitch[:] = 0.0
        yaw_next = float(plan.yaw[0]) if len(plan.yaw) else float(self._yaw)
        self.kind.flight_feet(self, t, est, plan, tf, z_apex, z_land, yaw_next)
        r.p_com[:] = np.asarray(est.p_com, float)
        r.v_com[:] = np.asarray(est.v_com, float)
        r.a_com[:] = 0.0
        r.a_com[2] = -GRAVITY
        self._outputs(plan, tf, yaw_next)

    def _hop_flight_relative(self, tf: float, est, foothold: np.ndarray, T_land: float
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """hop1 with ``style.flight_relative``: the hop ankle's flight path relative to the estimated CoM (world axes),
        returned as the world reference ``c + d`` (velocity ``v_c + d'``, acceleration ``-g e_z + d''``).

        The estimated base position drifts in flight (IMU integration) by centimetres, so a world-frame path lands the
        foot too early or too late and moving; relative to the CoM it is pure kinematics. The relative target at
        landing: horizontally the foothold minus the CoM predicted ballistically at the landing time, vertically the
        nominal stance leg (``swing_z_land + a5 - com_height``), retracted by ``swing_apex`` at ``swing_t_apex``."""
        g = self.gait
        c = np.asarray(est.p_com, float)
        vc = np.asarray(est.v_com, float)
        rem = max(T_land - tf, 0.0)
        d_xy = foothold - (c[:2] + vc[:2] * rem)
        z_land = g.swing_z_land + self.a5 - g.com_height
        d, dv, da = self._hop_rel.update(tf, d_xy, T_land, z_land + g.swing_apex, z_land)
        return c + d, vc + dv, da + np.array([0.0, 0.0, -GRAVITY])

    def _calibrate(self, t: float, est, vel: tuple[float, float, float]) -> None:
        """Velocity calibration (dissertation 4.5.1 notes one is needed): integrate, per step, the difference between
        the commanded and the achieved mean CoM velocity (heading frame) into the planner's command."""
        com = np.asarray(est.p_com, float)[:2].copy()
        v_mean = self._v_int / self._t_int if self._t_int > 0.0 else None
        self._v_int[:] = 0.0
        self._t_int = 0.0
        if self._com_td is not None and t > self._t_td and self.state != WalkState.STOPPING:
            v_w = (com - self._com_td) / (t - self._t_td)
            if self.style.calib_from_velocity and v_mean is not None:
                v_w = v_mean
            c, s = np.cos(self._yaw), np.sin(self._yaw)
            v_h = np.array([c * v_w[0] + s * v_w[1], -s * v_w[0] + c * v_w[1]])
            err = np.array(vel[:2]) - v_h
            # a disturbed step (error above velocity_err_reject: a push; the start of a walk stays below it, see
            # config/walking.toml) and the recovery steps after it measure the push, not a model error: they are
            # not integrated, and neither is
            # any step ending within velocity_hold of it. Integrating them moved the command by up to 0.09 m/s
            # while the robot was still recovering, and the planner moved its footholds for it (issue 23,
            # docs/dev/issue-23-push-gap.md)
            if float(np.max(np.abs(err))) > self.params.velocity_err_reject:
                self._t_calib_hold = t + self.params.velocity_hold
            if t >= self._t_calib_hold:
                # bounded per-step error: a start or a turn moves the calibration only a little per step
                gate = self.params.velocity_err_gate
                self._v_corr += self.params.velocity_ki * np.clip(err, -gate, gate)
                np.clip(self._v_corr, -self.params.velocity_corr_max, self.params.velocity_corr_max,
                        out=self._v_corr)
        self._com_td, self._t_td = com, t

    def _touchdown(self, t: float, est) -> None:
        """The landing foot (feet) closed its switch: the next stance, or the end of a stop."""
        self.touchdowns += 1
        self.out.step_count += 1
        kind = self.kind                          # the gait of the step that ends (a switch below is biped -> biped)
        from_flight = self.state in FLIGHT_STATES
        event = Event.TOUCHDOWN
        if self._stop_requested and self.state not in (WalkState.LANDING, WalkState.STOPPING):
            event = kind.stop_event(self) or Event.TOUCHDOWN
        self.state = next_state(self.state, event)
        if self.state == WalkState.DOUBLE_SUPPORT:
            self._set_mode(WalkMode.BALANCE, t, est)
            return
        if self.state == WalkState.STOPPING:      # hop1: put the held foot down first
            kind.begin_stopping(self, t, est)
            return
        new_leg = kind.next_leg(self)
        if self._want != self.gait_name and not self._stop_requested:   # biped -> biped gait switch at a touchdown
            self._use(self._want)
        self._leg = new_leg
        self._vleg = OTHER[self._vleg]
        p_new = self._stance_point(est)
        self.planner.start_step(self._vleg, p_new[:2])
        kind.after_step(self, t, est, new_leg, from_flight)
        self._t_step0 = t
        self._p_st = p_new
        self._stance_z = float(p_new[2])
        self._start_vertical(est)
        v_land = np.asarray(est.v_wm, float)[LEG_INDEX[new_leg], :2]
        self._landing = (self.params.landing_predict > 0.0
                         and float(np.hypot(v_land[0], v_land[1])) >= self.params.landing_predict_speed)

    def _start_vertical(self, est) -> None:
        vz = float(np.clip(np.asarray(est.v_com, float)[2], -1.5, 1.0))
        self._z_td = (float(np.asarray(est.p_com, float)[2]), vz)
        self._zc = None
