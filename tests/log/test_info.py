"""bruce.log.info: the summary of a recording (rates from the median interval, gaps and restarts from sequence
numbers, duration from the recorder's clock) on a real MCAP file."""

from __future__ import annotations

import numpy as np
from mcap.writer import Writer

from bruce.log import format as fmt
from bruce.log.info import format_info, info
from bruce.log.reader import read_log
from bruce.shm.schemas import JOINTS, SENSE

MS = 1_000_000


def _write(path, sense_msgs, joints_msgs, finish_meta=True):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=fmt.PROFILE, library="test")
        w.add_metadata(fmt.META_RECORDER, {"namespace": "nsx"})
        s = fmt.register_channels(w, "raw", "nsx", "sense", SENSE.dtype, SENSE.name, SENSE.version, {}, {})
        j = fmt.register_channels(w, "raw", "nsx", "joints", JOINTS.dtype, JOINTS.name, JOINTS.version, {}, {})
        for cid, msgs, dt in ((s, sense_msgs, SENSE.dtype), (j, joints_msgs, JOINTS.dtype)):
            for seq, t_ns, log_ns in msgs:
                w.add_message(cid, log_ns, np.zeros((), dt).tobytes(), t_ns, seq)
        if finish_meta:
            w.add_metadata(fmt.META_STATS, {"json": '{"ok": 1}'})
        w.finish()


def test_rates_gaps_restarts_and_duration(tmp_path):
    # sense: 10 writes at 2 ms, the 5th and 6th missed (seq jumps by 6), then a final stamp on another clock
    seqs = [2, 4, 6, 8, 14, 16, 18, 20]
    sense = [(q, 2 * MS * k, 10_000 * MS + 4 * MS * k) for k, q in enumerate(seqs)]
    sense.append((22, 10**15, 10_000 * MS + 40 * MS))
    # joints: restarted (sequence back to 2) once
    joints = [(2, 0, 10_000 * MS), (4, 2 * MS, 10_002 * MS), (2, 4 * MS, 10_004 * MS), (4, 6 * MS, 10_100 * MS)]
    path = tmp_path / "r.mcap"
    _write(path, sense, joints)
    d = info(read_log(str(path)))
    s, j = d["segments"]["sense"], d["segments"]["joints"]
    assert s["messages"] == 9 and s["gaps"] == 2 and s["gap_events"] == 1 and s["restarts"] == 0
    assert s["rate_hz"] == 500.0            # the median interval: the stray final stamp does not count
    assert s["rate_hz_wall"] == 250.0
    assert (s["first_seq"], s["last_seq"]) == (2, 22)
    assert j["restarts"] == 1 and j["gaps"] == 0
    assert s["schema"] == SENSE.name and s["record_bytes"] == SENSE.dtype.itemsize
    assert d["namespace"] == "nsx" and d["messages"] == 13 and d["gaps"] == 2
    assert d["duration_s"] == 0.1           # recorder clock, over every channel
    assert d["recorder"] == {"ok": 1} and not d["truncated"]


def test_one_message_has_no_rate_and_the_table_says_so(tmp_path):
    path = tmp_path / "r.mcap"
    _write(path, [(2, 5, 10_000 * MS)], [], finish_meta=False)
    d = info(read_log(str(path)))
    s = d["segments"]["sense"]
    assert s["rate_hz"] is None and s["rate_hz_wall"] is None and s["gaps"] == 0
    assert d["segments"]["joints"]["messages"] == 0 and d["segments"]["joints"]["first_seq"] is None
    assert d["recorder"] is None and d["duration_s"] == 0.0
    text = format_info(d).splitlines()
    assert text[0].startswith(f"{path}: namespace nsx, 0.00 s, 1 messages, 0 gaps")
    assert text[1].split() == ["SEGMENT", "SCHEMA", "MSGS", "RATE_HZ", "WALL_HZ", "GAPS", "RESTARTS"]
    row = {ln.split()[0]: ln.split() for ln in text[2:]}
    assert row["sense"] == ["sense", SENSE.name, f"v{SENSE.version}", "1", "-", "-", "0", "0"]


def test_format_info_flags_a_truncated_file():
    d = {"file": "f.mcap", "namespace": None, "duration_s": 1.0, "messages": 0, "gaps": 0, "chunks": 1,
         "truncated": True, "corrupt_chunks": 2, "segments": {}}
    first = format_info(d).splitlines()[0]
    assert "namespace ?" in first and "TRUNCATED" in first and "2 CORRUPT chunks skipped" in first
