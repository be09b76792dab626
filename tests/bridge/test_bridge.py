"""Zenoh bridge over loopback with two sessions (bridge + receiver/sender): a 500 Hz ``state`` without sequence
gaps, schema mismatch reported at the receiver, remote commands rejected / validated / timed out, remote CLI views.

Every test uses its own namespace and free loopback port; sessions are peers with explicit listen/connect
endpoints and multicast scouting off (bruce.bridge.session), so parallel runs do not see each other.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from itertools import count

import numpy as np
import pytest

from bruce.bridge.bridge import BridgeOptions, ZenohBridge, fifo_permitted
from bruce.bridge.commands import CommandSender
from bruce.bridge.remote import RemoteRobot
from bruce.bridge.session import SessionSpec
from bruce.enums import Source
from bruce.errors import UserError
from bruce.shm import SchemaMismatch, Segment
from bruce.shm.names import list_segments
from bruce.shm.schemas import STATE, USER

pytest.importorskip("zenoh")

_N = count()
WRITER = r"""
import sys, time
from bruce.shm import Segment
from bruce.shm.schemas import STATE
ns, dur = sys.argv[1], float(sys.argv[2])
import select
w = Segment.create("state", STATE, namespace=ns)
print("ready", flush=True)
rec = STATE.zeros()
rec["tick"] = -1
while not select.select([sys.stdin], [], [], 0.05)[0]:  # warm-up records (tick -1) at 20 Hz until "go"
    w.write(rec)
sys.stdin.readline()
nxt = time.monotonic(); t_end = nxt + dur; n = 0
while time.monotonic() < t_end:
    rec["tick"] = n; w.write(rec); n += 1; nxt += 0.002
    now = time.monotonic()
    if nxt < now:  # late: skip the tick, never write a burst (as a control loop does)
        nxt = now + 0.002
    time.sleep(nxt - now)
print(n, flush=True)
w.close(unlink=True)
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ns():
    name = f"tbr{os.getpid()}x{next(_N)}"
    yield name
    left = list_segments(name)
    for seg in left:  # clean up before failing, so nothing stays in /dev/shm
        try:
            os.unlink(f"/dev/shm/bruce.{name}.{seg}")
        except FileNotFoundError:
            pass
    assert not left, f"left in /dev/shm: {left}"


def bridge(ns: str, port: int, **kw) -> ZenohBridge:
    """An in-process bridge listening on loopback ``port`` (start it with ``with``)."""
    return ZenohBridge(BridgeOptions(ns, session=SessionSpec("peer", (f"tcp/127.0.0.1:{port}",), ()), **kw))


def wait_ready_line(stream) -> None:
    """Read ``stream`` (the bridge's stderr with --json) until its "ready" line."""
    lines = []
    for line in stream:
        if line.strip() == "ready":
            return
        lines.append(line)
    raise AssertionError(f"bridge did not start: {''.join(lines)}")


def wait_for(cond, timeout: float = 10.0, what: str = "condition"):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


