"""Conversions between the pure components' objects and the blackboard records (:mod:`bruce.shm.schemas`).

The pure algorithms (estimator, walking controller, WBC) know nothing about shared memory; the process wrappers
use these functions to fill or read records. Every function writes into a preallocated object (no allocation per
tick beyond numpy's small temporaries).
"""

from __future__ import annotations

import numpy as np

from bruce.control.estimator import EstimatorOutput
from bruce.control.rotations import rot_x, rot_y, rot_z, yaw_of
from bruce.control.walking import OperatorCommand, WalkingOutput
from bruce.control.wbc import WbcCommand, WbcReferences
from bruce.enums import Phase
from bruce.shm.schemas import COMMAND_JOINTS, PLAN, STATE, USER

_POINT = {"toe": 0, "heel": 1, "mid": 2, "ankle": 3}


def state_to_record(o: EstimatorOutput, rec: np.void, phase: int) -> None:
    """Fill a ``state`` record from an estimator output."""
    rec["p_wb"] = o.p_wb
    rec["R_wb"] = o.R_wb
    rec["v_wb"] = o.v_wb
    rec["w_bb"] = o.w_bb
    rec["p_wcom"] = o.p_com
    rec["v_wcom"] = o.v_com
    rec["dcm"] = o.dcm
    # the (2 legs, 4 points, 3) blocks, written through views of the record: the contact points (toe, heel per leg;
    # p_wc is toe_r, heel_r, toe_l, heel_l) in one copy each, then mid and ankle
    pf = rec["p_w_foot"]
    vf = rec["v_w_foot"]
    pf[:, :2] = o.p_wc.reshape(2, 2, 3)
    vf[:, :2] = o.v_wc.reshape(2, 2, 3)
    pf[:, 2], vf[:, 2] = o.p_wm, o.v_wm
    pf[:, 3], vf[:, 3] = o.p_wa, o.v_wa
    rec["R_wf"] = o.R_wf
    rec["contact"] = o.contacts
    rec["phase"] = phase
    rec["valid"] = 1
    rec["q_model"] = o.q
    rec["v_model"] = o.v
    rec["omega"] = o.omega
    rec["bad_input"] = o.bad_input


class StateView:
    """An :class:`EstimatorOutput`-like read view of a ``state`` record (the attributes the high and low levels
    use). Call :meth:`load` with each new record."""

    def __init__(self) -> None:
        self._rec: np.void | None = None
        z = STATE.zeros()
        self.load(z)

    def load(self, rec: np.void) -> "StateView":
        if rec is self._rec:
            # the same record object as last time (the inline runner passes the estimator's own record, rewritten
            # in place): the array attributes are views of it and already hold the new values; refresh the copies
            self.t = 0.0
            pf, vf = self._foot
            self.p_wc = pf[:, :2].reshape(4, 3)
            self.v_wc = vf[:, :2].reshape(4, 3)
            self.contacts = rec["contact"].astype(bool)
            self.omega = float(rec["omega"])
            return self
        self._rec = rec
        self.t = 0.0
        self.p_wb = rec["p_wb"]
        self.R_wb = rec["R_wb"]
        self.v_wb = rec["v_wb"]
        self.w_bb = rec["w_bb"]
        self.p_com = rec["p_wcom"]
        self.v_com = rec["v_wcom"]
        self.dcm = rec["dcm"]
        pf, vf = self._foot = rec["p_w_foot"], rec["v_w_foot"]
        self.p_wm = pf[:, _POINT["mid"]]
        self.v_wm = vf[:, _POINT["mid"]]
        self.p_wa = pf[:, _POINT["ankle"]]
        self.v_wa = vf[:, _POINT["ankle"]]
        self.p_wc = pf[:, :2].reshape(4, 3)
        self.v_wc = vf[:, :2].reshape(4, 3)
        self.R_wf = rec["R_wf"]
        self.contacts = rec["contact"].astype(bool)
        self.q = rec["q_model"]
        self.v = rec["v_model"]
        self.q_joints = self.q[7:]
        self.dq_joints = self.v[6:]
        self.omega = float(rec["omega"])
        return self


