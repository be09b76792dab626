"""The protobuf encoding of recordings: exact to the byte, decoded by the protobuf runtime and by
``mcap-protobuf-support`` (the mcap package's protobuf decoder), compared with the raw records; the DataEnd CRC.
"""

from __future__ import annotations

import struct
import time
import zlib

import numpy as np
import pytest

from bruce.log import pbenc
from bruce.shm import layout as L
from bruce.shm.schemas import SCHEMAS, STATE, SUPERVISOR

pb = pytest.importorskip("google.protobuf", reason="protobuf not installed (pip install -e '.[test]')")


def _message_class(dtype: np.dtype, schema: str):
    from google.protobuf.descriptor_pb2 import FileDescriptorSet
    from google.protobuf.descriptor_pool import DescriptorPool
    from google.protobuf.message_factory import GetMessageClass

    pool = DescriptorPool()
    for fd in FileDescriptorSet.FromString(pbenc.descriptor_set(dtype, schema)).file:
        pool.Add(fd)
    return GetMessageClass(pool.FindMessageTypeByName(pbenc.full_name(schema)))


def assert_same(msg, raw: bytes, dtype: np.dtype) -> None:
    """Every numeric field of the decoded protobuf ``msg`` equals the raw record's, bit for bit."""
    rec = np.frombuffer(raw, dtype)[0]
    for name in dtype.names:
        sub = dtype.fields[name][0]
        got = getattr(msg, name)
        want = np.asarray(rec[name]).ravel()
        if sub.base.kind == "S":
            assert [g.encode() for g in (got if sub.shape else [got])] == [w.decode(errors="replace").encode()
                                                                            for w in want.tolist()]
            continue
        g = np.asarray(list(got) if sub.shape else [got]).astype(sub.base)
        if sub.base.kind == "f":  # a runtime's float conversion may quiet a signalling NaN: NaN == NaN here
            assert np.array_equal(g, want, equal_nan=True), name
        else:
            assert g.tobytes() == want.astype(sub.base).tobytes(), name


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_random_records_round_trip_exactly_and_decode_with_protobuf(name):
    dt = SCHEMAS[name].dtype
    enc = pbenc.RecordProtobuf(dt)
    cls = _message_class(dt, name)
    rng = np.random.default_rng(7)
    for _ in range(30):  # arbitrary bytes: NaN payloads, u1 >= 128, invalid UTF-8 in text, garbage padding
        raw = rng.integers(0, 256, dt.itemsize, dtype=np.uint8).tobytes()
        data = enc.encode_bytes(raw)
        assert pbenc.decode_record(data, dt) == raw
        assert_same(cls.FromString(data), raw, dt)
    z = SCHEMAS[name].zeros().tobytes()
    assert pbenc.decode_record(enc.encode_bytes(z), dt) == z


def test_every_numpy_kind_is_mapped():
    dt = np.dtype([("a", "<f8", (2, 3)), ("b", "<f4"), ("c", "<i8"), ("d", "<i4", 2), ("e", "<u8"), ("f", "<u4"),
                   ("g", "u1", 5), ("h", "u1"), ("i", "<u2", 3), ("j", "i1"), ("k", "<i2", 2), ("l", "?"),
                   ("m", "S5", 2)], align=True)
    enc = pbenc.RecordProtobuf(dt)
    cls = _message_class(dt, "kinds")
    rec = np.zeros((), dt)
    rec["a"] = np.arange(6).reshape(2, 3) * np.pi
    rec["b"], rec["c"], rec["d"], rec["e"], rec["f"] = -1.5, -2**62, [-7, 9], 2**63 + 5, 4e9
    rec["g"], rec["h"], rec["i"], rec["j"], rec["k"], rec["l"] = [0, 127, 128, 255, 3], 200, [0, 300, 65535], -128, [-3, 32767], True
    rec["m"] = [b"ab", b"\xffz"]
    raw = rec.tobytes()
    data = enc.encode_bytes(raw)
    assert pbenc.decode_record(data, dt) == raw
    m = cls.FromString(data)
    assert list(m.g) == [0, 127, 128, 255, 3] and m.h == 200 and list(m.i) == [0, 300, 65535]
    assert m.j == -128 and list(m.k) == [-3, 32767] and m.l is True and m.e == 2**63 + 5
    assert list(m.m) == ["ab", "\ufffdz"] and m.raw_rest  # text as text; its exact bytes in raw_rest
    with pytest.raises(pbenc.ProtobufLayoutError):
        pbenc.RecordProtobuf(np.dtype([("x", ">f8")]))


