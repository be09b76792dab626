"""Blackboard record conversions (bruce.threads.records): the reads that skip work return what the full reads do."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from bruce.control.walking import OperatorCommand, WalkingOutput
from bruce.control.wbc import WbcReferences
from bruce.shm.schemas import PLAN, STATE, USER
from bruce.threads.records import (PlanReferences, PlanWriter, StateView, plan_to_references, user_to_command,
                                   walking_to_plan)

_ATTRS = ("p_wb", "R_wb", "v_wb", "w_bb", "p_com", "v_com", "dcm", "p_wm", "v_wm", "p_wa", "v_wa", "p_wc", "v_wc",
          "R_wf", "contacts", "q", "v", "q_joints", "dq_joints", "omega", "t")


def test_state_view_of_a_record_rewritten_in_place_equals_a_fresh_view():
    """The inline runner passes the estimator's own record, rewritten in place each tick: the view reloaded from the
    same object equals a view of a copy, every attribute, over changing contents."""
    rng = np.random.default_rng(3)
    rec = STATE.zeros()
    v = StateView()
    for _ in range(5):
        for name in ("p_wb", "R_wb", "v_wb", "w_bb", "p_wcom", "v_wcom", "dcm", "p_w_foot", "v_w_foot", "R_wf",
                     "q_model", "v_model"):
            rec[name] = rng.normal(size=rec[name].shape)
        rec["contact"] = rng.integers(0, 2, 4)
        rec["omega"] = rng.normal()
        v.load(rec)
        ref = StateView().load(np.array(rec, copy=True)[()])
        for a in _ATTRS:
            assert np.array_equal(getattr(v, a), getattr(ref, a)), a


def test_user_to_command_reads_every_field():
    rec = USER.record(mode=1, walk=1, vx=0.25, vy=-0.1, yaw_rate=0.3, dz_com=-0.02, roll=0.01, pitch=-0.02,
                      yaw=0.5, estop=1, gait=2)
    c = user_to_command(rec, OperatorCommand())
    assert (c.mode, c.walk, c.estop, c.gait) == (1, True, True, 2)
    assert (c.vx, c.vy, c.yaw_rate, c.dz_com, c.roll, c.pitch, c.yaw) == tuple(
        float(rec[k]) for k in ("vx", "vy", "yaw_rate", "dz_com", "roll", "pitch", "yaw"))
    assert all(type(x) is float for x in (c.vx, c.vy, c.yaw_rate, c.dz_com, c.roll, c.pitch, c.yaw))


def _state_to_record_per_point(o, rec, phase):
    """The reference: the former point-by-point fill of the foot blocks (then the same other fields)."""
    pf, vf = rec["p_w_foot"], rec["v_w_foot"]
    for leg in range(2):
        pf[leg, 0], pf[leg, 1] = o.p_wc[2 * leg], o.p_wc[2 * leg + 1]
        vf[leg, 0], vf[leg, 1] = o.v_wc[2 * leg], o.v_wc[2 * leg + 1]
        pf[leg, 2], vf[leg, 2] = o.p_wm[leg], o.v_wm[leg]
        pf[leg, 3], vf[leg, 3] = o.p_wa[leg], o.v_wa[leg]
    for k, name in (("p_wb", "p_wb"), ("R_wb", "R_wb"), ("v_wb", "v_wb"), ("w_bb", "w_bb"), ("p_com", "p_wcom"),
                    ("v_com", "v_wcom"), ("dcm", "dcm"), ("R_wf", "R_wf"), ("contacts", "contact"), ("q", "q_model"),
                    ("v", "v_model"), ("omega", "omega"), ("bad_input", "bad_input")):
        rec[name] = getattr(o, k)
    rec["phase"], rec["valid"] = phase, 1


def test_state_to_record_equals_the_per_point_fill():
    from types import SimpleNamespace

    from bruce.threads.records import state_to_record

    rng = np.random.default_rng(5)
    for _ in range(10):
        o = SimpleNamespace(**{k: rng.normal(size=sh) for k, sh in (
            ("p_wb", 3), ("R_wb", (3, 3)), ("v_wb", 3), ("w_bb", 3), ("p_com", 3), ("v_com", 3), ("dcm", 3),
            ("p_wc", (4, 3)), ("v_wc", (4, 3)), ("p_wm", (2, 3)), ("v_wm", (2, 3)), ("p_wa", (2, 3)), ("v_wa", (2, 3)),
            ("R_wf", (2, 3, 3)), ("q", 17), ("v", 16))}, contacts=rng.integers(0, 2, 4).astype(bool),
            omega=float(rng.normal()), bad_input=1)
        a, b = STATE.zeros(), STATE.zeros()
        _state_to_record_per_point(o, a, 2)
        state_to_record(o, b, 2)
        assert a.tobytes() == b.tobytes()


def _walking_output(rng, stance: int, phase: int) -> WalkingOutput:
    w = WalkingOutput(mode=int(rng.integers(0, 4)), stance_leg=stance, step_count=int(rng.integers(0, 99)),
                      t_in_step=float(rng.normal()), T_step=float(rng.normal()), yaw_target=float(rng.normal()),
                      yaw_ref=float(rng.normal()), qp_failures=int(rng.integers(0, 9)), T_flight=float(rng.normal()),
                      gait=int(rng.integers(0, 5)))
    for a in ("p_w_stance", "p_w_target", "dcm_ref", "torso_rpy"):
        getattr(w, a)[:] = rng.normal(size=3)
    r = w.refs
    r.phase = phase
    for a in ("p_com", "v_com", "a_com"):
        getattr(r, a)[:] = rng.normal(size=3)
    for a in ("p_ankle", "v_ankle", "a_ankle"):
        getattr(r, a)[:] = rng.normal(size=(2, 3))
    for a in ("foot_yaw", "foot_yaw_rate", "foot_pitch"):
        getattr(r, a)[:] = rng.normal(size=2)
    return w


def _fields_bytes(rec: np.void) -> list[bytes]:
    """Every field's bytes (the padding between fields of the aligned dtype is not data)."""
    return [np.asarray(rec[n]).tobytes() for n in rec.dtype.names]


