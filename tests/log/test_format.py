"""bruce.log.format: the MCAP layout of a recording (schema JSON, topics, the raw/protobuf channels of a segment),
written with the real mcap writer and read back with the package's reader."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from bruce.log import format as fmt
from bruce.log import pbenc
from bruce.log.reader import read_log
from bruce.shm import layout as L
from bruce.shm.schemas import SENSE

ADHOC = np.dtype([("n", "<i8"), ("v", "<f8", (3,))])


def test_schema_json_round_trips_with_units_of_a_registered_schema():
    info = fmt.parse_schema(fmt.schema_json("sense", SENSE.dtype, SENSE.name, SENSE.version))
    assert (info.segment, info.schema, info.version) == ("sense", SENSE.name, SENSE.version)
    assert info.dtype == SENSE.dtype and info.hash == L.dtype_hash(SENSE.dtype).hex()
    assert info.doc == SENSE.doc
    for f in SENSE.fields:
        got = info.field(f.name)
        assert got is not None and (got.unit, got.doc, got.shape) == (f.unit, f.doc, tuple(f.shape))
    assert info.field("nope") is None


def test_schema_json_is_compact_and_self_describing():
    d = json.loads(fmt.schema_json("x", ADHOC, "", 0))
    assert d["format"] == "bruce.numpy/1" and d["itemsize"] == ADHOC.itemsize
    assert d["dtype"] == {"names": ["n", "v"], "formats": ["<i8", ["<f8", [3]]], "offsets": [0, 8], "itemsize": 32}
    assert b" " not in fmt.schema_json("x", ADHOC, "", 0)


def test_an_adhoc_dtype_under_a_registered_name_gets_no_units():
    info = fmt.parse_schema(fmt.schema_json("sense", ADHOC, "sense", 1))
    assert info.dtype == ADHOC and all(f.unit == "" and f.doc == "" for f in info.fields) and info.doc == ""


@pytest.mark.parametrize("data", [b"not json", b'{"segment": "x"}', b'{"dtype": 3, "fields": [], "segment": "x"}'])
def test_parse_schema_refuses_what_is_not_a_bruce_schema(data):
    with pytest.raises(ValueError, match="not a bruce.numpy schema"):
        fmt.parse_schema(data)


def test_topics():
    assert fmt.topic("bruce", "state") == "/bruce/state"
    assert fmt.pb_topic("bruce", "state") == "/bruce/state/pb"


def _channels(encoding, dtype=SENSE.dtype, name="sense", version=SENSE.version):
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile=fmt.PROFILE, library="test")
    enc, also = {}, {}
    cid = fmt.register_channels(w, encoding, "ns", name, dtype, name, version, enc, also, meta={"k": "v"})
    w.finish()
    summary = make_reader(io.BytesIO(buf.getvalue())).get_summary()
    return cid, enc, also, {c.id: c for c in summary.channels.values()}, summary.schemas


def test_register_channels_per_encoding():
    cid, enc, also, ch, _ = _channels("raw")
    assert list(ch) == [cid] and ch[cid].topic == "/ns/sense" and ch[cid].message_encoding == fmt.MESSAGE_ENCODING
    assert ch[cid].metadata["k"] == "v" and ch[cid].metadata["schema_hash"] == L.dtype_hash(SENSE.dtype).hex()
    assert enc == {} and also == {}

    cid, enc, also, ch, _ = _channels("both")
    assert ch[cid].topic == "/ns/sense" and len(ch) == 2
    (pb_cid, pb_enc), = also[cid]
    assert ch[pb_cid].topic == "/ns/sense/pb" and ch[pb_cid].message_encoding == pbenc.MESSAGE_ENCODING
    assert ch[pb_cid].metadata["dtype"] == L.dtype_text(SENSE.dtype) and enc == {}

    cid, enc, also, ch, schemas = _channels("protobuf")
    assert list(ch) == [cid] and ch[cid].topic == "/ns/sense/pb" and cid in enc and also == {}
    assert schemas[ch[cid].schema_id].name == pbenc.full_name("sense")


def test_a_dtype_protobuf_cannot_hold_is_recorded_raw_only():
    big = np.dtype([("n", ">i8")])
    for encoding in ("both", "protobuf"):
        cid, enc, also, ch, _ = _channels(encoding, big, "adhoc", 0)
        assert list(ch) == [cid] and ch[cid].topic == "/ns/adhoc" and enc == {} and also == {}


def test_raw_messages_decode_with_numpy_alone(tmp_path):
    path = tmp_path / "r.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=fmt.PROFILE, library="test")
        cid = fmt.register_channels(w, "raw", "ns", "x", ADHOC, "", 0, {}, {})
        for k in range(3):
            rec = np.zeros((), ADHOC)
            rec["n"], rec["v"] = k, [k, k, k]
            w.add_message(cid, 1000 + k, rec.tobytes(), 10 * k, 2 * (k + 1))
        w.finish()
    with open(path, "rb") as f:
        r = make_reader(f)
        sch = next(iter(r.get_summary().schemas.values()))
        dt = fmt.parse_schema(sch.data).dtype
        got = [np.frombuffer(m.data, dt)[0]["n"] for _, _, m in r.iter_messages()]
    assert got == [0, 1, 2]
    ch = read_log(str(path)).channels["x"]
    np.testing.assert_array_equal(ch.seq, [2, 4, 6])
    np.testing.assert_array_equal(ch.t_ns, [0, 10, 20])
    np.testing.assert_array_equal(ch.records["v"][:, 0], [0, 1, 2])
