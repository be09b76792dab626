"""The recorder (bruce.log.recorder): every write recorded or counted as a gap, schemas embedded, crash safety.

The segments are driven by a small writer subprocess (no robot stack): it writes each listed segment of the stack's
schemas at a given rate, setting ``tick`` = k on its k-th write (so write k has sequence 2k + 2), and prints how
many writes it made.
"""

from __future__ import annotations

import os
import signal
import json
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from bruce.shm.admin import reset
from bruce.shm.names import list_segments

WRITER = r"""
import sys, time
from bruce.shm import Segment
from bruce.shm.schemas import SCHEMAS
ns, hz, n, names = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(",")
segs = [Segment.create(x, SCHEMAS[x], namespace=ns) for x in names]
recs = [SCHEMAS[x].zeros() for x in names]  # schema defaults (e.g. identity rotations)
print("ready", flush=True)
if sys.stdin.readline().strip() != "go":
    sys.exit(1)
period = 1.0 / hz
nxt = time.monotonic()
for k in range(n):
    for s, r in zip(segs, recs):
        if "tick" in r.dtype.names:
            r["tick"] = k
        s.write(r)
    nxt += period
    now = time.monotonic()
    if nxt < now:
        nxt = now + period  # late: never write a burst to catch up
    time.sleep(nxt - now)
print("done", n, flush=True)
if sys.stdin.readline().strip() == "hold":  # keep the segments until told to go
    sys.stdin.readline()
for s in segs:
    s.close(unlink=True)
"""

CONTROL = ("sense", "joints", "state", "command_joints")


