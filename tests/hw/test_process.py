"""The hardware driver process over the blackboard, with the emulated devices in a child process (no MuJoCo)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from bruce.shm import Segment
from bruce.shm.errors import ShmError
from bruce.shm.schemas import COMMAND_JOINTS, JOINTS, SENSE
from bruce.threads.loop import LOOP


def _attach(name, schema, ns, timeout):
    t_end = time.monotonic() + timeout
    while True:
        try:
            return Segment.attach(name, schema, namespace=ns)
        except ShmError:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.05)


def test_process_publishes_applies_commands_and_ends_damped(tmp_path):
    """Also: it runs on the stack's one loop (bruce.threads.hardware): its ``loop_driver`` segment is there for the
    supervisor to watch, and its statistics are the loop's (period and work histograms, the policy it got)."""
    ns = f"hwt{os.getpid()}"
    summary = tmp_path / "summary.json"
    stats = tmp_path / "stats.json"
    cmd_seg = Segment.create("command_joints", COMMAND_JOINTS, namespace=ns)
    proc = subprocess.Popen([sys.executable, "-m", "bruce.hw.process", "--robot", ns, "--emulated", "--no-hil",
                             "--duration", "6", "--summary-file", str(summary), "--skip-ramp",
                             "--stats", str(stats)])
    try:
        joints = _attach("joints", JOINTS, ns, 60.0)
        sense = _attach("sense", SENSE, ns, 10.0)
        loop = _attach("loop_driver", LOOP, ns, 10.0)
        rec, seq, _ = joints.wait_newer(0, timeout=60.0)
        assert seq > 0 and np.all(np.isfinite(rec["q"]))
        q0 = rec["q"].copy()
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:  # fresh PD commands holding the measured pose
            cmd_seg.write(COMMAND_JOINTS.record(mode=2, q_ref=q0, kp=np.full(10, 20.0), kd=np.full(10, 0.5)))
            time.sleep(0.002)
        rec, seq2, _ = joints.read()
        assert seq2 > seq
        srec, sseq, _ = sense.read()
        assert sseq > 0 and abs(srec["accel"][2] - 9.80665) < 1e-4 and srec["contacts"].all()
        lrec = loop.read()[0]
        assert lrec["ticks"] > 100 and lrec["nominal_period_us"] > 0.0
        loop.close()
        # then the commands stop: the driver damps (stale), and latches after stale_latch_s
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        cmd_seg.close(unlink=True)
    st = json.loads(stats.read_text())
    assert st["ticks"] > 100 and st["period_p99_us"] > 0.0 and st["policy"] in ("fifo", "other")
    assert st["hygiene"]["policy"] == st["policy"]
    out = json.loads(summary.read_text())
    assert out["final_state"] == "damped"
    h = out["hw_faults"]
    why = (out["reason"], {k: h[k] for k in ("cycles", "run_cycles", "stale_cycles", "damping_cycles")})
    assert h["cycles"] > 100 and h["run_cycles"] > 20, why  # it was commanded (RUN) ...
    assert h["stale_cycles"] > 0 or "silent" in out["reason"], why  # ... then the commands stopped
    assert out["emulator"]["bear_requests"] > 100 and out["emulator"]["errors"] == []
    left = [n for n in os.listdir("/dev/shm") if ns in n]
    assert left == []


def test_estop_latch_damps_the_hardware_driver_whoever_writes_user(tmp_path):
    """#19: the e-stop latch (`bruce shm estop`), not the user segment, stops a commanded hardware driver."""
    from bruce.shm import estop
    from bruce.shm.schemas import USER

    ns = f"hwe{os.getpid()}"
    summary = tmp_path / "summary.json"
    cmd_seg = Segment.create("command_joints", COMMAND_JOINTS, namespace=ns)
    user = Segment.create("user", USER, namespace=ns)  # held by someone (a teleop) that never e-stops
    proc = subprocess.Popen([sys.executable, "-m", "bruce.hw.process", "--robot", ns, "--emulated", "--no-hil",
                             "--duration", "5", "--summary-file", str(summary), "--skip-ramp"])
    try:
        joints = _attach("joints", JOINTS, ns, 60.0)
        rec, _, _ = joints.wait_newer(0, timeout=60.0)
        q0 = rec["q"].copy()
        t_end = time.monotonic() + 4.0
        latched = False
        while time.monotonic() < t_end:  # fresh commands all along: only the latch can stop the driver
            cmd_seg.write(COMMAND_JOINTS.record(mode=2, q_ref=q0, kp=np.full(10, 20.0), kd=np.full(10, 0.5)))
            if not latched and time.monotonic() > t_end - 3.0:
                estop.trigger(ns, "test", estop.Source.SCRIPT)
                latched = True
            time.sleep(0.002)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        cmd_seg.close(unlink=True)
        user.close(unlink=True)
        for n in os.listdir("/dev/shm"):
            if n.startswith(f"bruce.{ns}."):
                os.unlink(f"/dev/shm/{n}")
    out = json.loads(summary.read_text())
    assert out["final_state"] == "damped" and "stop" in out["reason"].lower(), out["reason"]


