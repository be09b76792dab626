"""Zenoh bridge without a network: wire format (keys, attachment, schema JSON, commands) and the command gate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bruce.bridge import wire
from bruce.bridge.commands import CommandGate
from bruce.bridge.session import SessionSpec, bridge_spec, normalize_endpoint, remote_spec
from bruce.errors import UserError
from bruce.shm import layout as L
from bruce.shm.schemas import STATE, USER
from bruce.enums import Source

SEC = 1_000_000_000


def test_keys_and_split():
    assert wire.data_key("bruce", "state") == "bruce/bruce/state"
    assert wire.schema_key("r1", "state") == "bruce/r1/state/schema"
    assert wire.ack_key("r1") == "bruce/r1/user/ack"
    assert wire.data_key("*", "state") == "bruce/*/state"
    assert wire.split_key("bruce/r1/state/schema") == ("r1", "state", "schema")
    for bad in ("a/b", "", "x" * 65, "a.b", "**"):
        with pytest.raises(wire.WireError):
            wire.data_key(bad, "state")
    with pytest.raises(wire.WireError):
        wire.split_key("ros/r1/state")


def test_attachment_roundtrip_and_rejects_foreign():
    h = L.dtype_hash(STATE.dtype)
    meta = wire.unpack_attachment(wire.pack_attachment(2**40 + 2, -5, h))
    assert (meta.seq, meta.t_ns, meta.schema_hash) == (2**40 + 2, -5, h)
    for raw in (None, b"", b"x" * wire.ATTACHMENT.size, wire.pack_attachment(2, 0, h)[:-1]):
        with pytest.raises(wire.WireError):
            wire.unpack_attachment(raw)


def test_record_roundtrip_and_size_check():
    rec = STATE.record(tick=7, p_wb=[1.0, 2.0, 3.0])
    back = wire.decode_record(rec.tobytes(), STATE.dtype)
    assert back["tick"] == 7 and np.array_equal(back["p_wb"], [1, 2, 3])
    with pytest.raises(wire.WireError, match="bytes"):
        wire.decode_record(rec.tobytes()[:-8], STATE.dtype)


def test_schema_json_roundtrip_with_units():
    raw = wire.schema_json("r1", "state", STATE.dtype, "state", STATE.version, None)
    sch = wire.parse_schema(raw)
    assert sch.dtype == STATE.dtype and sch.hash == L.dtype_hash(STATE.dtype)
    assert (sch.robot, sch.segment, sch.name, sch.version) == ("r1", "state", "state", STATE.version)
    units = {f["name"]: f["unit"] for f in sch.fields}
    assert units["p_wb"] == "m" and units["w_bb"] == "rad/s"
    adhoc = np.dtype([("x", "<f8"), ("n", "<i4")])
    sch2 = wire.parse_schema(wire.schema_json("r1", "state", adhoc, "", 0, 50.0))
    assert sch2.dtype == adhoc and sch2.fields == () and sch2.rate_hz == 50.0


def test_schema_with_tampered_hash_is_rejected():
    doc = json.loads(wire.schema_json("r1", "state", STATE.dtype, "state", 2, None))
    doc["hash"] = "00" * 16
    with pytest.raises(wire.WireError, match="hash"):
        wire.parse_schema(json.dumps(doc).encode())
    with pytest.raises(wire.WireError):
        wire.parse_schema(b"not json")


def test_command_decode_rejects_malformed():
    ok = wire.decode_command(wire.encode_command({"vx": 0.1}, "s", 1, 5))
    assert ok.fields == {"vx": 0.1} and ok.sender == "s" and ok.seq == 1 and ok.t_wall_ns == 5
    bad = [b"{", b"[]", json.dumps({"format": "other"}).encode(),
           json.dumps({"format": wire.COMMAND_FORMAT, "fields": {}, "sender": "s", "seq": 1, "t_wall_ns": 1}).encode(),
           json.dumps({"format": wire.COMMAND_FORMAT, "fields": {"vx": 1}, "seq": 1, "t_wall_ns": 1}).encode(),
           json.dumps({"format": wire.COMMAND_FORMAT, "fields": {"vx": [1]}, "sender": "s", "seq": 1,
                       "t_wall_ns": 1}).encode()]
    for raw in bad:
        with pytest.raises(wire.WireError):
            wire.decode_command(raw)


def _cmd(fields, seq=1, t=100 * SEC, sender="laptop"):
    return wire.encode_command(fields, sender, seq, t)


def test_gate_disabled_rejects_everything():
    g = CommandGate(False, 0.5)
    v = g.decide(_cmd({"vx": 0.1}), None, 100 * SEC, 5 * SEC)
    assert not v.accepted and v.record is None and "disabled" in v.error and v.sender == "laptop"
    assert g.check_timeout(None, 50 * SEC) is None and g.rejected == 1


def test_gate_accepts_valid_and_stamps_source():
    g = CommandGate(True, 0.5)
    v = g.decide(_cmd({"mode": "stand", "walk": 1, "vx": 0.2}), None, 100 * SEC + 1000, 7 * SEC)
    assert v.accepted, v.error
    assert v.record["vx"] == 0.2 and v.record["walk"] == 1 and v.record["mode"] == 1
    assert v.record["source"] == int(Source.BRIDGE) and v.record["t_ns"] == 7 * SEC
    # the next command builds on the current record (base), like `bruce shm set`
    v2 = g.decide(_cmd({"yaw_rate": -0.3}, seq=2), v.record, 100 * SEC, 8 * SEC)
    assert v2.accepted and v2.record["vx"] == 0.2 and v2.record["yaw_rate"] == -0.3


@pytest.mark.parametrize("fields, match", [
    ({"vx": math.nan}, "finite"), ({"vx": math.inf}, "finite"), ({"vx": 5.0}, "out of range"),
    ({"walk": 2}, "out of range"), ({"mode": "fly"}, "not one of"), ({"source": 1}, "not operator-settable"),
    ({"nope": 1}, "no field"), ({"vx": 0.1, "vy": 9.0}, "out of range"), ({"walk": 0.5}, "integer"), ({"gait": 1.5}, "not one of"),
])
def test_gate_rejects_invalid_values(fields, match):
    g = CommandGate(True, 0.5)
    v = g.decide(_cmd(fields), None, 100 * SEC, 1 * SEC)
    assert not v.accepted and v.record is None and match in v.error, v.error
    assert not g.active  # nothing in force: no time-out record either
    assert g.check_timeout(None, 100 * SEC) is None


def test_gate_drops_old_future_and_reordered():
    g = CommandGate(True, 0.5)
    old = g.decide(_cmd({"vx": 0.1}, t=100 * SEC), None, 100 * SEC + SEC // 2 + 1, 1)
    assert not old.accepted and "old" in old.error
    fut = g.decide(_cmd({"vx": 0.1}, t=102 * SEC), None, 100 * SEC, 1)
    assert not fut.accepted and "future" in fut.error
    assert g.decide(_cmd({"vx": 0.1}, seq=5), None, 100 * SEC, 1).accepted
    again = g.decide(_cmd({"vx": 0.2}, seq=5), None, 100 * SEC, 2)
    assert not again.accepted and "order" in again.error
    assert g.decide(_cmd({"vx": 0.2}, seq=1, sender="other"), None, 100 * SEC, 3).accepted  # another sender


def test_gate_timeout_returns_to_zero_velocity_once():
    g = CommandGate(True, 0.5)
    v = g.decide(_cmd({"mode": "stand", "walk": 1, "vx": 0.3, "vy": -0.1, "yaw_rate": 0.5, "pitch": 0.1}),
                 None, 100 * SEC, 10 * SEC)
    assert v.accepted
    assert g.check_timeout(v.record, 10 * SEC + SEC // 2) is None  # exactly at the deadline: still in force
    z = g.check_timeout(v.record, 10 * SEC + SEC // 2 + 1)
    assert z is not None
    assert (z["vx"], z["vy"], z["yaw_rate"], z["walk"]) == (0, 0, 0, 0)
    assert z["mode"] == 1 and z["pitch"] == 0.1 and z["source"] == int(Source.BRIDGE)  # stands, posture kept
    assert z.dtype == USER.dtype
    assert g.check_timeout(z, 20 * SEC) is None and g.timeouts == 1


def test_gate_rejects_bad_deadline():
    with pytest.raises(UserError):
        CommandGate(True, 0.0)


def test_session_specs():
    assert normalize_endpoint("127.0.0.1:7447") == "tcp/127.0.0.1:7447"
    assert normalize_endpoint("tcp/[::1]:7447") == "tcp/[::1]:7447"
    for bad in ("nohost", "1.2.3.4:0", "1.2.3.4:99999", "http://x"):
        with pytest.raises(UserError):
            normalize_endpoint(bad)
    assert bridge_spec().endpoints() == (["tcp/127.0.0.1:7447"], [])  # loopback only by default
    assert bridge_spec(connect=["tcp/10.0.0.1:7447"]).endpoints() == ([], ["tcp/10.0.0.1:7447"])
    assert remote_spec("h:1").listen == () and remote_spec("h:1").connect == ("tcp/h:1",)
    with pytest.raises(UserError, match="client"):
        SessionSpec("client").config()
    with pytest.raises(UserError):
        SessionSpec("router").config()
    cfg = bridge_spec().config()
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
