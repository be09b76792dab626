"""The gait kinds of the walking state machine as strategies: what differs between biped, hop1 and hop2.

:class:`~bruce.control.walking.WalkingController` runs one state machine (:mod:`bruce.control.gait_fsm`) for every
gait; where the kinds differ (which leg stands, where the CoP is, which feet swing, land and lift off, what the free
foot does, what a touchdown while stopping does) it asks the active gait's :class:`GaitKind`. The kinds hold no
state: they read and write the controller's (``c``), which owns the swing trajectories and the step bookkeeping.

Frames: world ``w``; legs ``"r"``/``"l"``, indices 0/1 (:data:`LEG_INDEX`). Lengths in m, times in s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from bruce.control.dcm.footstep_qp import StepPlan
from bruce.control.gait_fsm import Event, WalkState
from bruce.enums import LEGS, Leg, Phase

if TYPE_CHECKING:
    from bruce.control.walking import WalkingController

LEG_INDEX = {name: int(Leg[name.upper()]) for name in LEGS}
OTHER = {"r": "l", "l": "r"}


def _smooth(s: float) -> float:
    """Cubic ease 0 -> 1 on s in [0, 1] (zero slope at both ends)."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _single_stance(c: "WalkingController") -> tuple[int, int]:
    """Publish single stance on the physical stance leg; ``(stance index, other index)``."""
    i = LEG_INDEX[c._leg]
    c.out.refs.phase = int(Phase.RIGHT_STANCE if i == 0 else Phase.LEFT_STANCE)
    c.out.stance_leg = i
    return i, 1 - i


class GaitKind:
    """What one gait kind does at each point of the state machine (the base class is the biped rule where the
    kinds share it)."""

    name = ""
    alternates = False
    """The stance leg alternates at each touchdown and the landing foot is not the lift-off foot (biped): a landing
    foot's contact during stance is a touchdown, and in flight any contact is (no switch-open check)."""

    def first_leg(self, c: "WalkingController", vy: float) -> str:
        """The first stance leg for the lateral command ``vy`` [m/s]."""
        return ("r" if vy > 0 else "l") if vy != 0 else c.params.first_stance

    def stance_point(self, c: "WalkingController", est) -> np.ndarray:
        """The CoP of the current stance (world): the stance mid-foot."""
        return np.asarray(est.p_wm, float)[LEG_INDEX[c._leg]].copy()

    def begin(self, c: "WalkingController", t: float, est) -> None:
        """The kind's part of the first stance (after the CoM shift)."""

    def landing_legs(self, c: "WalkingController") -> tuple[int, ...]:
        """Legs whose switch ends the current flight."""
        return (LEG_INDEX[c._leg],)

    def stance_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tau: float, z_ankle: float,
                    p_wa: np.ndarray, yaw_next: float) -> None:
        """Phase, stance leg and the free foot's references in stance (the stance feet hold their measured pose)."""
        raise NotImplementedError

    def lift_off_legs(self, c: "WalkingController") -> tuple[int, ...]:
        """Legs that start a swing at lift-off."""
        return (LEG_INDEX[c._leg],)

    def lift_off(self, c: "WalkingController", est) -> None:
        """The kind's part of a lift-off (after the swings started)."""

    def flight_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tf: float, z_apex: float,
                    z_land: float, yaw_next: float) -> None:
        """Both feet's references and the published stance leg in flight, ``tf`` [s] after lift-off."""
        raise NotImplementedError

    def last_flight(self, c: "WalkingController") -> bool:
        """The flight starting now lands the stop (event LIFT_OFF_LAST)."""
        return False

    def stop_event(self, c: "WalkingController") -> Event | None:
        """The event of a touchdown while a stop is requested (None: it is an ordinary step)."""
        return Event.TOUCHDOWN_STOP

    def next_leg(self, c: "WalkingController") -> str:
        """The physical stance leg after an ordinary touchdown."""
        return c._leg

    def after_step(self, c: "WalkingController", t: float, est, new_leg: str, from_flight: bool) -> None:
        """The kind's part of an ordinary touchdown (the new stance has started)."""

    def begin_stopping(self, c: "WalkingController", t: float, est) -> None:
        """Entering STOPPING (only kinds whose :meth:`stop_event` is TOUCHDOWN_HOLD)."""
        raise NotImplementedError


