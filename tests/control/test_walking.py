"""The walking state machine (bruce.control.walking, gait_fsm, gait_kinds) driven tick by tick with a scripted
estimate: no simulator. The feet stay where they are; the test closes and opens the foot switches the way a robot's
landing and lift-off would, and checks which states the controller goes through."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from bruce.config import load_robot
from bruce.control.dcm.params import load_gait
from bruce.control.gait_fsm import FLIGHT_STATES, TRANSITIONS, Event, WalkState, next_state
from bruce.control.gait_kinds import GAIT_KINDS
from bruce.control.gaits import KINDS, load_style
from bruce.control.walking import OperatorCommand, WalkingController
from bruce.control.walking_params import load_walking_params
from bruce.enums import WalkMode

S = WalkState
DT = 0.002


@dataclass
class Est:
    """A standing robot's estimate (world frame): feet 0.1 m apart, CoM 0.365 m above their midpoint, at rest."""

    p_wm: np.ndarray = field(default_factory=lambda: np.array([[0.0, -0.05, 0.0], [0.0, 0.05, 0.0]]))
    p_wa: np.ndarray = field(default_factory=lambda: np.array([[0.0, -0.05, 0.024], [0.0, 0.05, 0.024]]))
    R_wf: np.ndarray = field(default_factory=lambda: np.stack([np.eye(3), np.eye(3)]))
    p_com: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.365]))
    v_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v_wm: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    dcm: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.365]))
    R_wb: np.ndarray = field(default_factory=lambda: np.eye(3))
    contacts: np.ndarray = field(default_factory=lambda: np.ones(4, bool))


def set_feet(est: Est, right: bool, left: bool) -> None:
    est.contacts[:] = (right, right, left, left)


def controller(name: str, **style) -> WalkingController:
    s = load_style(f"bruce.{name}")
    return WalkingController(load_gait(f"bruce.{name}"), load_walking_params(), a5=load_robot().kin.a5,
                             style=replace(s, **style), name=name)


def run(w: WalkingController, t_end: float, walk_until: float, flight_time: float = 0.04,
        t0: float = 0.0) -> list[tuple[float, WalkMode, WalkState, int]]:
    """Tick ``w`` to ``t_end`` commanding walking until ``walk_until``. Switches: in stance the stance foot (both for
    hop2 and in double support) is closed and the other open; after a lift-off every switch is open for
    ``flight_time`` s, then the landing foot's (both: hopping) close. Returns (t, mode, state, stance leg) per tick."""
    est, cmd, trace = Est(), OperatorCommand(), []
    t_lift = None
    t = t0
    while t < t_end:
        cmd.walk = t < walk_until
        st, leg = w.state, w.out.stance_leg
        if st in FLIGHT_STATES:
            t_lift = t if t_lift is None else t_lift
            down = t - t_lift >= flight_time
            land = [True, True] if w.style.kind != "biped" else [leg != 0, leg != 1]
            set_feet(est, down and land[0], down and land[1])
        else:
            t_lift = None
            if st == S.STANCE and leg >= 0 and w.kind.alternates and w.gait.T_f_max == 0.0:
                set_feet(est, True, True)          # walking: the swing foot "lands" as soon as it may
            elif st == S.STANCE and leg >= 0:
                set_feet(est, leg == 0, leg == 1)
            elif st == S.STOPPING:
                set_feet(est, True, True)          # hop1: the held foot is put down
            else:
                set_feet(est, True, True)
        o = w.step(t, est, cmd)
        trace.append((t, WalkMode(o.mode), w.state, o.stance_leg))
        t = round(t + DT, 9)
    return trace


def runs(xs) -> list:
    """``xs`` without consecutive repeats."""
    out: list = []
    for x in xs:
        if not out or out[-1] != x:
            out.append(x)
    return out


def states(trace) -> list[WalkState]:
    """The distinct consecutive states of a trace."""
    return runs(s for _, _, s, _ in trace)


# ---------------------------------------------------------------------------------------------------- the table
def test_table_is_closed_and_halt_always_ends_in_double_support():
    for s in S:
        assert next_state(s, Event.HALT) == S.DOUBLE_SUPPORT
    reached, todo = {S.DOUBLE_SUPPORT}, [S.DOUBLE_SUPPORT]
    while todo:
        s = todo.pop()
        for (a, _), b in TRANSITIONS.items():
            if a == s and b not in reached:
                reached.add(b)
                todo.append(b)
    assert reached == set(S)
    with pytest.raises(ValueError, match="no transition from DOUBLE_SUPPORT on LIFT_OFF"):
        next_state(S.DOUBLE_SUPPORT, Event.LIFT_OFF)
    with pytest.raises(ValueError):
        next_state(S.LANDING, Event.LIFT_OFF)
    assert set(GAIT_KINDS) == set(KINDS)
    assert GAIT_KINDS["biped"].alternates and not GAIT_KINDS["hop1"].alternates