# --------------------------------------------------------------------------------------- telemetry
def test_state_500hz_arrives_without_sequence_gaps(ns):
    """Writer process at 500 Hz for 4 s -> bridge process (`bruce bridge zenoh`) -> this process's session.

    Every record the bridge published must arrive, in order, as the record it was (no gap between the sessions);
    every sequence gap at the receiver must be a record the bridge reports it missed at the blackboard (with
    SCHED_FIFO permitted its segment thread runs at priority 1, which makes that rare under load).
    `bruce bench bridge` measures the 10 s figure (case state_gaps_rt).
    """
    port = free_port()
    rt = fifo_permitted(1)
    wp = subprocess.Popen([sys.executable, "-c", WRITER, ns, "4"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          text=True)
    cmd = [sys.executable, "-m", "bruce.cli.main", "bridge", "zenoh", "--robot", ns, "--segments", "state",
           "--listen", f"tcp/127.0.0.1:{port}", "--json"] + (["--rt-priority", "1"] if rt else [])
    bp = None
    try:
        assert wp.stdout.readline().strip() == "ready"
        bp = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_ready_line(bp.stderr)  # with --json, "ready" goes to stderr: stdout is only the JSON
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            sub = rr.subscribe("state", STATE)
            wait_for(lambda: sub.stats()["received"] >= 2, 20, "warm-up samples (subscription in place)")
            wp.stdin.write("go\n")
            wp.stdin.flush()
            written = int(wp.stdout.readline())
            assert wp.wait(timeout=20) == 0
            wait_for(lambda: int(sub.latest().record["tick"]) == written - 1, 10, "the last record")
            st = sub.stats()
            recs = []
            while True:
                try:
                    recs.append(sub.get(timeout=0.01))
                except TimeoutError:
                    break
        bp.terminate()
        out, err = bp.communicate(timeout=20)
        bp = None
        bst = json.loads(out)["segments"]["state"]  # stdout is pure JSON
    finally:
        for p in (wp, bp):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert written > 1000
    assert st["out_of_order"] == 0 and st["mismatched"] == 0 and st["malformed"] == 0 and st["overflow"] == 0
    assert st["gaps"] <= bst["missed"], (st, bst)  # every gap is a record the bridge missed: none lost in Zenoh
    assert st["received"] == len(recs) and st["received"] <= bst["published"]
    seqs = np.array([r.seq for r in recs])
    ticks = np.array([int(r.record["tick"]) for r in recs])
    assert np.all(np.diff(seqs) > 0)
    run = ticks >= 0
    assert np.array_equal(ticks[run], np.sort(ticks[run])) and ticks[run][-1] == written - 1
    assert written - run.sum() <= bst["missed"], (written, run.sum(), bst)  # the 500 Hz run: all but missed
    # the bridge reads a latest-value blackboard: a record it misses (not scheduled for a whole 2 ms period, e.g.
    # host steal on this VM, even at SCHED_FIFO) cannot be recovered, only reported; that stays rare
    assert st["gaps"] <= written // (20 if rt else 4), st  # normal scheduling at load ~10: ~8 % measured


def test_decimated_rate_and_current_record_query(ns):
    port = free_port()
    w = Segment.create("state", STATE, namespace=ns)
    try:
        w.write(STATE.record(tick=41))
        with bridge(ns, port, segments=("state",), rate_hz=20.0) as b:
            with RemoteRobot(f"tcp/127.0.0.1:{port}") as rr:  # robot=None: whichever bridge answers
                got = rr.get("state", STATE)
                assert got.record["tick"] == 41 and got.seq == 2 and rr.robot == ns
                sub = rr.subscribe("state", STATE)
                t_end = time.monotonic() + 1.0
                i = 0
                while time.monotonic() < t_end:
                    i += 1
                    w.write(STATE.record(tick=100 + i))
                    time.sleep(0.002)
                wait_for(lambda: b.stats()["segments"]["state"]["published"] >= 3, 5, "decimated samples")
                sch = rr.schema("state")
                assert sch.rate_hz == 20.0
                n = sub.stats()["received"]
                assert 0 < n < i / 2  # decimated: far fewer samples than records written
                assert b.stats()["segments"]["state"]["missed"] == 0  # skipping on purpose is not a miss
    finally:
        w.close(unlink=True)


def test_schema_mismatch_is_reported_at_the_receiver(ns):
    port = free_port()
    other = np.dtype([("tick", "<i8"), ("t_ns", "<i8"), ("p_wb", "<f8", (3,))])  # an older/other `state`
    w = Segment.create("state", other, namespace=ns)
    try:
        w.write(np.zeros((), other))
        with bridge(ns, port, segments=("state",)):
            with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
                with pytest.raises(SchemaMismatch, match=f"expected 'state' v{STATE.version}"):
                    rr.subscribe("state", expected=STATE)
                with pytest.raises(SchemaMismatch):
                    rr.get("state", expected=STATE)
                assert rr.get("state").record.dtype == other  # without an expectation: taken as published
    finally:
        w.close(unlink=True)


def test_schema_change_while_subscribed_is_reported_per_sample(ns):
    port = free_port()
    w = Segment.create("state", STATE, namespace=ns)
    try:
        w.write(STATE.zeros())
        with bridge(ns, port, segments=("state",)):
            with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
                sub = rr.subscribe("state", expected=STATE)

                def received() -> int:
                    w.write(STATE.record(tick=1))  # until the subscription has reached the bridge
                    return sub.stats()["received"]

                wait_for(received, 10, "a state sample")
                w.close(unlink=True)  # the robot's `state` is replaced by one of another schema
                other = np.dtype([("tick", "<i8"), ("x", "<f4")])
                w = Segment.create("state", other, namespace=ns)

                def mismatched() -> int:
                    w.write(np.zeros((), other))
                    return sub.stats()["mismatched"]

                wait_for(mismatched, 10, "a mismatched sample")
                st = sub.stats()
                assert "changed schema" in st["errors"][-1]
                n = st["received"]
                w.write(np.zeros((), other))
                time.sleep(0.2)
                assert sub.stats()["received"] == n  # samples of the other schema are never delivered
    finally:
        w.close(unlink=True)


# --------------------------------------------------------------------------------------- commands
def user_record(ns: str):
    try:
        seg = Segment.attach("user", USER, namespace=ns)
    except Exception:  # noqa: BLE001 - not created
        return None, 0
    try:
        rec, seq, _t = seg.read()
        return rec, seq
    finally:
        seg.close()


def sender_for(rr: RemoteRobot, ns: str) -> CommandSender:
    s = CommandSender(rr.session, ns)
    assert s.wait_ready(20)  # the bridge's command subscriber is known here
    return s


def test_commands_rejected_without_allow_commands(ns):
    port = free_port()
    with bridge(ns, port, segments=("state",)) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            with pytest.raises(UserError, match="disabled"):
                s.send({"mode": "stand", "walk": 1, "vx": 0.2}, wait=10)
            s.close()
        assert b.stats()["commands"]["rejected"] == 1 and b.stats()["commands"]["accepted"] == 0
    assert user_record(ns) == (None, 0)  # nothing written (not even created)


def test_commands_validated_with_allow_commands(ns):
    port = free_port()
    with bridge(ns, port, segments=("user",), allow_commands=True, deadline_s=2.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            ack = s.send({"mode": "stand", "walk": 1, "vx": 0.2}, wait=10)
            rec, seq = user_record(ns)
            assert ack["accepted"] and ack["user_seq"] == seq and seq > 0
            assert rec["vx"] == 0.2 and rec["walk"] == 1 and rec["source"] == int(Source.BRIDGE)
            bad = [({"vx": float("nan")}, "finite"), ({"vx": 2.0}, "out of range"),
                   ({"yaw_rate": float("inf")}, "finite"), ({"source": 1}, "not operator-settable"),
                   ({"mode": "run"}, "not one of")]
            for fields, match in bad:
                with pytest.raises(UserError, match=match):
                    s.send(fields, wait=10)
                assert user_record(ns)[1] == seq  # nothing written
            with pytest.raises(UserError, match="old"):
                s.send({"vx": 0.1}, wait=10, t_wall_ns=time.time_ns() - 5_000_000_000)
            assert user_record(ns)[1] == seq
            got = rr.get("user", USER)  # the bridge also publishes the segment it writes
            assert got.seq == seq and got.record["vx"] == 0.2
            s.close()
        assert b.stats()["commands"]["accepted"] == 1 and b.stats()["commands"]["rejected"] == 6
    rec, _ = user_record(ns)
    assert rec["vx"] == 0 and rec["walk"] == 0  # the bridge stopped with a command in force: zero velocity
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def test_commands_time_out_when_the_sender_stops(ns):
    port = free_port()
    with bridge(ns, port, segments=(), allow_commands=True, deadline_s=1.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            ack = None
            for _ in range(3):  # a teleop: a few commands, then it goes silent
                ack = s.send({"mode": "stand", "walk": 1, "vx": 0.25, "yaw_rate": 0.4, "dz_com": -0.02}, wait=10)
            rec, seq = user_record(ns)
            assert seq == ack["user_seq"] and rec["vx"] == 0.25 and rec["walk"] == 1

            def zeroed():
                r, q = user_record(ns)
                return q > seq and r

            rec = wait_for(zeroed, 15, "the time-out record")
            assert (rec["vx"], rec["vy"], rec["yaw_rate"], rec["walk"]) == (0, 0, 0, 0)
            assert rec["mode"] == 1 and rec["dz_com"] == -0.02 and rec["source"] == int(Source.BRIDGE)
            wait_for(lambda: any(a.get("event") == "timeout" for a in s.acks()), 10, "the time-out notice")
            assert b.stats()["commands"]["timeouts"] == 1 and not b.stats()["commands"]["active"]
            s.close()
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def test_allow_commands_refused_while_another_process_writes_user(ns):
    w = Segment.create("user", USER, namespace=ns)
    try:
        with pytest.raises(UserError, match="writer of `user`"):
            bridge(ns, free_port(), segments=(), allow_commands=True).start()
    finally:
        w.close(unlink=True)


# --------------------------------------------------------------------------------------- CLI
def test_cli_remote_views_and_send(ns, cli):
    port = free_port()
    ep = f"127.0.0.1:{port}"
    w = Segment.create("state", STATE, namespace=ns)
    bp = None
    try:
        w.write(STATE.record(tick=5, p_wb=[0.1, 0.2, 0.3]))
        bp = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "bridge", "zenoh", "--robot", ns,
                               "--segments", "state", "--listen", f"tcp/{ep}"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
        assert bp.stdout.readline().strip() == "ready"
        r = cli("shm", "ls", "--remote", ep, "--json", timeout=60)
        assert r.returncode == 0, r.stderr
        doc = json.loads(r.stdout)
        assert doc["namespace"] == ns and doc["bridge"]["commands"]["enabled"] is False
        assert [(e["name"], e["published"]) for e in doc["segments"]] == [("state", True)]
        r = cli("shm", "show", "state", "--remote", ep, "-f", "p_wb", "--json", timeout=60)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["record"] == {"p_wb": [0.1, 0.2, 0.3]}
        r = cli("shm", "show", "state", "--remote", ep, "-f", "tick", timeout=60)
        assert r.returncode == 0 and "tick = 5" in r.stdout, r.stdout + r.stderr
        r = cli("shm", "watch", "state", "--remote", ep, "-f", "tick", "--count", "2", "--hz", "5", timeout=60)
        assert r.returncode == 0 and r.stdout.count("tick = 5") == 2, r.stdout + r.stderr
        r = cli("bridge", "send", "--remote", ep, "vx=0.1", timeout=60)
        assert r.returncode == 2 and "disabled" in r.stderr and len(r.stderr.strip().splitlines()) == 1
        r = cli("shm", "show", "nosuch", "--remote", ep, timeout=60)
        assert r.returncode == 2 and "nosuch" in r.stderr
    finally:
        if bp is not None:
            bp.terminate()
            bp.communicate(timeout=20)
        w.close(unlink=True)
    r = cli("shm", "ls", "--remote", ep, timeout=60)  # nobody listens there any more
    assert r.returncode == 2 and "cannot open the Zenoh session" in r.stderr, r.stderr


def test_cli_bridge_rejects_bad_options(cli):
    r = cli("bridge", "zenoh", "--rate", "0", timeout=60)
    assert r.returncode == 2 and "rate" in r.stderr
    r = cli("bridge", "zenoh", "--mode", "client", "--robot", "x", timeout=60)
    assert r.returncode == 2 and "--connect" in r.stderr
    r = cli("bridge", "zenoh", "--listen", "nohost", "--robot", "x", timeout=60)
    assert r.returncode == 2 and "endpoint" in r.stderr


def test_remote_record_writes_a_bruce_log(ns, cli, tmp_path):
    from bruce.log.reader import read_log

    port = free_port()
    ep = f"127.0.0.1:{port}"
    path = tmp_path / "remote.mcap"
    w = Segment.create("state", STATE, namespace=ns)
    rp = None
    try:
        w.write(STATE.record(tick=0))
        with bridge(ns, port, segments=("state", "user")) as b:
            rp = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "shm", "record", str(path), "--remote",
                                   ep, "--duration", "3", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True)
            # write until the recorder's subscription shows up at the bridge (samples then reach it), then 200 more
            wait_for(lambda: b.stats()["segments"]["state"]["published"] > 0 and rp.poll() is None, 20, "bridge")
            t_end = time.monotonic() + 20
            n = 0
            while time.monotonic() < t_end and rp.poll() is None:
                n += 1
                w.write(STATE.record(tick=n, p_wb=[n, 0, 0]))
                time.sleep(0.005)
            out, err = rp.communicate(timeout=30)
            rp = None
    finally:
        if rp is not None:
            rp.kill()
            rp.wait()
        w.close(unlink=True)
    summary = json.loads(out.splitlines()[-1])
    assert list(summary["segments"]) == ["state"], summary  # user is not on the blackboard: not recorded
    log = read_log(str(path))
    ch = log.channel("state")
    assert len(ch) == summary["segments"]["state"]["messages"] > 50, (len(ch), err)
    assert ch.schema.schema == "state" and ch.schema.dtype == STATE.dtype
    ticks = ch.records["tick"]
    assert np.all(np.diff(ticks) >= 1) and np.array_equal(ch.records["p_wb"][:, 0], ticks)
    assert ch.gaps()[0] == summary["segments"]["state"]["gaps"]
    assert log.metadata["bruce.recorder"]["source"] == f"zenoh {ep}"
    # the protobuf channel holds the same records, byte for byte
    from mcap.reader import make_reader

    from bruce.log import pbenc
    from bruce.shm import layout as L

    with open(path, "rb") as f:
        pb = [pbenc.decode_record(m.data, L.dtype_from_text(c.metadata["dtype"]))
              for _s, c, m in make_reader(f).iter_messages(topics=[f"/{ns}/state/pb"])]
    assert pb == [r.tobytes() for r in ch.records]


def test_launch_argv_ready_fd_and_clean_sigterm(ns):
    from bruce.bridge.launch import bridge_argv

    port = free_port()
    argv = bridge_argv(ns, segments=["state"], rate_hz=50, listen=[f"tcp/127.0.0.1:{port}"], deadline_s=0.3)
    assert "--allow-commands" not in argv  # commands stay off unless asked for
    rfd, wfd = os.pipe()
    p = subprocess.Popen([*argv, "--ready-fd", str(wfd), "--json"], pass_fds=(wfd,), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    os.close(wfd)
    try:
        with os.fdopen(rfd, "rb") as r:
            assert r.readline().strip() == b"ready"
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            info = rr.ls()[0]
        assert info["robot"] == ns and info["bridge"]["rate_hz"] == 50.0
        assert info["bridge"]["commands"]["deadline_s"] == 0.3
        p.terminate()
        out, err = p.communicate(timeout=20)
        assert p.returncode == 0, err
        assert json.loads(out)["robot"] == ns  # stdout is pure JSON
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
