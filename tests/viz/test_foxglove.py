"""bruce foxglove: a Foxglove-protocol WebSocket client sees the channels with schemas and every state record.

The stack is replaced by a test writer of the ``state``/``plan``/``joints`` segments at a known rate (100 Hz), so the
rate check does not depend on how fast a simulated stack runs on a loaded machine.
"""

from __future__ import annotations

import base64
import json
import os
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk not installed (pip install -e '.[viz]')")

from bruce.shm import Segment, schemas  # noqa: E402
from bruce.viz.foxglove_client import FoxgloveClient  # noqa: E402
from bruce.viz.foxglove_stream import json_schema, record_to_json  # noqa: E402

RATE_HZ = 100.0


class Writer:
    """Writes state (and plan, joints) at RATE_HZ with tick = k until stopped."""

    def __init__(self, ns: str):
        self.segs = {s.name: Segment.create(s.name, s, namespace=ns) for s in (schemas.STATE, schemas.PLAN,
                                                                               schemas.JOINTS)}
        self.k = 0
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.is_set():
            k = self.k
            st = schemas.STATE.record(tick=k, t_ns=int(k * 5e6), p_wb=[0.01 * k, 0, 0.4],
                                      p_wcom=[0.01 * k, 0.0, 0.35 + 0.01 * np.sin(k / 20)],
                                      contact=[1, 1, k % 2, 0])
            st["q_model"][7:] = 0.1 * np.sin(k / 10 + np.arange(10))
            self.segs["state"].write(st)
            self.segs["plan"].write(schemas.PLAN.record(tick=k, p_w_target=[0.01 * k + 0.1, 0.05, 0]))
            self.segs["joints"].write(schemas.JOINTS.record(tick=k, q=st["q_model"][7:]))
            self.k = k + 1
            delay = t0 + self.k / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        self.stop.set()
        self.th.join(5)
        for s in self.segs.values():
            s.close(unlink=True)


@pytest.fixture
def stream():
    """The test writer and ``bruce foxglove`` as its own process (its own GIL and CPU share, as in use)."""
    ns = f"tfox{os.getpid()}"
    w = Writer(ns)
    p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "foxglove", "--robot", ns, "--port", "0",
                          "--nice", "0", "--tf-rate", "30", "--duration", "600"], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        for line in p.stdout:
            m = re.search(r"bruce foxglove: (ws://\S+)", line)
            if m:
                url = m.group(1)
                break
        assert url, f"bruce foxglove printed no URL (exit code {p.poll()})"
        yield w, url
    finally:
        p.terminate()
        p.wait(30)
        w.close()


def _waiters(seg: Segment) -> int:
    return seg.status().waiters


