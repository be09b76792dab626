"""The one command interpretation (bruce.control.joint_command): modes, limits, finite checks, freshness from the
blackboard's write time on the receiver's clock, forced damping."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.joint_command import (MODE_DAMPING, MODE_PD, MODE_TORQUE, CommandInterpreter, CommandRules,
                                         JointCommand, Reason, Reject)
from bruce.shm.schemas import COMMAND_JOINTS

MS = 1_000_000
RULES = CommandRules(deadline_ns=10 * MS, damping_kd=0.5, tau_max=10.5, q_min=np.full(10, -10.0),
                     q_max=np.full(10, 10.0))


def rec(mode=MODE_PD, tau=0.0, q=0.0, kp=20.0, kd=0.5, t_ns=0, **kw):
    r = COMMAND_JOINTS.record(mode=mode, tau_ff=np.full(10, tau), q_ref=np.full(10, q), kp=np.full(10, kp),
                              kd=np.full(10, kd), t_ns=t_ns, **kw)
    return r


def test_modes_and_torque_limit():
    ci = CommandInterpreter(RULES)
    q, dq = np.full(10, 0.1), np.full(10, -1.0)
    a = ci.step(rec(MODE_PD, tau=1.0, q=0.3, kp=20.0, kd=0.5), written_ns=100, now_ns=100)
    assert not a.damping and a.reason == Reason.COMMANDED
    assert a.torque(q, dq) == pytest.approx(1.0 + 20.0 * 0.2 + 0.5 * 1.0)
    a = ci.step(rec(MODE_TORQUE, tau=3.0), written_ns=200, now_ns=200)
    assert a.torque(q, dq) == pytest.approx(np.full(10, 3.0))
    a = ci.step(rec(MODE_TORQUE, tau=99.0), written_ns=300, now_ns=300)
    assert a.torque(q, dq) == pytest.approx(np.full(10, 10.5))                 # clamped to torque_max
    a = ci.step(rec(MODE_DAMPING, tau=5.0), written_ns=400, now_ns=400)
    assert a.damping and a.reason == Reason.DAMPING_MODE
    assert a.torque(q, dq) == pytest.approx(np.full(10, 0.5))                  # -damping_kd dq, refs ignored
    assert ci.counters.accepted == 4 and ci.counters.rejected == {}


def test_nothing_received_is_damping():
    a = CommandInterpreter(RULES).decide(now_ns=123)
    assert a.damping and a.reason == Reason.NO_COMMAND and a.age_ns == -1


def test_age_is_receiver_clock_minus_write_time_never_the_record_stamp():
    ci = CommandInterpreter(RULES)
    # the record claims to be from the far future (t_ns = 2**62, deadline_ns likewise): irrelevant
    r = rec(MODE_TORQUE, tau=1.0, t_ns=2**62, deadline_ns=2**62)
    assert not ci.step(r, written_ns=1_000 * MS, now_ns=1_000 * MS).damping
    assert not ci.decide(now_ns=1_010 * MS).damping                         # age == deadline: still fresh
    a = ci.decide(now_ns=1_010 * MS + 1)
    assert a.damping and a.reason == Reason.STALE and a.age_ns == 10 * MS + 1
    # the same record offered again (same write time) does not refresh it
    assert ci.step(r, written_ns=1_000 * MS, now_ns=1_020 * MS).reason == Reason.STALE
    assert ci.counters.received == 1 and ci.counters.stale_cycles == 2
    # a record stamped "now" inside, written long ago by the blackboard's clock: stale at once
    ci2 = CommandInterpreter(RULES)
    a = ci2.step(rec(MODE_TORQUE, t_ns=5_000 * MS), written_ns=4_000 * MS, now_ns=5_000 * MS)
    assert a.damping and a.reason == Reason.STALE


def test_record_written_in_the_future_is_rejected():
    ci = CommandInterpreter(RULES)
    assert ci.receive(rec(MODE_TORQUE, tau=1.0), written_ns=2_000, now_ns=1_000) == Reject.FUTURE
    a = ci.decide(now_ns=1_000)
    assert a.damping and a.reason == Reason.NO_COMMAND and ci.counters.rejected == {"FUTURE": 1}


@pytest.mark.parametrize("field,value,why", [("tau_ff", np.nan, Reject.NONFINITE), ("q_ref", np.inf, Reject.NONFINITE),
                                             ("dq_ref", -np.inf, Reject.NONFINITE), ("kp", np.nan, Reject.NONFINITE),
                                             ("kd", np.nan, Reject.NONFINITE), ("kp", -1.0, Reject.NEGATIVE_GAIN),
                                             ("kd", -0.1, Reject.NEGATIVE_GAIN), ("mode", 7, Reject.BAD_MODE)])
def test_invalid_record_is_never_applied_last_valid_kept_until_its_deadline(field, value, why):
    ci = CommandInterpreter(RULES)
    good = rec(MODE_TORQUE, tau=2.0)
    ci.step(good, written_ns=0, now_ns=0)
    bad = rec(MODE_TORQUE, tau=2.0)
    if field == "mode":
        bad["mode"] = value
    else:
        bad[field][3] = value
    assert ci.receive(bad, written_ns=2 * MS, now_ns=2 * MS) == why
    a = ci.decide(now_ns=2 * MS)
    assert not a.damping and a.torque(np.zeros(10), np.zeros(10)) == pytest.approx(np.full(10, 2.0))
    assert np.isfinite(a.torque(np.zeros(10), np.zeros(10))).all()
    a = ci.decide(now_ns=10 * MS + 1)                 # the last valid one ages from its own write time
    assert a.damping and a.reason == Reason.STALE
    assert ci.counters.rejected == {why.name: 1}
    # an invalid first record: damping (nothing valid to keep)
    ci2 = CommandInterpreter(RULES)
    a = ci2.step(bad, written_ns=5, now_ns=5)
    assert a.damping and a.reason == Reason.NO_COMMAND


def test_forced_damping_overrides_a_fresh_command():
    ci = CommandInterpreter(RULES)
    ci.step(rec(MODE_TORQUE, tau=2.0), written_ns=0, now_ns=0)
    a = ci.decide(now_ns=1, force_damping=True)
    assert a.damping and a.reason == Reason.FORCED and ci.counters.forced_cycles == 1
    assert not ci.decide(now_ns=2).damping          # the verdict is an input: latching is the caller's


def test_a_substituted_record_under_the_same_write_time_is_taken():
    """The loop's supervisor gate may replace the command by a damping record: same write time, new content."""
    ci = CommandInterpreter(RULES)
    ci.step(rec(MODE_TORQUE, tau=2.0), written_ns=0, now_ns=0)
    a = ci.step(rec(MODE_DAMPING), written_ns=0, now_ns=1)
    assert a.damping and a.reason == Reason.DAMPING_MODE