class Biped(GaitKind):
    """Alternating stance legs (walk, run, dance); the lift-off leg starts its next swing at lift-off, the other one
    lands on the planned foothold."""

    name = "biped"
    alternates = True

    def begin(self, c: "WalkingController", t: float, est) -> None:
        sw = 1 - LEG_INDEX[c._leg]
        c.swings[sw].start(np.asarray(est.p_wa, float)[sw])
        c._t_sw0[sw] = t

    def landing_legs(self, c: "WalkingController") -> tuple[int, ...]:
        return (1 - LEG_INDEX[c._leg],)

    def stance_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tau: float, z_ankle: float,
                    p_wa: np.ndarray, yaw_next: float) -> None:
        r, g = c.out.refs, c.gait
        _, sw = _single_stance(c)
        T = (c._t_step0 - c._t_sw0[sw]) + plan.T_s + plan.T_f
        p, v, a = c.swings[sw].update(t - c._t_sw0[sw], plan.p_next, T, z_ankle + g.swing_apex,
                                      z_ankle + g.swing_z_land)
        r.foot_yaw[sw] = yaw_next
        r.p_ankle[sw], r.v_ankle[sw], r.a_ankle[sw] = p, v, a

    def flight_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tf: float, z_apex: float,
                    z_land: float, yaw_next: float) -> None:
        r, g = c.out.refs, c.gait
        i = LEG_INDEX[c._leg]
        j = 1 - i
        T_j = (c._t_lift - c._t_sw0[j]) + plan.T_f
        r.p_ankle[j], r.v_ankle[j], r.a_ankle[j] = c.swings[j].update(t - c._t_sw0[j], plan.p_next, T_j, z_apex,
                                                                      z_land)
        nxt = plan.footholds[1] if len(plan.footholds) > 1 else plan.p_next
        T_i = plan.T_f + g.T_s + g.T_f
        r.p_ankle[i], r.v_ankle[i], r.a_ankle[i] = c.swings[i].update(t - c._t_sw0[i], nxt, T_i, z_apex, z_land)
        r.foot_yaw[j] = yaw_next
        r.foot_yaw[i] = float(c._yaw)
        c.out.stance_leg = i

    def next_leg(self, c: "WalkingController") -> str:
        return OTHER[c._leg]

    def after_step(self, c: "WalkingController", t: float, est, new_leg: str, from_flight: bool) -> None:
        if not from_flight:                      # walking: the old stance leg starts its swing now
            i_old = 1 - LEG_INDEX[new_leg]
            c.swings[i_old].start(np.asarray(est.p_wa, float)[i_old])
            c._t_sw0[i_old] = t