def test_channels_schemas_and_state_rate(stream):
    w, url = stream
    with FoxgloveClient(url) as c:
        assert c.server_info is None or c.server_info["op"] == "serverInfo"
        ch = c.wait_channels(["/state", "/plan", "/joints", "/tf", "/joint_states", "/markers",
                              "/robot_description", "/arms"])
        # every channel comes with its schema: JSON Schema for records, protobuf descriptors for foxglove types
        st = ch["/state"]
        assert st["encoding"] == "json" and st["schemaEncoding"] == "jsonschema"
        sch = json.loads(st["schema"])
        assert set(sch["properties"]) == {f.name for f in schemas.STATE.fields}
        assert sch["properties"]["p_w_foot"]["items"]["items"]["maxItems"] == 3
        for topic, name in (("/tf", "foxglove.FrameTransforms"), ("/joint_states", "foxglove.JointStates"),
                            ("/markers", "foxglove.SceneUpdate")):
            assert ch[topic]["encoding"] == "protobuf" and ch[topic]["schemaName"] == name
            assert len(base64.b64decode(ch[topic]["schema"])) > 100  # a FileDescriptorSet

        # nobody subscribed yet: the streamer does not even wait on the segment (writers pay nothing)
        assert _waiters(w.segs["state"]) == 0
        c.subscribe(["/state", "/tf", "/markers", "/robot_description"])
        ticks, topics, urdf = [], set(), None
        k0 = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            m = c.recv(1.0)
            if m is None:
                continue
            topic, _, payload = m
            topics.add(topic)
            if topic == "/state":
                d = json.loads(payload)
                assert set(d) == set(sch["properties"])
                ticks.append(d["tick"])
                if k0 is None:
                    k0 = w.k
                elif w.k - k0 >= 4 * RATE_HZ:   # 4 s of writes
                    break
            elif topic == "/robot_description":
                urdf = json.loads(payload)["data"]
        assert k0 is not None, "no /state message within 60 s"
        written = w.k - k0
        got = len(set(ticks))
        # the state topic carries the segment's own rate: record after record, in order, none twice (not a
        # resampling at the 30 Hz tf rate, where consecutive messages would be 3-4 records apart). The blackboard
        # holds only the latest record, so a reader descheduled for longer than a period (load average ~10 on 2
        # cores while this was written) misses some: most, not all, must arrive (bench view reports the fraction).
        assert ticks == sorted(ticks) and got == len(ticks)
        assert np.median(np.diff(ticks)) == 1
        assert got >= 0.6 * written, f"{got} of {written} state records streamed"
        assert {"/tf", "/markers", "/robot_description"} <= topics
        assert urdf is not None and "<robot" in urdf and 'name="knee_r_joint"' in urdf
        # while subscribed, a reader waits on the segment (between records; sampled, it may be mid-encode)
        deadline = time.monotonic() + 5
        while _waiters(w.segs["state"]) == 0 and time.monotonic() < deadline:
            time.sleep(0.001)
        assert _waiters(w.segs["state"]) >= 1 or time.monotonic() < deadline
    # client gone: the reader thread stops waiting on the segment again
    deadline = time.monotonic() + 10
    while _waiters(w.segs["state"]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _waiters(w.segs["state"]) == 0


def test_frame_transforms_are_the_kinematics(robot):
    """/tf composes to the same link poses as the view's forward kinematics (which equals MuJoCo's), the arms at
    the held posture without an arms record and at its angles with one; /joint_states names all 16 joints."""
    from bruce.viz.foxglove_stream import FoxgloveStreamer as FS
    from bruce.viz.geometry import RobotPoser

    st = schemas.STATE.zeros()
    st["p_wb"] = [0.3, -0.1, 0.42]
    c, s = np.cos(0.4), np.sin(0.4)
    st["R_wb"] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    st["q_model"][7:] = np.linspace(-0.5, 0.6, 10)
    fs = FS.__new__(FS)            # only the pure message builders, no server
    fs.poser = RobotPoser(robot)
    assert len(fs.frame_transforms(st, 0).encode()) > 500  # the protobuf message builds
    frames = {"world": (np.zeros(3), np.eye(3))}
    for parent, child, p, R in fs.link_transforms(st):
        p0, R0 = frames[parent]
        frames[child] = (p0 + R0 @ p, R0 @ R)
    want = fs.poser.link_poses(st["p_wb"], st["R_wb"], st["q_model"][7:])
    assert set(want) <= set(frames) and "elbow_l" in want
    for name, (p, R) in want.items():
        np.testing.assert_allclose(frames[name][0], p, atol=1e-12)
        np.testing.assert_allclose(frames[name][1], R, atol=1e-12)
    arms = schemas.ARMS.record(q=[0.4, 1.0, 1.1, -0.4, -1.0, -1.1], dq=np.arange(6.0), tau=0.1 * np.arange(6.0))
    frames = {"world": (np.zeros(3), np.eye(3))}
    for parent, child, p, R in fs.link_transforms(st, arms):
        p0, R0 = frames[parent]
        frames[child] = (p0 + R0 @ p, R0 @ R)
    want = fs.poser.link_poses(st["p_wb"], st["R_wb"], st["q_model"][7:], arms["q"])
    for name, (p, R) in want.items():
        np.testing.assert_allclose(frames[name][0], p, atol=1e-12)
        np.testing.assert_allclose(frames[name][1], R, atol=1e-12)
    jr = schemas.JOINTS.record(q=st["q_model"][7:])
    legs = fs.joint_values(jr)
    js = fs.joint_values(jr, arms)
    assert legs == js[:10] and len(legs) == 10 and legs[3][0] == "knee_r_joint"
    assert [j[0] for j in js[10:]] == [f"{n}_{s}_joint" for s in "rl" for n in ("shoulder_pitch", "shoulder_roll",
                                                                                 "elbow")]
    assert [j[1] for j in js[10:]] == list(arms["q"]) and js[15][3] == pytest.approx(0.5)
    assert len(fs.joint_state_message(jr, 0, arms).encode()) > len(fs.joint_state_message(jr, 0).encode())


def test_json_records_follow_the_schema():
    rec = schemas.STATE.zeros()
    rec["p_wb"][1] = np.nan
    d = record_to_json(rec, schemas.STATE)
    assert d["p_wb"][1] is None and len(d["p_w_foot"]) == 2 and len(d["p_w_foot"][0]) == 4
    sup = record_to_json(schemas.SUPERVISOR.record(name=[b"estimation"] + [b""] * 7), schemas.SUPERVISOR)
    assert sup["name"][0] == "estimation"
    js = json_schema(schemas.SUPERVISOR)
    assert js["properties"]["name"]["items"]["type"] == "string"


def test_cli_serves_and_writes_urdf(cli, tmp_path):
    out = tmp_path / "bruce.urdf"
    r = cli("foxglove", "--robot", f"tfoxcli{os.getpid()}", "--port", "0", "--duration", "0.5",
            "--urdf-out", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    assert "ws://127.0.0.1:" in r.stdout
    assert out.read_text().count("<link ") == 1 + 10 + 6    # base, legs, arms
    bad = cli("foxglove", "--port", "70000", timeout=120)
    assert bad.returncode == 2 and "--port" in bad.stderr