_USER_AT = {name: i for i, name in enumerate(USER.dtype.names)}   # field -> position in ``rec.item()``


def user_to_command(rec: np.void, out: OperatorCommand) -> OperatorCommand:
    """Read a ``user`` record (already validated by whoever wrote it) into an :class:`OperatorCommand`. The fields
    come from one ``rec.item()`` (Python ints and floats, the values ``int()``/``float()`` of each field give) instead
    of a dozen field lookups."""
    v, at = rec.item(), _USER_AT
    out.mode = int(v[at["mode"]])
    out.walk = bool(v[at["walk"]])
    out.vx, out.vy, out.yaw_rate = float(v[at["vx"]]), float(v[at["vy"]]), float(v[at["yaw_rate"]])
    out.dz_com = float(v[at["dz_com"]])
    out.roll, out.pitch, out.yaw = float(v[at["roll"]]), float(v[at["pitch"]]), float(v[at["yaw"]])
    out.estop = bool(v[at["estop"]])
    out.gait = int(v[at["gait"]])
    return out


def walking_to_plan(w: WalkingOutput, rec: np.void) -> None:
    """Fill a ``plan`` record from the walking controller's output."""
    r = w.refs
    rec["phase"] = r.phase
    rec["stance_leg"] = w.stance_leg
    rec["step_count"] = w.step_count
    rec["t_in_step"] = w.t_in_step
    rec["T_step"] = w.T_step
    rec["p_w_stance"] = w.p_w_stance
    rec["p_w_target"] = w.p_w_target
    rec["yaw_target"] = w.yaw_target
    sw = 1 - w.stance_leg if w.stance_leg >= 0 else 0
    rec["p_w_swing_ref"] = r.p_ankle[sw]
    rec["v_w_swing_ref"] = r.v_ankle[sw]
    rec["a_w_swing_ref"] = r.a_ankle[sw]
    rec["p_wcom_ref"] = r.p_com
    rec["v_wcom_ref"] = r.v_com
    rec["a_wcom_ref"] = r.a_com
    rec["dcm_ref"] = w.dcm_ref
    rec["yaw_ref"] = w.yaw_ref
    rec["torso_rpy_ref"] = w.torso_rpy
    rec["foot_pitch_ref"] = r.foot_pitch[sw]
    rec["yaw_rate_target"] = r.foot_yaw_rate[sw]
    rec["mode"] = w.mode
    rec["T_flight"] = w.T_flight
    rec["qp_failures"] = w.qp_failures
    rec["gait"] = w.gait
    rec["p_w_ankle_ref"] = r.p_ankle
    rec["v_w_ankle_ref"] = r.v_ankle
    rec["a_w_ankle_ref"] = r.a_ankle
    rec["foot_yaw_ref"] = r.foot_yaw


