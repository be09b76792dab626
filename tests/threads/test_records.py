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
