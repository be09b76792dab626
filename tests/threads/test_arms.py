"""The arms process's loop (bruce.threads.arms): its damping verdict for the arms' safe state is the supervisor's
latched ``damp`` or the e-stop latch, read through real blackboard segments (the component's reaction to it is in
tests/hw/test_arm_process.py)."""

from __future__ import annotations

import os
import time

from bruce.shm import Segment, estop
from bruce.shm.estop import EstopMonitor
from bruce.shm.schemas import SCHEMAS
from bruce.threads.arms import _verdict


def test_the_arms_verdict_is_the_supervisors_damp_or_the_estop_latch():
    ns = f"armv{os.getpid()}"
    schema = SCHEMAS["supervisor"]
    sup = Segment.create("supervisor", schema, namespace=ns)      # a live writer: the namespace has a "stack"
    latch = EstopMonitor(ns)
    ins: dict[str, Segment] = {}
    try:
        assert not _verdict(ins, latch)                           # no supervisor attached, no latch
        ins["supervisor"] = Segment.attach("supervisor", schema, namespace=ns)
        assert not _verdict(ins, latch)                           # nothing written yet
        rec = schema.zeros()
        sup.write(rec)
        assert not _verdict(ins, latch)
        rec["damp"] = 1
        sup.write(rec)
        assert _verdict(ins, latch)
        rec["damp"] = 0
        sup.write(rec)
        assert not _verdict(ins, latch)
        estop.trigger(ns, "test")
        t_end = time.monotonic() + 10.0                           # hang guard: the monitor looks again every 0.1 s
        while not _verdict(ins, latch) and time.monotonic() < t_end:
            time.sleep(0.02)
        assert _verdict(ins, latch)
    finally:
        latch.close()
        for s in ins.values():
            s.close()
        sup.close(unlink=True)
        for n in os.listdir("/dev/shm"):
            if f".{ns}." in n:
                os.unlink(os.path.join("/dev/shm", n))
    assert not [n for n in os.listdir("/dev/shm") if f".{ns}." in n]