class PlanWriter:
    """:func:`walking_to_plan` through views of the record's fields, made once per record object (the high level
    fills its own record every tick): the same values in the same fields, bit for bit, without a field lookup per
    write (an ``np.void`` field assignment costs several times a view's). A record that is not a view of a 0-d
    array goes through :func:`walking_to_plan`."""

    def __init__(self) -> None:
        self._rec: np.void | None = None
        self._f: dict[str, np.ndarray] = {}

    def __call__(self, w: WalkingOutput, rec: np.void) -> None:
        if rec is not self._rec:
            base = rec.base
            if not isinstance(base, np.ndarray) or base.shape != () or base.dtype != PLAN.dtype:
                walking_to_plan(w, rec)
                return
            self._rec, self._f = rec, {n: base[n] for n in PLAN.dtype.names}
        f, r = self._f, w.refs
        f["phase"][()] = r.phase
        f["stance_leg"][()] = w.stance_leg
        f["step_count"][()] = w.step_count
        f["t_in_step"][()] = w.t_in_step
        f["T_step"][()] = w.T_step
        f["p_w_stance"][...] = w.p_w_stance
        f["p_w_target"][...] = w.p_w_target
        f["yaw_target"][()] = w.yaw_target
        sw = 1 - w.stance_leg if w.stance_leg >= 0 else 0
        f["p_w_swing_ref"][...] = r.p_ankle[sw]
        f["v_w_swing_ref"][...] = r.v_ankle[sw]
        f["a_w_swing_ref"][...] = r.a_ankle[sw]
        f["p_wcom_ref"][...] = r.p_com
        f["v_wcom_ref"][...] = r.v_com
        f["a_wcom_ref"][...] = r.a_com
        f["dcm_ref"][...] = w.dcm_ref
        f["yaw_ref"][()] = w.yaw_ref
        f["torso_rpy_ref"][...] = w.torso_rpy
        f["foot_pitch_ref"][()] = r.foot_pitch[sw]
        f["yaw_rate_target"][()] = r.foot_yaw_rate[sw]
        f["mode"][()] = w.mode
        f["T_flight"][()] = w.T_flight
        f["qp_failures"][()] = w.qp_failures
        f["gait"][()] = w.gait
        f["p_w_ankle_ref"][...] = r.p_ankle
        f["v_w_ankle_ref"][...] = r.v_ankle
        f["a_w_ankle_ref"][...] = r.a_ankle
        f["foot_yaw_ref"][...] = r.foot_yaw


_PLAN_AT = {name: i for i, name in enumerate(PLAN.dtype.names)}   # field -> position in ``rec.item()``


class PlanReferences:
    """:func:`plan_to_references` with the record read in one ``rec.item()`` (Python numbers, and copies of the
    array fields: the values the field lookups gave) and the torso rotation kept while the bits of
    ``torso_rpy_ref`` stay the same (the same three rotations of the same numbers): the same references, bit for
    bit, for a record that may be a fresh copy each tick (the process runners read one)."""

    def __init__(self) -> None:
        self._rpy: bytes | None = None
        self._R = np.eye(3)

    def __call__(self, rec: np.void, st: StateView, ref: WbcReferences) -> WbcReferences:
        v, at = rec.item(), _PLAN_AT
        ref.phase = int(v[at["phase"]])
        ref.gait = int(v[at["gait"]])
        ref.p_com[:] = v[at["p_wcom_ref"]]
        ref.v_com[:] = v[at["v_wcom_ref"]]
        ref.a_com[:] = v[at["a_wcom_ref"]]
        rpy = v[at["torso_rpy_ref"]]
        key = rpy.tobytes()
        if key != self._rpy:
            roll, pitch, yaw = rpy
            self._R = rot_z(float(yaw)) @ rot_y(float(pitch)) @ rot_x(float(roll))
            self._rpy = key
        ref.R_torso[:] = self._R
        ref.w_torso[:] = 0.0
        ref.dw_torso[:] = 0.0
        ref.p_ankle[:] = st.p_wa
        ref.v_ankle[:] = 0.0
        ref.a_ankle[:] = 0.0
        for i in range(2):
            ref.foot_yaw[i] = yaw_of(st.R_wf[i])
        ref.foot_yaw_rate[:] = 0.0
        ref.foot_pitch[:] = 0.0
        leg = int(v[at["stance_leg"]])
        if ref.phase == _FLIGHT:          # both legs swing: per-leg references
            pa, va, aa, fy = (v[at[n]] for n in ("p_w_ankle_ref", "v_w_ankle_ref", "a_w_ankle_ref", "foot_yaw_ref"))
            for sw in range(2):
                ref.p_ankle[sw] = pa[sw]
                ref.v_ankle[sw] = va[sw]
                ref.a_ankle[sw] = aa[sw]
                ref.foot_yaw[sw] = fy[sw]
                ref.foot_yaw_rate[sw] = v[at["yaw_rate_target"]]
                ref.foot_pitch[sw] = v[at["foot_pitch_ref"]]
        elif leg >= 0:
            sw = 1 - leg
            ref.p_ankle[sw] = v[at["p_w_swing_ref"]]
            ref.v_ankle[sw] = v[at["v_w_swing_ref"]]
            ref.a_ankle[sw] = v[at["a_w_swing_ref"]]
            ref.foot_yaw[sw] = v[at["yaw_target"]]
            ref.foot_yaw_rate[sw] = v[at["yaw_rate_target"]]
            ref.foot_pitch[sw] = v[at["foot_pitch_ref"]]
        return ref


