"""The process loop's pieces: loop health (the overrun rule on a loop's own ticks, published in ``loop_<name>``),
the gate (the supervisor's verdict on the inputs, the fall rule), and a fall end to end (inline runner)."""

from __future__ import annotations

import os

import numpy as np

from bruce.config import load_robot, load_runtime
from bruce.shm import Segment
from bruce.shm.schemas import SCHEMAS
from bruce.sim.scenario import parse_push, scenario, with_overrides
from bruce.threads.loop import LOOP, Gate, LoopHealth, fall_rule, loop_segment_name
from bruce.threads.overrun import FaultKind
from bruce.threads.simrun import run_inline_scenario


def test_loop_health_publishes_the_overrun_with_its_stack_time():
    ns = f"lh{os.getpid()}"
    cfg = load_runtime()
    h = LoopHealth("low_level", 500.0, cfg, ns)
    seg = Segment.attach(loop_segment_name("low_level"), LOOP, namespace=ns)
    try:
        t = 0
        for k in range(200):                      # on time: 0.5 ms of work per 2 ms period
            h.account(t, t + 500_000, k, k * 2_000_000)
            t += 2_000_000
        assert int(seg.read()[0]["fault"]) == 0
        for k in range(200, 260):                 # --slow 3 ms: every tick 3.5 ms of work
            h.account(t, t + 3_500_000, k, k * 2_000_000)
            t += 3_500_000
        rec = seg.read()[0]
        assert int(rec["fault"]) == FaultKind.OVERRUN
        assert int(rec["fault_t_ns"]) == (200 + cfg.late_ticks - 1) * 2_000_000     # the 10th late tick
        assert b"overrun" in rec["fault_text"]
        s = h.summary()
        assert s["overruns"] == 60 and s["longest_late_run"] == 60 and s["fault"] == "overrun"
        assert s["work_p99_us"] >= 3500 and s["period_p50_us"] <= 2010
    finally:
        seg.close()
        h.close()
    assert not [f for f in os.listdir("/dev/shm") if f.startswith(f"bruce.{ns}.")]


def test_loop_health_counts_the_deadlines_a_stall_missed_in_a_row():
    """The soak's figures: one 20 ms stall of a 2 ms loop is one late tick but 9 deadlines missed in a row; the
    worst period is kept exactly (statistics only: no segment, no judging)."""
    h = LoopHealth("high_level", 500.0, load_runtime(), None, judge=False)
    t = 0
    for k, period in enumerate([2_000_000] * 10 + [20_000_000] + [2_000_000] * 10 + [3_500_000] * 3):
        h.account(t, t + 300_000, k, t)
        t += period
    h.account(t, t + 300_000, 24, t)
    s = h.summary()
    assert s["period_max_us"] == 20_000.0 and s["longest_late_run"] == 3 and s["longest_missed_run"] == 9
    assert s["overruns"] == 4 and s["fault"] is None


def _verdict(sup: Segment, faults: dict[str, int]) -> None:
    """Publish a supervisor record with these fault codes."""
    r = SCHEMAS["supervisor"].zeros()
    names = ["estimation", "high_level", "low_level", "driver"]
    r["n_proc"] = len(names)
    for i, n in enumerate(names):
        r["name"][i] = n.encode()
        r["fault_code"][i] = faults.get(n, 0)
    sup.write(r)


def test_gate_applies_the_supervisors_verdict():
    ns = f"gate{os.getpid()}"
    user = SCHEMAS["user"].zeros()
    user["walk"], user["vx"] = 1, 0.3
    sup = Segment.create("supervisor", SCHEMAS["supervisor"], namespace=ns)
    try:
        _verdict(sup, {})
        g = Gate(ns)
        inputs = {"user": user, "state": None}
        assert g.apply(inputs) is False and int(inputs["user"]["walk"]) == 1
        _verdict(sup, {"high_level": int(FaultKind.OVERRUN)})      # stop walking, keep balancing
        inputs = {"user": user, "state": None}
        assert g.apply(inputs) is False
        assert int(inputs["user"]["walk"]) == 0 and float(inputs["user"]["vx"]) == 0.0
        assert int(user["walk"]) == 1                               # the record read is not modified
        _verdict(sup, {"low_level": int(FaultKind.OVERRUN)})       # the torque path is late: damp
        assert g.apply({"command_joints": SCHEMAS["command_joints"].zeros()}) is True
        _verdict(sup, {})
        assert g.apply({}) is True                                  # latched until a restart
        g.close()
    finally:
        sup.close(unlink=True)


def test_gate_fall_rule_damps_from_the_tick_it_fires():
    g = Gate(None, fall_rule(load_robot()))
    st = SCHEMAS["state"].zeros()
    st["valid"], st["p_wcom"] = 1, (0.0, 0.0, 0.35)
    assert not any(g.apply({"state": st}) for _ in range(20))
    st["R_wb"] = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])          # lying on its back
    st["t_ns"] = 123_000_000
    out = [g.apply({"state": st}) for _ in range(20)]
    n = load_runtime().confirm_ticks
    assert out == [False] * (n - 1) + [True] * (20 - n + 1)
    assert g.fell_t_ns == 123_000_000 and "tilt" in g.fall.cause


def test_a_fall_is_a_fault_with_its_cause_followed_by_damping(robot):
    sc = with_overrides(scenario("walk"), duration=3.0, pushes=[parse_push("1.0:60:0:0.3")])
    drv, s = run_inline_scenario(robot, sc)
    assert s["fell"]
    fell = [f for f in s["faults"] if f["kind"] == "fell"]
    assert len(fell) == 1 and fell[0]["process"] == "driver" and fell[0]["action"] == "damping"
    assert fell[0]["cause"] and 1.0 < fell[0]["t"] < 3.0
    # damping from the tick after the fall was detected, and to the end (no torque control of a robot on the floor)
    log = drv.log.arrays()
    after = log["t"] > fell[0]["t"] + 0.02
    assert after.any() and log["damping"][after].all()