def test_a_segment_replaced_under_the_hardware_process_latches_damping_with_the_reason(tmp_path):
    """Attack (#19): a process of the same uid unlinks the hardware driver's ``joints`` segment and publishes its
    own under that name (the control stack would read the impostor's joint states). The driver's periodic
    Segment.verify (every 0.5 s) sees it and latches hardware damping, naming the segment."""
    import posix_ipc

    ns = f"hwr{os.getpid()}"
    summary = tmp_path / "summary.json"
    cmd_seg = Segment.create("command_joints", COMMAND_JOINTS, namespace=ns)
    proc = subprocess.Popen([sys.executable, "-m", "bruce.hw.process", "--robot", ns, "--emulated", "--no-hil",
                             "--duration", "4", "--summary-file", str(summary), "--skip-ramp"])
    impostor = None
    try:
        joints = _attach("joints", JOINTS, ns, 60.0)
        rec, seq, _ = joints.wait_newer(0, timeout=60.0)
        q0 = rec["q"].copy()
        replaced = False
        while proc.poll() is None:           # fresh PD commands all along: the damping is not the stale rule's
            cmd_seg.write(COMMAND_JOINTS.record(mode=2, q_ref=q0, kp=np.full(10, 20.0), kd=np.full(10, 0.5)))
            if not replaced and joints.read()[1] > seq + 500:
                posix_ipc.unlink_shared_memory(f"/bruce.{ns}.joints")
                impostor = Segment.create("joints", JOINTS, namespace=ns)
                impostor.write(JOINTS.zeros())
                replaced = True
            time.sleep(0.002)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        cmd_seg.close(unlink=True)
        if impostor is not None:
            impostor.close(unlink=True)
    assert replaced
    out = json.loads(summary.read_text())
    assert out["final_state"] == "damped" and out["reason"] == "segment joints replaced/removed", out["reason"]


def test_the_supervisors_damping_verdict_damps_the_hardware_driver(tmp_path):
    """Attack (#19): the supervisor's verdict (here: the low level's overrun, damping) reached the runners' gates but
    not the hardware driver process, which kept applying a fresh (late) command stream. Now it reads the verdict
    (``supervisor.damp``) and latches hardware damping with the supervisor's reason."""
    from bruce.shm.schemas import SCHEMAS

    ns = f"hwv{os.getpid()}"
    summary = tmp_path / "summary.json"
    cmd_seg = Segment.create("command_joints", COMMAND_JOINTS, namespace=ns)
    sup = Segment.create("supervisor", SCHEMAS["supervisor"], namespace=ns)
    sup.write(SCHEMAS["supervisor"].zeros())
    proc = subprocess.Popen([sys.executable, "-m", "bruce.hw.process", "--robot", ns, "--emulated", "--no-hil",
                             "--duration", "4", "--summary-file", str(summary), "--skip-ramp"])
    try:
        joints = _attach("joints", JOINTS, ns, 60.0)
        rec, seq, _ = joints.wait_newer(0, timeout=60.0)
        q0 = rec["q"].copy()
        sent = False
        while proc.poll() is None:           # fresh PD commands all along: the damping is not the stale rule's
            cmd_seg.write(COMMAND_JOINTS.record(mode=2, q_ref=q0, kp=np.full(10, 20.0), kd=np.full(10, 0.5)))
            if not sent and joints.read()[1] > seq + 500:
                r = SCHEMAS["supervisor"].zeros()
                r["n_proc"], r["stack_state"], r["damp"] = 1, 4, 1
                r["name"][0], r["fault_code"][0] = b"low_level", 3
                r["fault_text"][0] = b"overrun: 10 of 50 ticks late"
                sup.write(r)
                sent = True
            time.sleep(0.002)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        cmd_seg.close(unlink=True)
        sup.close(unlink=True)
    assert sent
    out = json.loads(summary.read_text())
    assert out["final_state"] == "damped" and out["reason"] == "supervisor: overrun: 10 of 50 ticks late", \
        out["reason"]