def _ref_bytes(ref: WbcReferences) -> list[tuple[str, bytes]]:
    return [(f.name, np.asarray(getattr(ref, f.name)).tobytes()) for f in fields(ref)]


def test_plan_writer_and_plan_references_equal_the_plain_conversions_bit_for_bit():
    """The views of PlanWriter and the one-item read and kept torso rotation of PlanReferences give the bytes of
    walking_to_plan and plan_to_references: every stance (double, right, left), flight, a repeated and a changed torso
    reference, -0.0 and NaN in it, a plan record that is a fresh copy each time (the process runners)."""
    rng = np.random.default_rng(22)
    writer, reader = PlanWriter(), PlanReferences()
    rec = PLAN.zeros()
    ref, plain_ref = WbcReferences(), WbcReferences()
    view = StateView()
    st = STATE.zeros()
    rpy_cases = [None, None, (0.0, -0.0, 0.3), (-0.0, 0.0, 0.3), (np.nan, 0.0, 0.1), (np.nan, 0.0, 0.1)]
    prev_rpy = np.zeros(3)
    for i in range(24):
        stance, phase = [(-1, 0), (0, 1), (1, 2), (-1, 3)][i % 4]
        w = _walking_output(rng, stance, phase)
        if i % 6 == 1:
            w.torso_rpy[:] = prev_rpy                      # the same torso reference as last time
        case = rpy_cases[i % 6]
        if case is not None:
            w.torso_rpy[:] = case
        prev_rpy = w.torso_rpy.copy()
        plain = rec.copy()
        walking_to_plan(w, plain)
        writer(w, rec)
        assert _fields_bytes(rec) == _fields_bytes(plain)
        for name in ("p_w_foot", "R_wf"):
            st[name] = rng.normal(size=st[name].shape)
        view.load(st)
        for plan in (rec, np.array(rec, copy=True)[()]):   # the high level's own record, and a read copy
            plan_to_references(plan, view, plain_ref)
            assert _ref_bytes(reader(plan, view, ref)) == _ref_bytes(plain_ref)
    copy = np.array(rec, copy=True)[()]                    # not a view of a 0-d array of its own: the plain path
    w = _walking_output(rng, 0, 1)
    plain = copy.copy()
    walking_to_plan(w, plain)
    PlanWriter()(w, copy)
    assert _fields_bytes(copy) == _fields_bytes(plain)
