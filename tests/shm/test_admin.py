"""bruce.shm.admin: a namespace's entries as JSON, foreign files never removed, removing a missing name is quiet.

(scan's states and reset's rules for stale/closed/corrupt/live segments are asserted by
tests/shm/test_segment.py::test_scan_and_reset.)"""

from __future__ import annotations

import os

from bruce.shm import Segment
from bruce.shm.admin import remove, reset, scan
from bruce.shm.names import list_segments, shm_path
from tests.shm.test_helpers import DEMO_DTYPE, ns  # noqa: F401 (fixture)


def test_entries_as_json(ns):
    with Segment.create("live", DEMO_DTYPE, namespace=ns) as w:
        w.write({"counter": 1})
        with open(shm_path(ns, "junk"), "wb") as f:
            f.write(b"\0" * 300)
        os.chmod(shm_path(ns, "junk"), 0o600)
        got = {e.name: e.to_json() for e in scan(ns)}
    live, junk = got["live"], got["junk"]
    assert live["state"] == "live" and live["writer_pid"] == os.getpid() and live["seq"] == 2
    assert live["write_count"] == 1 and live["payload_bytes"] == DEMO_DTYPE.itemsize and live["age_ms"] >= 0
    assert live["rate_hz"] is None                                  # no window asked for
    assert junk["state"] == "corrupt" and junk["error"] and "seq" not in junk


def test_a_file_open_to_others_is_foreign_and_reset_removes_it_only_when_it_is_ours(ns):
    path = shm_path(ns, "squat")
    with open(path, "wb") as f:
        f.write(b"\0" * 300)
    os.chmod(path, 0o666)
    (e,) = scan(ns)
    assert e.state == "foreign" and e.foreign and e.error and e.to_json()["state"] == "foreign"
    # our own file (the tests' user made it): not live, so reset removes it; another user's would stay
    assert {x.name for x in reset(ns)} == {"squat"} and list_segments(ns) == []


def test_removing_a_missing_name_is_no_error(ns):
    remove(ns, "never_created")
    assert list_segments(ns) == [] and reset(ns) == []