class Writer:
    """The writer subprocess: ``go()`` starts writing, ``wait()`` returns once all writes are done."""

    def __init__(self, ns: str, hz: float, n: int, names: tuple[str, ...] = CONTROL, hold: bool = False):
        self.names = names
        self.n = n
        self.hold = hold
        self.p = subprocess.Popen([sys.executable, "-c", WRITER, ns, repr(hz), str(n), ",".join(names)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.p.stdout.readline().strip() == "ready"

    def send(self, line: str) -> None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def go(self) -> None:
        self.send("go")

    def wait(self) -> None:
        assert self.p.stdout.readline().split() == ["done", str(self.n)]
        self.send("hold" if self.hold else "end")

    def release(self) -> None:
        if self.hold:
            self.send("end")
        self.p.wait(timeout=20)


def wait_attached(ns: str, readers: dict[str, int], timeout: float = 30.0) -> None:
    """Until at least ``readers[seg]`` readers (recorders) are blocked in wait_newer on each segment ``seg``."""
    from bruce.shm.admin import scan

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = {e.name: e.status for e in scan(ns)}
        if all(st.get(n) is not None and not st[n].orphaned and st[n].waiters >= k for n, k in readers.items()):
            return
        time.sleep(0.02)
    raise AssertionError(f"recorder not attached to {readers}")


def wait_stopped(pid: int, timeout: float = 10.0) -> None:
    """Until every thread of ``pid`` is stopped (SIGSTOP delivered)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        states = []
        for tid in os.listdir(f"/proc/{pid}/task"):
            try:
                states.append(open(f"/proc/{pid}/task/{tid}/stat").read().rsplit(")", 1)[1].split()[0])
            except OSError:
                pass
        if states and all(s in "tT" for s in states):
            return
        time.sleep(0.005)
    raise AssertionError(f"pid {pid} did not stop")


@pytest.fixture
def ns():
    name = f"rec{uuid.uuid4().hex[:8]}"
    yield name
    reset(name, everything=True, force=True)
    assert list_segments(name) == []


def check_file(path: str, stats: dict, writes: dict[str, int] | None = None) -> dict:
    """The file agrees with the recorder's stats; every record is the write its sequence number says."""
    from bruce.log.info import info
    from bruce.log.reader import read_log

    log = read_log(path)
    d = info(log)
    assert d["gaps"] == stats["gaps"]
    for name, s in stats["segments"].items():
        ch = log.channels[name]
        assert len(ch) == s["messages"] == d["segments"][name]["messages"]
        assert d["segments"][name]["gaps"] == s["gaps"]
        if "tick" in ch.schema.dtype.names and len(ch):
            np.testing.assert_array_equal(ch.records["tick"], ch.seq.astype(np.int64) // 2 - 1)
        dseq = np.diff(ch.seq.astype(np.int64))
        assert np.all((dseq >= 2) | (dseq < 0)) and np.sum(dseq < 0) == s["restarts"]  # < 0: segment re-created
        if writes is not None:
            # every write either recorded or counted as a gap (writes before the first recorded one excepted)
            assert s["messages"] + s["gaps"] == writes[name] - (s["first_seq"] // 2 - 1)
    return d


def test_full_rate_every_write_accounted(ns, tmp_path):
    """4 control segments at 500 Hz for 0.6 s: recorded + gaps == writes; the file says the same."""
    from bruce.log.recorder import start_recorder

    w = Writer(ns, 500.0, 300)
    path = str(tmp_path / "run.mcap")
    rec = start_recorder(ns, path)
    assert rec.ready_info["segments"] == sorted(CONTROL)
    w.go()
    w.wait()
    stats = rec.stop()
    w.release()
    assert set(stats["segments"]) == set(CONTROL)
    for name in CONTROL:
        s = stats["segments"][name]
        assert s["first_seq"] == 2  # attached before the first write: nothing missed at the start
        assert s["last_seq"] == 2 * 300
    d = check_file(path, stats, {n: 300 for n in CONTROL})
    assert d["truncated"] is False and d["recorder"]["messages"] == stats["messages"]
    print("gaps at 500 Hz:", stats["gaps"], "of", 4 * 300, "writes; priority", stats["priority"])


def test_mcap_reader_and_embedded_schema(ns, tmp_path):
    """The mcap package reads the file through its index; each schema carries dtype, hash and units."""
    from mcap.reader import make_reader

    from bruce.log.format import MESSAGE_ENCODING, SCHEMA_ENCODING, parse_schema
    from bruce.shm import layout as L
    from bruce.log.recorder import start_recorder
    from bruce.shm.schemas import SCHEMAS

    w = Writer(ns, 200.0, 40, ("sense", "state"))
    path = str(tmp_path / "s.mcap")
    rec = start_recorder(ns, path, process=False, encoding="raw")  # the in-process variant, same file
    w.go()
    w.wait()
    stats = rec.stop()
    w.release()
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        assert summary.statistics.message_count == stats["messages"] > 0
        seen = set()
        for schema, channel, msg in r.iter_messages():
            info = parse_schema(schema.data)
            assert schema.encoding == SCHEMA_ENCODING and channel.message_encoding == MESSAGE_ENCODING
            assert channel.topic == f"/{ns}/{info.segment}"
            assert info.hash == L.dtype_hash(SCHEMAS[info.segment].dtype).hex()
            rec_ = np.frombuffer(msg.data, dtype=info.dtype)[0]
            assert rec_["tick"] == msg.sequence // 2 - 1
            seen.add(info.segment)
    assert seen == {"sense", "state"}
    info = parse_schema(summary.schemas[1].data)
    f = info.field("accel") or parse_schema(summary.schemas[2].data).field("accel")
    assert f.unit == "m/s^2" and f.shape == (3,)


@pytest.mark.parametrize("history,expect", [(0, (9, 1, 11)), (4, (6, 1, 14)), (64, (0, 0, 20))])
def test_gaps_counted_exactly_when_recorder_is_frozen(ns, tmp_path, history, expect):
    """SIGSTOP the recorder, let the writer write 10 records, SIGCONT: without a history ring exactly 9 writes are
    missed (one gap event: the recorder copies the latest); a ring of 4 gives back the last 3 before the latest;
    the stack's ring (64) gives back every record (#19: a late recorder catches up)."""
    from bruce.shm import Segment
    from bruce.log.recorder import start_recorder
    from bruce.shm.schemas import SENSE

    seg = Segment.create("sense", SENSE, namespace=ns, history=history)
    path = str(tmp_path / "g.mcap")
    rec = start_recorder(ns, path, segments=["sense"])
    r = SENSE.zeros()

    def write(k: int) -> None:
        r["tick"] = k
        seg.write(r)

    try:
        for k in range(5):
            write(k)
            time.sleep(0.05)
        time.sleep(0.2)  # the recorder has copied write 4 and waits again
        wait_attached(ns, {"sense": 1})
        os.kill(rec.pid, signal.SIGSTOP)
        wait_stopped(rec.pid)
        for k in range(5, 15):
            write(k)
        os.kill(rec.pid, signal.SIGCONT)
        time.sleep(0.3)
        for k in range(15, 20):
            write(k)
            time.sleep(0.05)
        time.sleep(0.2)
        stats = rec.stop()
    finally:
        seg.close(unlink=True)
    s = stats["segments"]["sense"]
    assert (s["gaps"], s["gap_events"], s["messages"]) == expect
    d = check_file(path, stats, {"sense": 20})
    assert d["segments"]["sense"]["gap_events"] == expect[1]


def test_sigkill_leaves_a_readable_file(ns, tmp_path):
    """A recorder killed with SIGKILL mid-run: mcap's own stream reader yields every message of the completed
    chunks (then reports the cut); bruce's reader flags the file as truncated."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    from bruce.log.reader import read_log
    from bruce.log.recorder import start_recorder

    w = Writer(ns, 500.0, 600, ("sense", "joints"))
    path = str(tmp_path / "k.mcap")
    rec = start_recorder(ns, path, flush_interval=0.2, encoding="raw")
    w.go()
    time.sleep(0.8)
    rec.kill()
    w.wait()
    w.release()
    seqs: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        with pytest.raises(EndOfFile):  # no footer: the reader says where the file ends
            for _schema, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                seqs.setdefault(channel.topic.rsplit("/", 1)[1], []).append(msg.sequence)
    assert set(seqs) == {"sense", "joints"}
    assert all(len(v) >= 50 for v in seqs.values())  # at least the chunks flushed every 0.2 s
    assert all(v[0] == 2 for v in seqs.values())
    log = read_log(path)
    assert log.truncated
    assert {k: len(c) for k, c in log.channels.items()} == {k: len(v) for k, v in seqs.items()}
    assert sum(len(v) for v in seqs.values()) < 2 * 600  # the end of the run is missing indeed
    # bruce log repair: a complete file with the same messages, which mcap's seeking reader opens
    from mcap.reader import make_reader

    from bruce.log.repair import repair

    fixed = str(tmp_path / "fixed.mcap")
    d = repair(path, fixed)
    assert d["messages"] == sum(len(v) for v in seqs.values()) and not d["complete_input"]
    with open(fixed, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == d["messages"]
    log2 = read_log(fixed)
    assert not log2.truncated
    for k, c in log.channels.items():
        np.testing.assert_array_equal(log2.channels[k].seq, c.seq)
        assert log2.channels[k].records.tobytes() == c.records.tobytes()


def test_late_segments_restarts_and_filter(ns, tmp_path):
    """Segments created after the recorder started are picked up; a re-created segment counts as a restart
    (not a gap); --segments keeps only the named ones."""
    from bruce.log.recorder import start_recorder

    path = str(tmp_path / "late.mcap")
    only = str(tmp_path / "only.mcap")
    rec = start_recorder(ns, path)  # empty namespace: ready at once, waits for segments
    rec2 = start_recorder(ns, only, segments=["joints"], wait=False)
    for _ in range(2):
        w = Writer(ns, 100.0, 20, ("sense", "joints"))
        wait_attached(ns, {"sense": 1, "joints": 2})  # both recorders wait on the new segments
        w.go()
        w.wait()
        time.sleep(0.1)
        w.release()
    assert rec2.wait_ready(5.0)
    stats = rec.stop()
    stats2 = rec2.stop()
    for name in ("sense", "joints"):
        s = stats["segments"][name]
        assert (s["messages"], s["gaps"], s["restarts"]) == (40, 0, 1)
    assert set(stats2["segments"]) == {"joints"}
    d = check_file(path, stats)
    assert d["segments"]["sense"]["restarts"] == 1


def test_gap_arithmetic_from_sequence_numbers():
    """Reader side: +2 per write; a jump of 2k+2 = k missed writes; a decrease = restart; mod 2**32 wrap."""
    from bruce.log.format import SEQ_MOD
    from bruce.log.reader import Channel

    def gaps(seq):
        ch = Channel("t", "s", None, np.zeros(len(seq)), np.array(seq, dtype=np.uint64) % SEQ_MOD, None, None)
        return ch.gaps()

    assert gaps([2, 4, 6]) == (0, 0, 0)
    assert gaps([2, 4, 12, 14, 20]) == (3 + 2, 2, 0)
    assert gaps([10, 12, 2, 4]) == (0, 0, 1)
    assert gaps([SEQ_MOD - 4, SEQ_MOD - 2, SEQ_MOD, SEQ_MOD + 6]) == (2, 1, 0)  # across the 32-bit wrap
    assert gaps([8]) == (0, 0, 0)


def test_recorder_stops_when_its_parent_dies(ns, tmp_path):
    """A process that started a recorder is SIGKILLed: the recorder notices, finishes the file and exits."""
    from mcap.reader import make_reader

    from bruce.shm.proc import is_alive

    path = str(tmp_path / "orphan.mcap")
    code = ("import sys, time\nfrom bruce.log.recorder import start_recorder\n"
            f"h = start_recorder({ns!r}, {path!r})\nprint(h.pid, flush=True)\ntime.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    rec_pid = int(parent.stdout.readline())
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 10
    while is_alive(rec_pid, 0) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not is_alive(rec_pid, 0)
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None  # closed cleanly, not cut


def test_ad_hoc_dtype_segment_is_recorded_without_units(ns, tmp_path):
    """A segment of a dtype that is no registered schema is still recorded and decodable (no units)."""
    from bruce.log.reader import read_log
    from bruce.shm import Segment
    from bruce.log.recorder import start_recorder

    dt = np.dtype([("k", "<i8"), ("v", "<f4", (2, 3))], align=True)
    seg = Segment.create("custom", dt, namespace=ns)
    try:
        rec = start_recorder(ns, str(tmp_path / "c.mcap"), process=False)
        r = np.zeros((), dt)
        for k in range(1, 6):
            r["k"] = k
            r["v"] = k / 2
            seg.write(r)
            time.sleep(0.02)
        time.sleep(0.1)
        stats = rec.stop()
    finally:
        seg.close(unlink=True)
    ch = read_log(str(tmp_path / "c.mcap")).channel("custom")
    assert stats["segments"]["custom"]["messages"] == len(ch) == 5
    np.testing.assert_array_equal(ch.records["k"], np.arange(1, 6))
    assert ch.records["v"].shape == (5, 2, 3) and ch.records["v"][4, 1, 2] == 2.5
    assert ch.schema.dtype == dt and ch.schema.field("v").unit == ""


def test_recorder_failing_mid_run_is_reported_and_the_summary_kept(ns, tmp_path):
    """Attack: the disk fills up mid-run (here: RLIMIT_FSIZE of 64 kB on the recorder process). The recorder stops
    recording, is seen as failed while the stack still runs (failure()), its summary is still returned, and the
    file written before the failure reads back."""
    import textwrap

    from bruce.log.reader import read_log

    path = tmp_path / "full.mcap"
    code = textwrap.dedent(f"""
        import json, resource, time
        from bruce.shm import Segment
        from bruce.log.recorder import start_recorder
        from bruce.shm.schemas import STATE
        seg = Segment.create("state", STATE, namespace={ns!r})
        resource.setrlimit(resource.RLIMIT_FSIZE, (64_000, 64_000))  # inherited by the recorder child
        rec = start_recorder({ns!r}, {str(path)!r}, compression="none", flush_interval=0.05, encoding="raw")
        r = STATE.zeros()
        failure = None
        for k in range(4000):  # 1.3 kB records: the limit is reached after ~50
            r["tick"] = k
            seg.write(r)
            time.sleep(0.001)
            if k % 50 == 0 and rec.failure() is not None:
                failure = rec.failure()
                break
        stats = rec.stop()
        seg.close(unlink=True)
        print(json.dumps({{"failure": failure, "stats": stats}}))
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["failure"] and "File too large" in out["failure"], out
    assert "File too large" in out["stats"]["failed"] and out["stats"]["messages"] > 0
    log = read_log(str(path))
    assert log.truncated and len(log.channels["state"]) > 0


def test_arm_segments_are_recorded_and_shown(ns, tmp_path, capsys):
    """Issue 25: the arms' state (``arms``, written by the arm driver) and the operator's ``arms_command`` (created
    and released as the supervisor does, then written as ``bruce shm set`` does) are recorded with their units, and
    ``bruce log info`` / ``export`` show them."""
    import csv

    from bruce.cli.main import main
    from bruce.log.reader import read_log
    from bruce.log.recorder import start_recorder
    from bruce.shm import Segment
    from bruce.shm.schemas import ARMS, ARMS_COMMAND, validate_update

    path = str(tmp_path / "arms.mcap")
    rec = start_recorder(ns, path, process=False)   # empty namespace: every segment created later is recorded
    cmd = Segment.create("arms_command", ARMS_COMMAND, namespace=ns, unlink_on_exit=False)
    cmd.write(ARMS_COMMAND.record(active=0))
    cmd.close(unlink=False)                          # released, as the supervisor leaves it
    arms = Segment.create("arms", ARMS, namespace=ns)
    try:
        wait_attached(ns, {"arms": 1})
        stats = rec.recorder.stats["arms"]
        for k in range(20):
            arms.write(ARMS.record(tick=k, q=0.01 * k * np.arange(1, 7), q_goal=np.full(6, 0.1), torque_on=1))
            deadline = time.monotonic() + 30       # paced by the recorder (latest record only); a hang guard
            while stats.last_seq < arms.seq() and time.monotonic() < deadline:
                time.sleep(0.0002)
        w = Segment.create("arms_command", ARMS_COMMAND, namespace=ns, unlink_on_exit=False)
        w.write(validate_update(ARMS_COMMAND, {"active": 1, "r_elbow": 1.2}))
        w.close(unlink=False)
        deadline = time.monotonic() + 30
        while rec.recorder.stats["arms_command"].messages < 2 and time.monotonic() < deadline:
            time.sleep(0.005)
        summary = rec.stop()
    finally:
        arms.close(unlink=True)
    assert summary["segments"]["arms"]["messages"] == 20 and summary["segments"]["arms"]["gaps"] == 0
    log = read_log(path)
    ch = log.channels["arms"]
    np.testing.assert_array_equal(ch.records["q"][-1], 0.19 * np.arange(1, 7))
    assert ch.schema.field("q").unit == "rad" and ch.schema.field("tau").unit == "N m"
    c = log.channels["arms_command"].records
    assert len(c) == 2 and int(c["active"][-1]) == 1 and float(c["r_elbow"][-1]) == 1.2

    assert main(["log", "info", path, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["segments"]["arms"]["messages"] == 20 and d["segments"]["arms_command"]["messages"] == 2
    assert main(["log", "info", path]) == 0
    assert {"arms", "arms_command"} <= {ln.split()[0] for ln in capsys.readouterr().out.splitlines()[1:]}
    out = tmp_path / "csv"
    assert main(["log", "export", path, "--csv", str(out)]) == 0
    with open(out / "arms.csv") as f:
        rows = list(csv.reader(f))
    assert len(rows) == 21 and "q[5]" in rows[0] and "q_goal[0]" in rows[0]
    assert float(rows[-1][rows[0].index("q[5]")]) == pytest.approx(1.14)
    units = json.loads((out / "schemas.json").read_text())["arms_command"]["fields"]
    assert {f["name"]: f["unit"] for f in units}["l_elbow"] == "rad"
