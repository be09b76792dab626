"""bruce.shm.layout: the segment header's bytes, the self-describing dtype text and its hash, the sizes (pure)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from bruce.shm import layout as L

DT = np.dtype([("counter", "<i8"), ("x", "<f8", (4,)), ("flag", "u1"), ("name", "S8")], align=True)


def test_dtype_text_round_trips_offsets_padding_subarrays_and_byte_order():
    padded = np.dtype({"names": ["a", "b"], "formats": ["<i4", ">f8"], "offsets": [0, 16], "itemsize": 40})
    for dt in (DT, padded, np.dtype([("m", "<f4", (2, 3))])):
        back = L.dtype_from_text(L.dtype_text(dt))
        assert back == dt and back.itemsize == dt.itemsize
        assert [back.fields[n][1] for n in back.names] == [dt.fields[n][1] for n in dt.names]


def test_hash_is_16_bytes_and_sees_every_part_of_the_description():
    h = L.dtype_hash(DT)
    assert len(h) == 16 and L.dtype_hash(np.dtype(DT)) == h
    variants = [np.dtype([("counter", ">i8"), ("x", "<f8", (4,)), ("flag", "u1"), ("name", "S8")], align=True),
                np.dtype([("count", "<i8"), ("x", "<f8", (4,)), ("flag", "u1"), ("name", "S8")], align=True),
                np.dtype([("counter", "<i8"), ("x", "<f8", (3,)), ("flag", "u1"), ("name", "S8")], align=True),
                np.dtype([("counter", "<i8"), ("x", "<f8", (4,)), ("flag", "u1"), ("name", "S8")])]   # unaligned
    assert len({h, *(L.dtype_hash(v) for v in variants)}) == 5


def test_non_structured_dtype_is_refused():
    with pytest.raises(TypeError, match="structured dtype"):
        L.record_fields(np.dtype("f8"))


def test_sizes_are_64_byte_aligned():
    text = len(L.dtype_text(DT).encode())
    off = L.payload_offset(text)
    assert off % 64 == 0 and off >= L.HEADER_SIZE + text
    assert L.slot_size(1) == 64 and L.slot_size(48) == 64 and L.slot_size(49) == 128   # 16-byte slot header
    assert L.ring_offset(256, 1) == 320 and L.ring_offset(256, 64) == 320
    assert L.segment_size(DT) == off + DT.itemsize
    assert L.segment_size(DT, history=3) == L.ring_offset(off, DT.itemsize) + 3 * L.slot_size(DT.itemsize)
    # the writer-hot and reader-hot words sit on their own cache lines, inside the header
    assert L.OFF_SEQ % 64 == 0 and L.OFF_WAITERS % 64 == 0 and L.OFF_WAITERS < L.HEADER_SIZE


def test_write_static_then_header_info_decodes_it():
    buf = memoryview(bytearray(L.segment_size(DT, history=4)))
    L.write_static(buf, DT, "demo_schema", 7, created_ns=123456789, history=4)
    assert bytes(buf[:8]) == L.MAGIC
    h = L.HeaderInfo(buf)
    assert h.magic_ok and h.layout == L.LAYOUT_VERSION
    assert (h.schema_name, h.schema_version, h.created_ns) == ("demo_schema", 7, 123456789)
    assert h.payload_size == DT.itemsize and h.payload_off == L.payload_offset(len(h.descr.encode()))
    assert h.schema_hash == L.dtype_hash(DT) and h.dtype() == DT
    assert L.read_u32(buf, L.OFF_RING_N) == 4 and L.read_u32(buf, L.OFF_SLOT_SIZE) == L.slot_size(DT.itemsize)
    assert h.label() == L.schema_label("demo_schema", 7, DT) == \
        f"'demo_schema' v7 #{L.dtype_hash(DT).hex()[:8]} ({DT.itemsize} B)"
    assert L.schema_label("", 0, DT).startswith("'ad-hoc' v0 #")


def test_header_without_magic_or_with_another_layout_is_not_valid():
    buf = memoryview(bytearray(L.segment_size(DT)))
    assert not L.HeaderInfo(buf).magic_ok                      # all zeros: the magic is written last
    L.write_static(buf, DT, "x", 1, 0)
    struct.pack_into("<I", buf, L.OFF_LAYOUT, L.LAYOUT_VERSION + 1)
    h = L.HeaderInfo(buf)
    assert not h.magic_ok and h.descr == ""


def test_long_schema_names_are_cut_to_32_bytes_and_int_helpers_are_little_endian():
    buf = memoryview(bytearray(L.segment_size(DT)))
    L.write_static(buf, DT, "n" * 40, 1, 0)
    assert L.HeaderInfo(buf).schema_name == "n" * L.SCHEMA_NAME_LEN
    L.write_fmt(buf, "<q", L.OFF_T_STAMP, -5)
    assert L.read_i64(buf, L.OFF_T_STAMP) == -5 and bytes(buf[L.OFF_T_STAMP:L.OFF_T_STAMP + 8]) == b"\xfb" + b"\xff" * 7
    L.write_fmt(buf, "<i", L.OFF_PID, -1)
    assert L.read_i32(buf, L.OFF_PID) == -1 and L.read_u32(buf, L.OFF_PID) == 2**32 - 1
    L.write_fmt(buf, "<Q", L.OFF_SEQ, 2**63)
    assert L.read_u64(buf, L.OFF_SEQ) == 2**63
