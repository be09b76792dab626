"""Dynamixel protocol 2.0 codec: CRC, byte stuffing and packets agree with the vendor library's packet handler."""

from __future__ import annotations

import random

import pytest
from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from bruce.hw import dynamixel_protocol as dp

PH = Protocol2PacketHandler()


def sdk_packet(ident: int, inst: int, params: bytes) -> bytes:
    """The bytes the library's txPacket writes (its own stuffing and CRC code, without a port)."""
    n = len(params) + 3
    tx = [0] * (n + 7 + len(params) + 4)
    tx[4], tx[5], tx[6], tx[7] = ident, n & 0xFF, n >> 8, inst
    tx[8:8 + len(params)] = list(params)
    tx = PH.addStuffing(tx)
    total = (tx[5] | tx[6] << 8) + 7
    tx[0:4] = [0xFF, 0xFF, 0xFD, 0x00]
    crc = PH.updateCRC(0, tx, total - 2)
    tx[total - 2], tx[total - 1] = crc & 0xFF, crc >> 8
    return bytes(tx[:total])


def test_manual_vector_and_crc():
    assert dp.encode_instruction(1, dp.Inst.PING).hex(" ") == "ff ff fd 00 01 03 00 01 19 4e"  # protocol manual
    rng = random.Random(3)
    for _ in range(100):
        d = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80)))
        assert dp.crc16(d) == PH.updateCRC(0, list(d), len(d))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFE), st.sampled_from([0x02, 0x03, 0x83, 0x82]),
       st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x7F]), max_size=30))
def test_stuffing_matches_the_library_and_round_trips(ident, inst, params):
    params = bytes(params)
    pkt = dp.encode_instruction(ident, inst, params)
    assert pkt == sdk_packet(ident, inst, params)
    assert pkt.find(dp.HEADER, 1) < 0  # the header never appears inside
    assert dp.PacketParser().feed(b"\x00\xff\xff" + pkt) == [dp.Packet(ident, inst, params)]


def test_parser_resyncs_and_reports_bad_crc():
    good = dp.encode_status(12, 0x80, b"\x01\x02")
    bad = bytearray(dp.encode_read(13, 132, 4))
    bad[-1] ^= 1
    p = dp.PacketParser()
    out = p.feed(b"\xff\xff\xfd" + bytes(bad) + good[:5])
    assert out == [dp.BadCrc(13)]
    assert p.feed(good[5:]) == [dp.Packet(12, dp.STATUS, b"\x80\x01\x02")]
    assert p.crc_errors == 1


def test_table_values_and_errors():
    it = dp.TABLE["present_velocity"]
    assert dp.from_bytes(it, dp.to_bytes(it, -5)) == -5
    assert dp.hw_error_names(0x24) == ["overheating", "overload"]
    assert dp.result_name(0x83) == "crc" and dp.result_name(0x7E).startswith("unknown")
    with pytest.raises(ValueError):
        dp.encode_sync_write(116, 4, {11: b"\x00"})