def test_joint_command_round_trip_and_views():
    c = JointCommand(MODE_PD, np.arange(10.0), np.ones(10), np.zeros(10), np.full(10, 3.0), np.full(10, 0.1), t=1.5)
    r = c.to_record(COMMAND_JOINTS.zeros())
    d = JointCommand.from_record(r)
    assert d.mode == MODE_PD and d.tau_ff[3] == 3.0 and d.kp[0] == 3.0 and d.t == 0.0   # t never from a record
    ci = CommandInterpreter(RULES)
    a = ci.step(c, written_ns=7, now_ns=7)
    c.tau_ff[:] = 99.0                               # the sender's buffer changes: the accepted copy does not
    assert a.tau_ff[3] == 3.0


@pytest.mark.parametrize("mode", [MODE_PD, MODE_TORQUE, MODE_DAMPING])
def test_torque_into_buffers_equals_the_expression_bit_for_bit(mode):
    """The law evaluated into preallocated buffers (the MuJoCo driver, every physics step) gives the torques of
    ``clip(tau_ff + kp (q_ref - q) + kd (dq_ref - dq), -tau_max, tau_max)`` (``-damping_kd dq`` when damping) bit
    for bit, saturated and non-finite entries included."""
    rng = np.random.default_rng(7)
    ci = CommandInterpreter(RULES)
    out, tmp = np.zeros(10), np.zeros(10)
    for i in range(200):
        r = rec(mode, t_ns=i)
        for k in ("tau_ff", "q_ref", "dq_ref"):
            r[k] = rng.normal(0.0, 8.0, 10)
        r["kp"], r["kd"] = rng.uniform(0.0, 60.0, 10), rng.uniform(0.0, 2.0, 10)
        a = ci.step(r, written_ns=i, now_ns=i)
        assert a.damping == (mode == MODE_DAMPING)
        q, dq = rng.normal(0.0, 1.0, 10), rng.normal(0.0, 30.0, 10)
        q[i % 10] = (np.nan, np.inf, -np.inf, 0.0, -0.0)[i % 5]
        if a.damping:
            want = np.clip(-a.damping_kd * dq, -a.tau_max, a.tau_max)
        elif a.mode == MODE_PD:
            want = np.clip(a.tau_ff + a.kp * (a.q_ref - q) + a.kd * (a.dq_ref - dq), -a.tau_max, a.tau_max)
        else:
            want = np.clip(a.tau_ff, -a.tau_max, a.tau_max)
        got = a.torque(q, dq, out=out, tmp=tmp)
        assert got is out
        for x in (got, a.torque(q, dq)):
            assert np.array_equal(x, want, equal_nan=True) and np.array_equal(np.signbit(x), np.signbit(want))


def test_q_ref_is_clipped_into_the_joint_box(robot):
    """A PD reference past a joint's limit (robot.toml joints lower/upper) is applied at the limit and counted; a
    reference inside is untouched (bit for bit)."""
    rules = CommandRules.from_settings(0.010, 0.5, 10.5, robot.joints.lower, robot.joints.upper)
    ci = CommandInterpreter(rules)
    inside = np.r_[robot.joints.stand, robot.joints.stand]
    r = rec(MODE_PD)
    r["q_ref"] = inside
    a = ci.step(r, written_ns=100, now_ns=100)
    assert np.array_equal(a.q_ref, inside) and ci.counters.q_ref_clipped == 0
    far = inside.copy()
    far[3], far[8] = 3.0, -3.0                       # right knee past its upper limit, left knee past its lower
    r["q_ref"] = far
    a = ci.step(r, written_ns=200, now_ns=200)
    assert a.q_ref[3] == robot.joints.upper[3] and a.q_ref[8] == robot.joints.lower[3]
    assert np.array_equal(np.delete(a.q_ref, [3, 8]), np.delete(far, [3, 8]))
    assert ci.counters.q_ref_clipped == 1 and ci.counters.as_dict()["q_ref_clipped"] == 1
