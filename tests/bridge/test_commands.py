"""The remote command path under hostile input, with the bridge running on a real Zenoh session (loopback).

Every message put on ``bruce/<robot>/user`` is answered on ``.../user/ack``; none stops the command thread; a
valid command afterwards is still accepted and the loss-of-sender deadline still fires. The watchdog zeroes the
command when the command thread dies and starts it again. Replay state is per sender; a remote e-stop is latched
until the local reset.
"""

from __future__ import annotations

import json
import queue
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bruce.bridge import wire
from bruce.bridge.commands import CommandGate
from bruce.shm import Segment
from bruce.shm.schemas import USER
from tests.bridge.test_bridge import bridge, free_port, ns, sender_for, user_record, wait_for  # noqa: F401

zenoh = pytest.importorskip("zenoh")
SEC = 1_000_000_000


class RawSender:
    """Puts arbitrary payloads on the command key (as JSON samples) and collects every ack of the bridge."""

    def __init__(self, session, robot: str):
        self.acks: "queue.Queue[dict]" = queue.Queue()
        self.pub = session.declare_publisher(wire.data_key(robot, "user"), encoding=zenoh.Encoding(wire.ENCODING_JSON))
        self.sub = session.declare_subscriber(wire.ack_key(robot), lambda s: self.acks.put(
            json.loads(bytes(s.payload.to_bytes()))))

    def ask(self, raw: bytes, timeout: float = 10.0) -> dict:
        """Put ``raw`` and return the next ack that is not a time-out notice (hang guard ``timeout``)."""
        self.pub.put(raw)
        t_end = time.monotonic() + timeout
        while True:
            a = self.acks.get(timeout=max(t_end - time.monotonic(), 0.01))
            if a.get("event") != "timeout":
                return a

    def close(self) -> None:
        self.sub.undeclare()
        self.pub.undeclare()


def _valid(seq: int, **fields) -> bytes:
    return wire.encode_command(fields or {"mode": "stand", "walk": 1, "vx": 0.2}, "fuzzer", seq, time.time_ns())


HOSTILE = [
    b'{"format":"bruce-user-command/1","sender":"s","seq":1,"t_wall_ns":1,"fields":{"vx":' + b"9" * 401 + b"}}",
    b"[" * 100_000 + b"]" * 100_000,
    b'{"a":' * 3000 + b"1" + b"}" * 3000,
    b"\xff\xfe\x00garbage",
    json.dumps({"format": wire.COMMAND_FORMAT, "sender": "s", "seq": 10**30, "t_wall_ns": 1,
                "fields": {"vx": 0.1}}).encode(),
    json.dumps({"format": wire.COMMAND_FORMAT, "sender": "s", "seq": 1, "t_wall_ns": time.time_ns(),
                "fields": {"vx": 1e308, "vy": -1e308}}).encode(),
    json.dumps({"format": wire.COMMAND_FORMAT, "sender": "s" * 10_000, "seq": 1, "t_wall_ns": 1,
                "fields": {"vx": 0.1}}).encode(),
    b'{"format":"bruce-user-command/1","sender":"s","seq":1,"t_wall_ns":1,"fields":{"vx":NaN,"vy":-Infinity}}',
    b"",
]


@pytest.mark.parametrize("allow", [False, True])
def test_hostile_messages_are_answered_and_do_not_stop_commands(ns, allow):
    port = free_port()
    from bruce.bridge.remote import RemoteRobot

    with bridge(ns, port, segments=(), allow_commands=allow, deadline_s=1.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            raw = RawSender(rr.session, ns)
            for msg in HOSTILE:
                ack = raw.ask(msg)
                assert ack["accepted"] is False and ack["error"], ack
            assert b._cmd_thread.is_alive()
            ack = raw.ask(_valid(1))
            if not allow:
                assert not ack["accepted"] and "disabled" in ack["error"]
            else:
                assert ack["accepted"], ack
                rec, seq = user_record(ns)
                assert seq == ack["user_seq"] and rec["vx"] == 0.2
                # the deadline still fires (watchdog), and a later command is still taken
                wait_for(lambda: user_record(ns)[1] > seq and user_record(ns)[0]["vx"] == 0, 15, "zero velocity")
                assert raw.ask(_valid(2))["accepted"]
            raw.close()
            s.close()
    if allow:
        Segment.create("user", USER, namespace=ns).close(unlink=True)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=30),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=10), kids, max_size=4),
    max_leaves=20)
command_like = st.fixed_dictionaries({
    "format": st.just(wire.COMMAND_FORMAT) | st.text(max_size=5),
    "sender": st.text(max_size=80) | st.integers(),
    "seq": st.integers() | st.floats() | st.text(max_size=3),
    "t_wall_ns": st.integers() | st.floats() | st.just("now") | st.just("now"),
    "fields": st.dictionaries(st.sampled_from([f.name for f in USER.fields] + ["x", ""]),
                              st.integers() | st.floats() | st.text(max_size=8) | json_values, max_size=6) | json_values,
})
payloads = (st.binary(max_size=600)
            | json_values.map(lambda v: json.dumps(v).encode())
            | command_like.map(lambda v: json.dumps(_now(v)).encode()))