def _data_end_crc(path: str) -> tuple[int, int]:
    """``(stored, computed)``: the DataEnd record's data_section_crc and the CRC-32 of the bytes before it."""
    b = open(path, "rb").read()
    # the footer (opcode 0x02, length 20) is the last record before the closing magic; the summary section
    # starts at summary_start (0 without one), and the DataEnd record (opcode 0x0F, 4-byte body) precedes it
    footer = len(b) - 8 - 29
    assert b[footer] == 0x02
    summary_start = struct.unpack_from("<Q", b, footer + 9)[0]
    data_end = (summary_start or footer) - 13
    assert b[data_end] == 0x0F and struct.unpack_from("<Q", b, data_end + 1)[0] == 4
    return struct.unpack_from("<I", b, data_end + 9)[0], zlib.crc32(b[:data_end])


@pytest.mark.parametrize("encoding", ["both", "protobuf"])
def test_recording_decoded_by_mcap_protobuf_support_equals_the_raw_records(tmp_path, encoding):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from bruce.log import format as fmt
    from bruce.shm import Segment
    from bruce.log.recorder import Recorder

    ns = f"tpb{int(time.time_ns() % 10**9)}"
    segs = {s.name: Segment.create(s.name, s, namespace=ns) for s in (STATE, SUPERVISOR)}
    path = str(tmp_path / "r.mcap")
    written: dict[str, dict[int, bytes]] = {"state": {}, "supervisor": {}}
    rng = np.random.default_rng(3)
    try:
        rec = Recorder(ns, path, ["state", "supervisor"], encoding=encoding, flush_interval=0.2).start()
        assert rec.wait_ready(10)
        for k in range(120):
            st = STATE.record(tick=k, t_ns=k * 2_000_000, p_wb=rng.normal(size=3), contact=[1, 0, k % 2, 1])
            st["q_model"][:] = rng.normal(size=st["q_model"].shape)
            if k % 10 == 0:
                st["dcm"][0] = np.nan
            written["state"][segs["state"].write(st)] = st.tobytes()
            if k % 20 == 0:
                sup = SUPERVISOR.record(n_proc=3, name=[b"estimation", b"planner"] + [b""] * 6)
                u1 = next(n for n in SUPERVISOR.dtype.names if SUPERVISOR.dtype.fields[n][0].base.str == "|u1"
                          and SUPERVISOR.dtype.fields[n][0].shape)
                sup[u1][:] = 200  # a u1 >= 128 (the slow varint path)
                written["supervisor"][segs["supervisor"].write(sup)] = sup.tobytes()
            time.sleep(0.002)
        summary = rec.stop()
    finally:
        for s in segs.values():
            s.close(unlink=True)
    assert summary["messages"] > 0
    stored, computed = _data_end_crc(path)
    assert stored == computed != 0  # the DataEnd CRC covers the data section

    raw_msgs: dict[tuple[str, int], bytes] = {}
    pb_msgs: dict[tuple[str, int], tuple[bytes, object]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        pb_topics = [fmt.pb_topic(ns, "state"), fmt.pb_topic(ns, "supervisor")]
        for schema, channel, msg, decoded in reader.iter_decoded_messages(topics=pb_topics):
            seg = channel.metadata["segment"]
            if channel.message_encoding == "protobuf":
                assert channel.topic == fmt.pb_topic(ns, seg) and schema.name == f"bruce.{seg}"
                assert channel.metadata["schema_hash"] == L.dtype_hash(SCHEMAS[seg].dtype).hex()
                pb_msgs[(seg, msg.sequence)] = (msg.data, decoded)
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            if channel.message_encoding == fmt.MESSAGE_ENCODING:
                raw_msgs[(channel.metadata["segment"], msg.sequence)] = msg.data
    assert pb_msgs and {s for s, _ in pb_msgs} == {"state", "supervisor"}
    if encoding == "both":
        assert set(raw_msgs) == set(pb_msgs)
    else:
        assert not raw_msgs
    for (seg, seq), (data, decoded) in pb_msgs.items():
        dt = SCHEMAS[seg].dtype
        raw = written[seg][seq]              # what was written with this sequence number
        assert pbenc.decode_record(data, L.dtype_from_text(L.dtype_text(dt))) == raw
        assert_same(decoded, raw, dt)        # the mcap decoder's values are the record's
        if encoding == "both":
            assert raw_msgs[(seg, seq)] == raw
