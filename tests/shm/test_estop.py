"""The e-stop latch (bruce.shm.estop): any local tool latches it, the drivers' gate damps until a local reset."""

from __future__ import annotations

import os

import pytest

from bruce.shm import Segment, ShmError
from bruce.shm import estop
from bruce.shm.names import shm_path
from bruce.shm.schemas import SCHEMAS, SENSE
from bruce.enums import Source
from tests.shm.test_helpers import leftovers, ns  # noqa: F401 (fixture)


def test_trigger_and_release_need_a_live_stack_and_leave_nothing_otherwise(ns):
    for f in (estop.trigger, estop.release):
        with pytest.raises(ShmError, match="no running stack"):
            f(ns)
    assert leftovers(ns) == []


def test_gate_damps_the_driver_while_latched_until_reset(ns):
    from bruce.threads.loop import Gate

    live = Segment.create("sense", SENSE, namespace=ns)
    g = Gate(ns)
    try:
        assert g.apply({}) is False
        estop.trigger(ns, "test", Source.SCRIPT)
        g.estop._next_try = 0  # the gate's monitor found no latch before: look now (it does every 0.1 s)
        assert g.apply({}) is True and g.apply({"command_joints": SCHEMAS["command_joints"].zeros()}) is True
        rec = estop.read(ns)
        assert int(rec["latched"]) == 1 and int(rec["count"]) == 1 and rec["reason"] == b"test"
        estop.release(ns)
        assert g.apply({}) is False
    finally:
        g.close()
        live.close(unlink=True)


def test_an_unreadable_latch_counts_as_latched(ns):
    live = Segment.create("sense", SENSE, namespace=ns)
    estop.trigger(ns, "x", Source.CLI)
    estop.release(ns)
    os.chmod(shm_path(ns, "estop"), 0o666)  # tampered: refused as foreign
    m = estop.EstopMonitor(ns)
    assert m.active() and "unreadable" in m.reason
    m.close()
    live.close(unlink=True)