def _now(doc: dict) -> dict:
    """``t_wall_ns: "now"`` -> the wall clock at sending (so that fuzzed commands also pass the age check)."""
    if doc.get("t_wall_ns") == "now":
        doc = {**doc, "t_wall_ns": time.time_ns()}
    return doc


def test_fuzz_command_path_with_the_bridge_running(ns):
    """Hypothesis: arbitrary bytes, arbitrary JSON and command-shaped JSON through Zenoh into a running bridge
    with commands allowed: each one is answered (accepted or not), the command thread stays alive, and whatever is
    accepted is a valid ``user`` record; afterwards a valid command is accepted."""
    port = free_port()
    from bruce.bridge.remote import RemoteRobot

    with bridge(ns, port, segments=(), allow_commands=True, deadline_s=5.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            raw = RawSender(rr.session, ns)
            seen = {"n": 0, "accepted": 0}

            @settings(max_examples=200, deadline=None, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
            @given(payloads)
            def one(msg: bytes) -> None:
                ack = raw.ask(msg)
                seen["n"] += 1
                assert isinstance(ack.get("accepted"), bool) and isinstance(ack.get("error"), str)
                if ack["accepted"]:
                    seen["accepted"] += 1
                    rec, _ = user_record(ns)
                    assert abs(rec["vx"]) <= 0.5 and abs(rec["vy"]) <= 0.3 and rec["walk"] in (0, 1)
                assert b._cmd_thread.is_alive()

            one()
            b.gate.estop_latched = False  # a fuzzed estop=1 may have latched it; the local reset is tested below
            b.reset_estop()
            assert seen["n"] >= 100
            assert raw.ask(_valid(2**62))["accepted"]  # above any fuzzed seq of this sender
            assert b.stats()["commands"]["accepted"] >= 1
            raw.close()
            s.close()
    Segment.create("user", USER, namespace=ns).close(unlink=True)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the injected death
def test_watchdog_zeroes_the_command_when_the_command_thread_dies(ns):
    port = free_port()
    from bruce.bridge.remote import RemoteRobot

    with bridge(ns, port, segments=(), allow_commands=True, deadline_s=30.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            raw = RawSender(rr.session, ns)
            assert raw.ask(_valid(1))["accepted"]
            rec, seq = user_record(ns)
            assert rec["walk"] == 1 and rec["vx"] == 0.2
            first = b._cmd_thread
            decide = b.gate.decide

            def die(*a, **k):  # fault injection: something the per-message catch does not catch
                raise SystemExit("injected")

            b.gate.decide = die
            raw.pub.put(_valid(2))
            wait_for(lambda: not first.is_alive(), 10, "the command thread to die")
            # far within the 30 s deadline: the watchdog saw the dead thread and zeroed the command
            rec = wait_for(lambda: user_record(ns)[1] > seq and user_record(ns)[0], 10, "the zero-velocity record")
            assert (rec["vx"], rec["walk"]) == (0, 0)
            b.gate.decide = decide
            wait_for(lambda: b._cmd_thread is not first and b._cmd_thread.is_alive(), 10, "a new command thread")
            assert raw.ask(_valid(3))["accepted"]
            assert any("died" in e for e in b.command_errors)
            raw.close()
            s.close()
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def test_queue_overflow_answers_a_negative_ack(ns):
    port = free_port()
    from bruce.bridge import bridge as bridge_mod
    from bruce.bridge.remote import RemoteRobot

    with bridge(ns, port, segments=(), allow_commands=True, deadline_s=5.0) as b:
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            raw = RawSender(rr.session, ns)
            with b._gate_lock:  # the command thread is held: commands pile up in the bounded queue
                for i in range(bridge_mod.CMD_QUEUE + 20):
                    raw.pub.put(_valid(100 + i))
                full = wait_for(lambda: [a for a in list(raw.acks.queue) if "queue full" in a.get("error", "")],
                                20, "negative acks")
            assert full[0]["accepted"] is False and full[0]["sender"] == "fuzzer" and full[0]["seq"] >= 100
            raw.close()
            s.close()
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def _cmd(fields, seq=1, t=100 * SEC, sender="laptop"):
    return wire.encode_command(fields, sender, seq, t)


def test_gate_replay_state_is_per_sender():
    g = CommandGate(True, 0.5)
    assert g.decide(_cmd({"vx": 0.1}, seq=5, sender="a"), None, 100 * SEC, 1, "alice").accepted
    assert g.decide(_cmd({"vx": 0.1}, seq=1, sender="b"), None, 100 * SEC, 2, "bob").accepted
    # a's old command replayed after b spoke: still refused (the memory was only the last sender's)
    v = g.decide(_cmd({"vx": 0.3}, seq=5, sender="a"), None, 100 * SEC, 3, "alice")
    assert not v.accepted and "replayed" in v.error and v.identity == "alice"
    # the same declared sender through another authenticated identity is another sender
    assert g.decide(_cmd({"vx": 0.1}, seq=5, sender="a"), None, 100 * SEC, 4, "mallory").accepted
    assert g.stats()["senders"] == 3


def test_gate_remote_estop_is_latched_until_local_reset():
    g = CommandGate(True, 0.5)
    v = g.decide(_cmd({"estop": 1}, seq=1, sender="a"), None, 100 * SEC, 1, "alice")
    assert v.accepted and v.record["estop"] == 1 and g.estop_latched
    for sender, ident in (("a", "alice"), ("b", "bob")):
        r = g.decide(_cmd({"estop": 0}, seq=2, sender=sender), v.record, 100 * SEC, 2, ident)
        assert not r.accepted and "latched" in r.error
    ok = g.decide(_cmd({"vx": 0.0, "walk": 0}, seq=3, sender="b"), v.record, 100 * SEC, 3, "bob")
    assert ok.accepted and ok.record["estop"] == 1  # other commands keep the e-stop
    rec = g.reset_estop(ok.record, 4)
    assert rec["estop"] == 0 and rec["vx"] == 0 and rec["walk"] == 0 and not g.estop_latched
    assert g.decide(_cmd({"vx": 0.1}, seq=4, sender="b"), rec, 100 * SEC, 5, "bob").accepted


def test_gate_never_raises_on_any_bytes():
    g = CommandGate(True, 0.5)
    for raw in HOSTILE:
        v = g.decide(raw, None, 100 * SEC, 1)
        assert not v.accepted and v.error


def test_remote_estop_latches_the_blackboard_estop_until_the_local_reset(ns, cli):
    """With a stack running, a remote e-stop also latches ``bruce.shm.estop`` (drivers damp); a remote command
    cannot clear it; ``bruce shm estop --reset`` (local) releases it and the bridge then writes estop = 0."""
    from bruce.bridge.remote import RemoteRobot
    from bruce.shm import estop
    from bruce.shm.schemas import STATE
    from bruce.enums import Source

    stack = Segment.create("state", STATE, namespace=ns)  # a live writer of a stack segment: a "running stack"
    stack.write(STATE.zeros())
    port = free_port()
    try:
        with bridge(ns, port, segments=(), allow_commands=True, deadline_s=60.0) as b:
            with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
                s = sender_for(rr, ns)
                raw = RawSender(rr.session, ns)
                assert raw.ask(_valid(1, estop=1))["accepted"]
                latch = wait_for(lambda: estop.read(ns), 10, "the blackboard latch")
                assert latch["latched"] == 1 and latch["source"] == int(Source.BRIDGE)
                nack = raw.ask(_valid(2, estop=0))
                assert not nack["accepted"] and "latched" in nack["error"]
                assert estop.read(ns)["latched"] == 1 and user_record(ns)[0]["estop"] == 1
                r = cli("shm", "estop", "--reset", "--robot", ns, timeout=60)
                assert r.returncode == 0, r.stderr
                wait_for(lambda: user_record(ns)[0]["estop"] == 0, 15, "estop = 0 written by the bridge")
                assert not b.gate.estop_latched
                assert raw.ask(_valid(3, walk=0))["accepted"]
                raw.close()
                s.close()
    finally:
        stack.close(unlink=True)
        for name in ("user", "estop"):
            try:
                Segment.create(name, USER if name == "user" else estop.ESTOP, namespace=ns).close(unlink=True)
            except Exception:  # noqa: BLE001 - not created
                pass


def test_cli_bridge_sigusr1_is_the_local_estop_reset(ns):
    """`bruce bridge zenoh --allow-commands`: a remote e-stop latches (no stack here: the bridge's own latch);
    SIGUSR1 to the bridge process (a local user) resets it, the process keeps running, SIGTERM stops it."""
    import signal
    import subprocess
    import sys

    from bruce.bridge.remote import RemoteRobot

    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "bridge", "zenoh", "--robot", ns, "--segments",
                          "user", "--listen", f"tcp/127.0.0.1:{port}", "--allow-commands", "--deadline", "60"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            s = sender_for(rr, ns)
            assert s.send({"estop": 1}, wait=10)["accepted"]
            with pytest.raises(Exception, match="latched"):
                s.send({"estop": 0}, wait=10)
            p.send_signal(signal.SIGUSR1)
            wait_for(lambda: user_record(ns)[0]["estop"] == 0, 15, "the reset record")
            assert s.send({"estop": 0, "walk": 0}, wait=10)["accepted"]  # no longer latched
            s.close()
        p.terminate()
        _out, err = p.communicate(timeout=20)
        assert p.returncode == 0 and "local e-stop reset" in err, err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        Segment.create("user", USER, namespace=ns).close(unlink=True)