# ---------------------------------------------------------------------------------------------------- gaits
def test_walk_alternates_stance_legs_and_stops_at_a_touchdown():
    w = controller("walk")
    tr = run(w, 2.5, walk_until=1.5)
    assert runs(m for _, m, _, _ in tr) == [WalkMode.SHIFT, WalkMode.WALK, WalkMode.BALANCE]
    assert states(tr) == [S.DOUBLE_SUPPORT, S.STANCE, S.DOUBLE_SUPPORT]
    legs = [leg for _, m, _, leg in tr if m == WalkMode.WALK]
    switches = [b for a, b in zip(legs, legs[1:]) if a != b]
    assert len(switches) >= 4 and all(a != b for a, b in zip(switches, switches[1:]))   # r, l, r, ...


def test_run_has_flight_between_stances():
    w = controller("run")
    tr = run(w, 2.0, walk_until=1.4)
    st = states(tr)
    assert st[:4] == [S.DOUBLE_SUPPORT, S.STANCE, S.FLIGHT, S.STANCE] and st[-1] == S.DOUBLE_SUPPORT
    assert st.count(S.FLIGHT) >= 3 and S.LANDING not in st and S.STOPPING not in st
    # in flight the stance leg published is the lift-off leg, and it changes from flight to flight
    lift_legs = [leg for (_, _, s, leg), (_, _, s0, _) in zip(tr[1:], tr) if s == S.FLIGHT and s0 == S.STANCE]
    assert all(a != b for a, b in zip(lift_legs, lift_legs[1:]))


def test_hop1_stop_lands_on_both_feet():
    w = controller("hop1")
    tr = run(w, 2.5, walk_until=1.2)
    st = states(tr)
    assert S.LANDING in st and S.STOPPING not in st and st[-1] == S.DOUBLE_SUPPORT
    assert st[st.index(S.LANDING) + 1] == S.DOUBLE_SUPPORT
    assert {leg for _, m, _, leg in tr if m == WalkMode.WALK} == {0}          # always the hop leg (right)
    assert tr[-1][1] == WalkMode.BALANCE


def test_hop1_one_legged_stop_puts_the_held_foot_down():
    w = controller("hop1", stop_both_feet=False)
    tr = run(w, 2.5, walk_until=1.2)
    st = states(tr)
    assert S.STOPPING in st and S.LANDING not in st
    k = st.index(S.STOPPING)
    assert st[k - 1] == S.FLIGHT and st[k + 1] == S.DOUBLE_SUPPORT


def test_hop2_double_stance_and_halt_in_flight():
    w = controller("hop2")
    est, cmd = Est(), OperatorCommand(walk=True)
    t, seen = 0.0, set()
    while w.state != S.FLIGHT and t < 3.0:
        seen.add((w.state, w.out.stance_leg))
        set_feet(est, True, True)
        w.step(t, est, cmd)
        t = round(t + DT, 9)
    assert w.state == S.FLIGHT and (S.STANCE, -1) in seen and (S.STANCE, 0) not in seen
    cmd.estop = True                            # damping in flight: straight to double support
    o = w.step(t, est, cmd)
    assert w.state == S.DOUBLE_SUPPORT and o.mode == WalkMode.DAMPING and not o.flight


def test_calibration_skips_a_disturbed_step_and_holds_after_it():
    """A step whose velocity error exceeds velocity_err_reject (a push) is not integrated, nor are the steps ending
    within velocity_hold of it; an ordinary step's error is integrated, clipped to velocity_err_gate (issue 23)."""
    w = controller("walk")
    p = w.params
    assert p.velocity_err_gate < p.velocity_err_reject
    est, vel = Est(), (0.3, 0.0, 0.0)
    w._yaw_ref = 0.0                                 # heading: world x (set by the first tick otherwise)

    def step_end(t: float, v_achieved: float) -> np.ndarray:
        """The touchdown at ``t`` ending a step walked at ``v_achieved`` since the last one."""
        est.p_com = est.p_com + np.array([v_achieved * (t - w._t_td), 0.0, 0.0])
        w._calibrate(t, est, vel)
        return w._v_corr.copy()

    w._calibrate(0.0, est, vel)                      # the first touchdown: no step to measure yet
    c1 = step_end(0.2, 0.25)                         # ordinary step: 0.05 m/s short
    assert c1[0] == pytest.approx(p.velocity_ki * 0.05)
    c2 = step_end(0.4, 0.3 - p.velocity_err_reject - 0.1)   # pushed step
    assert c2[0] == c1[0]
    t_hold = 0.4 + p.velocity_hold
    c3 = step_end(t_hold - 0.05, 0.25)               # ordinary step ending inside the hold
    assert c3[0] == c1[0]
    c4 = step_end(t_hold + 0.15, 0.3 - 0.5 * (p.velocity_err_gate + p.velocity_err_reject))  # after it: clipped
    assert c4[0] == pytest.approx(c1[0] + p.velocity_ki * p.velocity_err_gate)