_FLIGHT = int(Phase.FLIGHT)


def plan_to_references(rec: np.void, st: StateView, ref: WbcReferences) -> WbcReferences:
    """Rebuild the WBC references from a ``plan`` record and the current state (stance rows from the state)."""
    ref.phase = int(rec["phase"])
    ref.gait = int(rec["gait"])
    ref.p_com[:] = rec["p_wcom_ref"]
    ref.v_com[:] = rec["v_wcom_ref"]
    ref.a_com[:] = rec["a_wcom_ref"]
    roll, pitch, yaw = rec["torso_rpy_ref"]
    ref.R_torso[:] = rot_z(float(yaw)) @ rot_y(float(pitch)) @ rot_x(float(roll))
    ref.w_torso[:] = 0.0
    ref.dw_torso[:] = 0.0
    ref.p_ankle[:] = st.p_wa
    ref.v_ankle[:] = 0.0
    ref.a_ankle[:] = 0.0
    for i in range(2):
        ref.foot_yaw[i] = yaw_of(st.R_wf[i])
    ref.foot_yaw_rate[:] = 0.0
    ref.foot_pitch[:] = 0.0
    leg = int(rec["stance_leg"])
    if ref.phase == int(Phase.FLIGHT):          # both legs swing: per-leg references
        for sw in range(2):
            ref.p_ankle[sw] = rec["p_w_ankle_ref"][sw]
            ref.v_ankle[sw] = rec["v_w_ankle_ref"][sw]
            ref.a_ankle[sw] = rec["a_w_ankle_ref"][sw]
            ref.foot_yaw[sw] = rec["foot_yaw_ref"][sw]
            ref.foot_yaw_rate[sw] = rec["yaw_rate_target"]
            ref.foot_pitch[sw] = rec["foot_pitch_ref"]
    elif leg >= 0:
        sw = 1 - leg
        ref.p_ankle[sw] = rec["p_w_swing_ref"]
        ref.v_ankle[sw] = rec["v_w_swing_ref"]
        ref.a_ankle[sw] = rec["a_w_swing_ref"]
        ref.foot_yaw[sw] = rec["yaw_target"]
        ref.foot_yaw_rate[sw] = rec["yaw_rate_target"]
        ref.foot_pitch[sw] = rec["foot_pitch_ref"]
    return ref


def command_to_record(c: WbcCommand, rec: np.void, deadline_ns: int) -> None:
    """Fill a ``command_joints`` record from the WBC's command: the one joint-command type's fields
    (:meth:`bruce.control.joint_command.JointCommand.to_record`), then the controller's counters. ``deadline_ns`` is
    informational only: every driver judges a command's age from the blackboard's write time, never from it."""
    c.to_record(rec)
    rec["deadline_ns"] = deadline_ns
    st = c.status
    rec["solver_failures"] = st.solver_failures
    rec["fallback_ticks"] = st.fallback_ticks
    rec["saturation_ticks"] = st.saturation_ticks
    rec["safety_stop"] = st.safety_stop


__all__ = ["StateView", "state_to_record", "user_to_command", "walking_to_plan", "plan_to_references",
           "PlanWriter", "PlanReferences", "command_to_record", "STATE", "PLAN", "USER", "COMMAND_JOINTS"]
