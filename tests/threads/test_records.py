"""Blackboard record conversions (bruce.threads.records): the reads that skip work return what the full reads do."""

from __future__ import annotations

import numpy as np

from bruce.control.walking import OperatorCommand
from bruce.shm.schemas import STATE, USER
from bruce.threads.records import StateView, user_to_command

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
