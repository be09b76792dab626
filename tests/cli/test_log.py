"""``bruce shm record`` and ``bruce log info|plot|export`` through the CLI, including every error path."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from bruce.shm.admin import reset
from bruce.shm.names import list_segments
from tests.log.test_recorder import Writer, wait_attached


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A recording made with ``bruce shm record --duration`` of sense + state written at 200 Hz."""
    ns = f"log{uuid.uuid4().hex[:8]}"
    path = str(tmp_path_factory.mktemp("log") / "r.mcap")
    try:
        w = Writer(ns, 200.0, 100, ("sense", "state"), hold=True)
        p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "shm", "record", "--robot", ns, path,
                              "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_attached(ns, {"sense": 1, "state": 1})
        w.go()
        w.wait()
        p.send_signal(signal.SIGTERM)  # (SIGINT: test_ctrl_c_finishes_the_file)
        out, err = p.communicate(timeout=30)
        w.release()
    finally:
        reset(ns, everything=True, force=True)
    assert p.returncode == 0, err
    assert list_segments(ns) == []
    return path, json.loads(out)


def test_record_cli_and_info_json(recording, cli):
    path, stats = recording
    assert set(stats["segments"]) == {"sense", "state"}
    r = cli("log", "info", path, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["gaps"] == stats["gaps"] and d["truncated"] is False
    assert d["messages"] == stats["messages"] == sum(s["messages"] for s in stats["segments"].values())
    for name in ("sense", "state"):
        s = d["segments"][name]
        assert s["messages"] == stats["segments"][name]["messages"] > 0
        assert s["messages"] + s["gaps"] == 100  # every write accounted for
        assert s["rate_hz"] > 0 and s["schema"] == name
    assert d["duration_s"] > 0 and d["namespace"] == stats["namespace"]
    r = cli("log", "info", path)
    assert r.returncode == 0 and "sense" in r.stdout and "gaps" in r.stdout


def test_plot_writes_png(recording, cli, tmp_path):
    path, _ = recording
    out = tmp_path / "p.png"
    r = cli("log", "plot", path, "--field", "state.p_wb", "--field", "sense.accel[2]", "-f", "state.tick",
            "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["series"] == ["state.p_wb[0]", "state.p_wb[1]", "state.p_wb[2]", "sense.accel[2]", "state.tick"]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_csv(recording, cli, tmp_path):
    path, stats = recording
    out = tmp_path / "csv"
    r = cli("log", "export", path, "--csv", str(out), "--json")
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader(open(out / "state.csv")))
    head, body = rows[0], rows[1:]
    assert head[:4] == ["log_ns", "seq", "stamp_ns", "tick"] and "R_wb[2][2]" in head
    assert len(body) == stats["segments"]["state"]["messages"]
    seq = np.array([int(b[1]) for b in body])
    tick = np.array([int(b[3]) for b in body])
    np.testing.assert_array_equal(tick, seq // 2 - 1)
    assert float(body[0][head.index("R_wb[0][0]")]) == 1.0  # the schema default (identity), as written
    sch = json.loads((out / "schemas.json").read_text())
    assert {f["name"]: f["unit"] for f in sch["sense"]["fields"]}["gyro"] == "rad/s"


def test_ctrl_c_finishes_the_file(tmp_path):
    """SIGINT (Ctrl-C) stops ``bruce shm record`` cleanly: exit 0, a complete MCAP (summary, footer)."""
    from mcap.reader import make_reader

    ns = f"log{uuid.uuid4().hex[:8]}"
    path = str(tmp_path / "c.mcap")
    w = Writer(ns, 100.0, 30, ("sense",))
    try:
        p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "shm", "record", "--robot", ns, path],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_attached(ns, {"sense": 1})
        w.go()
        w.wait()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
        w.release()
    finally:
        reset(ns, everything=True, force=True)
    assert p.returncode == 0, err
    assert "gaps" in out
    with open(path, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0


@pytest.mark.parametrize("args, text", [
    (("log", "info", "/nonexistent/x.mcap"), "no such file"),
    (("log", "info", "{notmcap}"), "not an MCAP file"),
    (("log", "info", "{dir}"), "is a directory"),
    (("log", "plot", "{rec}", "--field", "state.nope", "--out", "{dir}/x.png"), "unknown field state.nope"),
    (("log", "plot", "{rec}", "--field", "nope.x", "--out", "{dir}/x.png"), "no segment 'nope'"),
    (("log", "plot", "{rec}", "--field", "state.p_wb[3]", "--out", "{dir}/x.png"), "out of range"),
    (("log", "plot", "{rec}", "--field", "p_wb", "--out", "{dir}/x.png"), "bad field"),
    (("log", "plot", "{rec}", "--field", "state.p_wb", "--out", "/nonexistent/x.png"), "does not exist"),
    (("log", "export", "{rec}", "--csv", "{notmcap}"), "not a directory"),
    (("log", "export", "{rec}", "--csv", "{dir}/o", "--segments", "nope"), "no segment nope"),
    (("log", "repair", "{rec}", "--out", "{rec}"), "another path"),
    (("log", "repair", "{notmcap}", "--out", "{dir}/f.mcap"), "not an MCAP file"),
    (("shm", "record", "--robot", "x", "/nonexistent/x.mcap", "--duration", "0.1"), "does not exist"),
    (("shm", "record", "--robot", "x", "{dir}/x.mcap", "--segments", "a.b"), "bad segment name"),
])
def test_error_paths_exit_2_with_one_line(recording, cli, tmp_path, args, text):
    notmcap = tmp_path / "plain.txt"
    notmcap.write_text("hello\n")
    path, _ = recording
    subs = {"{notmcap}": str(notmcap), "{dir}": str(tmp_path), "{rec}": path}
    argv = []
    for a in args:
        for k, v in subs.items():
            a = a.replace(k, v)
        argv.append(a)
    r = cli(*argv)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1 and text in r.stderr, r.stderr


def test_truncated_file_info(tmp_path, recording, cli):
    """A file cut in the middle (as by SIGKILL) still gives info, flagged truncated."""
    path, stats = recording
    data = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 200])  # summary and footer gone, data chunks intact
    r = cli("log", "info", str(cut), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["truncated"] is True
    assert 0 < d["messages"] <= stats["messages"]


def test_mcap_without_bruce_channels_is_refused(cli, tmp_path):
    from mcap.writer import Writer as McapWriter

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    r = cli("log", "info", str(path))
    assert r.returncode == 2 and "not a bruce recording" in r.stderr


def test_corrupt_chunk_is_skipped_and_shows_as_gaps(tmp_path):
    """A damaged chunk fails its CRC: skipped and reported; its writes appear as gaps, the rest reads."""
    from mcap.reader import make_reader

    from bruce.log.info import info
    from bruce.log.reader import read_log
    from bruce.log.recorder import Recorder

    ns = f"log{uuid.uuid4().hex[:8]}"
    path = str(tmp_path / "small.mcap")
    try:
        w = Writer(ns, 200.0, 80, ("sense",))
        rec = Recorder(ns, path, chunk_size=2000).start()  # ~25 records per chunk
        assert rec.wait_ready(5.0)
        w.go()
        w.wait()
        w.release()
        time.sleep(0.05)
        stats = rec.stop()
    finally:
        reset(ns, everything=True, force=True)
    with open(path, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3 and read_log(path).corrupt_chunks == 0
    data = bytearray(open(path, "rb").read())
    c = chunks[1]
    mid = c.chunk_start_offset + c.chunk_length - 40  # inside the compressed records of the second chunk
    data[mid:mid + 8] = bytes(x ^ 0xFF for x in data[mid:mid + 8])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    d = info(read_log(str(bad)))
    assert d["corrupt_chunks"] == 1 and not d["truncated"]
    lost = stats["messages"] - d["messages"]
    assert lost > 0 and d["gaps"] == stats["gaps"] + lost  # the skipped writes show up as gaps


def test_stamp_axis_leaves_out_real_time_records_of_a_lockstep_run():
    """tick >= 0: simulated stamps; a tick == -1 record stamped with monotonic time (far outside) is left out of
    the stamp axis, one inside the simulated span (the initial record at t = 0) is kept."""
    from bruce.log.fields import Selection
    from bruce.log.format import parse_schema, schema_json
    from bruce.log.plot import stamp_mask
    from bruce.log.reader import Channel
    from bruce.shm.schemas import COMMAND_JOINTS

    info = parse_schema(schema_json("command_joints", COMMAND_JOINTS.dtype, "command_joints", 1))
    rec = np.zeros(5, COMMAND_JOINTS.dtype)
    rec["tick"] = [-1, 0, 1, 2, -1]
    t = np.array([0, 0, 2_000_000, 4_000_000, 3_834_589_586_437])
    ch = Channel("/x/command_joints", "command_joints", info, rec, np.arange(2, 12, 2, dtype=np.uint32), t, t)
    np.testing.assert_array_equal(stamp_mask(Selection("c", ch, "mode", ())), [True, True, True, True, False])
    rec["tick"] = -1  # a real-time run: every stamp on one clock, nothing left out
    assert stamp_mask(Selection("c", ch, "mode", ())).all()


def test_duration_stops_by_itself(cli, tmp_path):
    """--duration on an empty namespace: exits 0 on its own, a valid file with no message."""
    ns = f"log{uuid.uuid4().hex[:8]}"
    r = cli("shm", "record", "--robot", ns, str(tmp_path / "d.mcap"), "--duration", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["messages"] == 0 and d["segments"] == {} and d["duration_s"] >= 0.3
