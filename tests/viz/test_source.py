"""bruce.viz.source: where the viewers get records, without a viewer: the live blackboard (segments that appear,
are never written, or whose writer leaves) and a recording as a function of time (real segments, real MCAP file)."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.writer import Writer

from bruce.errors import UserError
from bruce.log import format as fmt
from bruce.shm import Segment, schemas
from bruce.viz.source import LiveSource, ReplaySource
from tests.shm.test_helpers import ns  # noqa: F401 (fixture)

MS = 1_000_000


def _state(k: int) -> np.ndarray:
    rec = np.zeros((), schemas.STATE.dtype)
    rec["t_ns"] = k * 2 * MS
    rec["p_wb"] = [0.01 * k, 0.0, 0.4]
    return rec


def test_live_source_shows_only_segments_with_data_and_reattaches_a_new_writer(ns):
    src = LiveSource(ns, ("state", "plan"), retry_s=0.0)
    assert src.poll() == {}                                        # nothing exists yet
    w = Segment.create("state", schemas.STATE, namespace=ns)
    assert src.poll() == {}                                        # attached, but never written
    w.write(_state(3))
    snap = src.poll()
    assert set(snap) == {"state"} and snap["state"]["p_wb"][0] == pytest.approx(0.03)
    assert src.seqs["state"] == 2
    w.close(unlink=True)                                           # the stack stops...
    src.poll()
    w2 = Segment.create("state", schemas.STATE, namespace=ns)      # ...and a new one starts
    w2.write(_state(7))
    assert src.poll()["state"]["p_wb"][0] == pytest.approx(0.07)
    src.close()
    w2.close(unlink=True)


def _recording(path, state_ks, plan_ks=()):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=fmt.PROFILE, library="test")
        s = fmt.register_channels(w, "raw", "t", "state", schemas.STATE.dtype, "state", schemas.STATE.version, {}, {})
        p = fmt.register_channels(w, "raw", "t", "plan", schemas.PLAN.dtype, "plan", schemas.PLAN.version, {}, {})
        for k in state_ks:
            w.add_message(s, k, _state(k).tobytes(), 0, 2 * (k + 1))   # publish_time 0: the records' t_ns counts
        for k in plan_ks:
            rec = np.zeros((), schemas.PLAN.dtype)
            rec["t_ns"] = k * 2 * MS
            w.add_message(p, k, rec.tobytes(), 0, 2 * (k + 1))
        w.finish()


def test_replay_gives_the_latest_record_at_or_before_t_on_the_records_clock(tmp_path):
    path = tmp_path / "r.mcap"
    _recording(path, range(5, 16), plan_ks=(10,))                 # state from 10 ms to 30 ms, one plan at 20 ms
    r = ReplaySource(str(path))
    assert r.t0_ns == 10 * MS and r.duration == pytest.approx(0.02)
    snap = r.at(0.0)
    assert set(snap) == {"state"} and snap["state"]["t_ns"] == 10 * MS
    assert r.at(0.0029)["state"]["t_ns"] == 12 * MS               # at or before
    snap = r.at(0.010)
    assert snap["state"]["t_ns"] == 20 * MS and snap["plan"]["t_ns"] == 20 * MS
    assert r.at(-5.0)["state"]["t_ns"] == 10 * MS and r.at(99.0)["state"]["t_ns"] == 30 * MS   # clamped
    assert not r.truncated


def test_a_recording_without_state_is_a_one_line_user_error(tmp_path):
    path = tmp_path / "r.mcap"
    _recording(path, (), plan_ks=(1, 2))                            # a state channel without records
    with pytest.raises(UserError) as e:
        ReplaySource(str(path))
    assert "no 'state' records to replay (segments: plan, state)" in str(e.value) and "\n" not in str(e.value)