class Hop1(GaitKind):
    """Single-legged hopping on ``style.hop_leg``; the other foot is held ``hold_height`` above the stance ankle beside
    it; the planner's stance legs are virtual."""

    name = "hop1"

    def first_leg(self, c: "WalkingController", vy: float) -> str:
        return c.style.hop_leg

    def begin(self, c: "WalkingController", t: float, est) -> None:
        o = 1 - LEG_INDEX[c._leg]
        c._hold_from = np.asarray(est.p_wa, float)[o].copy()
        c._t_hold0 = t

    def landing_legs(self, c: "WalkingController") -> tuple[int, ...]:
        return (0, 1) if c.state == WalkState.LANDING else (LEG_INDEX[c._leg],)

    def stance_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tau: float, z_ankle: float,
                    p_wa: np.ndarray, yaw_next: float) -> None:
        r, g = c.out.refs, c.gait
        i, sw = _single_stance(c)
        if c.state == WalkState.STOPPING:        # put the held foot down beside the stance foot
            target = p_wa[i][:2] + c._hold_offset(i)[:2]
            T = c.style.hold_time
            p, v, a = c.swings[sw].update(tau, target, T, z_ankle + g.swing_apex, z_ankle + g.swing_z_land)
            r.p_ankle[sw], r.v_ankle[sw], r.a_ankle[sw] = p, v, a
        else:                                    # hold the other foot up beside the stance foot
            target = p_wa[i] + c._hold_offset(i)
            s = _smooth((t - c._t_hold0) / c.style.hold_time)
            r.p_ankle[sw] = c._hold_from + s * (target - c._hold_from)
            r.foot_yaw[sw] = float(c._yaw)

    def lift_off(self, c: "WalkingController", est) -> None:
        # relative to the CoM: the foot rests on the ground at lift-off
        p_wa = np.asarray(est.p_wa, float)
        i = LEG_INDEX[c._leg]
        c._hop_rel.t_apex = float(c.gait.swing_t_apex)
        c._hop_rel.descent_speed = float(c.gait.swing_descent_speed)
        c._hop_rel.start(p_wa[i] - np.asarray(est.p_com, float), -np.asarray(est.v_com, float))

    def flight_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tf: float, z_apex: float,
                    z_land: float, yaw_next: float) -> None:
        r = c.out.refs
        i = LEG_INDEX[c._leg]
        both = c.state == WalkState.LANDING
        off = c._hold_offset(i)
        if both:                                 # stopping: both feet land about the planned foothold
            off[2] = 0.0
        target = plan.p_next - 0.5 * off[:2] if both else plan.p_next
        if c.style.flight_relative:
            p, v, a = c._hop_flight_relative(tf, est, target, plan.T_f)
        else:
            p, v, a = c.swings[i].update(tf, target, plan.T_f, z_apex, z_land)
        r.p_ankle[i], r.v_ankle[i], r.a_ankle[i] = p, v, a
        r.p_ankle[1 - i] = p + off
        r.v_ankle[1 - i], r.a_ankle[1 - i] = v, a
        r.foot_yaw[:] = yaw_next
        c.out.stance_leg = i

    def last_flight(self, c: "WalkingController") -> bool:
        return c.style.stop_both_feet and c._stop_requested

    def stop_event(self, c: "WalkingController") -> Event | None:
        return None if c.style.stop_both_feet else Event.TOUCHDOWN_HOLD

    def after_step(self, c: "WalkingController", t: float, est, new_leg: str, from_flight: bool) -> None:
        c._hold_from = np.asarray(est.p_wa, float)[1 - LEG_INDEX[new_leg]].copy()
        c._t_hold0 = t - c.style.hold_time       # already held: no blend

    def begin_stopping(self, c: "WalkingController", t: float, est) -> None:
        sw = 1 - LEG_INDEX[c._leg]
        c.swings[sw].start(np.asarray(est.p_wa, float)[sw])
        c._t_step0 = t
        c._stance_z = float(np.asarray(est.p_wm, float)[LEG_INDEX[c._leg], 2])


class Hop2(GaitKind):
    """Double-legged hopping: stance = double support, the midpoint of the feet is the CoP and the planner's foothold;
    both feet land ``style.feet_width`` apart about it."""

    name = "hop2"

    def stance_point(self, c: "WalkingController", est) -> np.ndarray:
        return c._feet_mid(est)

    def landing_legs(self, c: "WalkingController") -> tuple[int, ...]:
        return (0, 1)

    def stance_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tau: float, z_ankle: float,
                    p_wa: np.ndarray, yaw_next: float) -> None:
        c.out.refs.phase = int(Phase.DOUBLE)
        c.out.stance_leg = -1

    def lift_off_legs(self, c: "WalkingController") -> tuple[int, ...]:
        return (0, 1)

    def flight_feet(self, c: "WalkingController", t: float, est, plan: StepPlan, tf: float, z_apex: float,
                    z_land: float, yaw_next: float) -> None:
        r = c.out.refs
        for i in range(2):
            tgt = plan.p_next + c._foot_offset(i)
            r.p_ankle[i], r.v_ankle[i], r.a_ankle[i] = c.swings[i].update(tf, tgt, plan.T_f, z_apex, z_land)
        r.foot_yaw[:] = yaw_next
        c.out.stance_leg = -1


GAIT_KINDS: dict[str, GaitKind] = {k.name: k for k in (Biped(), Hop1(), Hop2())}
"""The strategy of each ``style.kind`` (:data:`bruce.control.gaits.KINDS`)."""
