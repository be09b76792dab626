"""bruce.shm.display: records as text (units, docs, enum names) and JSON, on real segments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bruce.enums import Gait, UserMode
from bruce.shm import Segment
from bruce.shm.display import check_fields, format_record, record_json, schema_of, value_json
from bruce.shm.errors import ShmError
from bruce.shm.schemas import USER
from tests.shm.test_helpers import ns  # noqa: F401 (fixture)

ADHOC = np.dtype([("n", "i8"), ("v", "f8", (3,)), ("tag", "S4")])


def test_registered_schema_gives_units_docs_and_enum_names(ns):
    with Segment.create("user", USER, namespace=ns, history=0) as w:
        assert schema_of(w) is USER
        rec = np.zeros((), USER.dtype)
        rec["mode"], rec["vx"], rec["gait"] = int(UserMode.STAND), 0.25, int(Gait.RUN)
        w.write(rec)
        got = w.read()[0]
        lines = format_record(w, got, ["mode", "vx", "gait"])
        assert lines[0] == "mode = stand (1)  # requested mode"
        assert lines[1].startswith("vx   = 0.25 [m/s]  # forward velocity")
        assert lines[2].startswith(f"gait = run ({int(Gait.RUN)})")
        rec["mode"] = 7
        w.write(rec)
        assert format_record(w, w.read()[0], ["mode"])[0].startswith("mode = 7 (unknown)")


def test_adhoc_dtype_has_no_schema_and_multi_line_arrays_are_indented(ns):
    with Segment.create("adhoc", ADHOC, namespace=ns) as w:
        assert schema_of(w) is None
        rec = np.zeros((), ADHOC)
        rec["n"], rec["v"], rec["tag"] = 3, [1.0, 2.0, 3.0], b"ab"
        w.write(rec)
        lines = format_record(w, w.read()[0], ["n", "v", "tag"])   # a record read back is an np.void
        assert lines == ["n   = 3", "v   = [1. 2. 3.]", "tag = 'ab'"]
        big = np.dtype([("m", "f8", (6, 6))])
        with Segment.create("big", big, namespace=ns) as wb:
            out = format_record(wb, wb.read()[0], ["m"])
        assert out[0] == "m ="
        assert len(out) == 7 and all(ln.startswith("    ") for ln in out[1:])


def test_check_fields_names_the_valid_ones(ns):
    with Segment.create("adhoc", ADHOC, namespace=ns) as w:
        assert check_fields(w, None) == ["n", "v", "tag"] == check_fields(w, [])
        assert check_fields(w, ["tag", "n"]) == ["tag", "n"]
        with pytest.raises(ShmError) as e:
            check_fields(w, ["nn"])
    assert str(e.value) == "segment 'adhoc' has no field 'nn' (fields: n, v, tag)"


def test_json_values_are_plain_python():
    rec = np.zeros((), ADHOC)
    rec["n"], rec["v"], rec["tag"] = 3, [1.0, 2.0, 3.0], b"ab"
    d = record_json(rec[()], ["n", "v", "tag"])
    assert d == {"n": 3, "v": [1.0, 2.0, 3.0], "tag": "ab"}
    json.dumps(d)
    assert value_json(np.array([b"a", b"bc"])) == ["a", "bc"]
    assert value_json(np.float32(0.5)) == 0.5 and type(value_json(np.int16(2))) is int
    assert value_json(b"\xff") == "\ufffd"   # undecodable bytes are replaced, never an exception
