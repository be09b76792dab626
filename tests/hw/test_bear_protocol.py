"""Protocol codecs against the byte vectors of hardware-protocols.md (sections 2.4, 7.3, 7.9) and MIT CAN packing."""

from __future__ import annotations

import math
import struct

import pytest

from bruce.hw import bear_protocol as bp
from bruce.hw import imu_protocol as ip
from bruce.hw import mit_can as mc

S, C = bp.STAT, bp.CFG


def h(s: str) -> bytes:
    return bytes.fromhex(s)


@pytest.mark.parametrize("packet, hexstr", [
    (bp.encode_ping(1), "FF FF 01 02 01 FB"),
    (bp.encode_save_cfg(1), "FF FF 01 02 06 F6"),
    (bp.encode_read(1, [S["present_position"]]), "FF FF 01 03 02 09 F0"),
    (bp.encode_read(1, [S["present_position"], S["present_velocity"], S["present_iq"]]), "FF FF 01 05 02 09 08 07 DF"),
    (bp.encode_read(1, [C["mode"]]), "FF FF 01 03 04 01 F6"),
    (bp.encode_write(1, [(S["goal_position"], 1.0)]), "FF FF 01 07 03 05 00 00 80 3F 30"),
    (bp.encode_write(1, [(S["torque_enable"], 1)]), "FF FF 01 07 03 00 01 00 00 00 F3"),
    (bp.encode_write(1, [(S["torque_enable"], 3)]), "FF FF 01 07 03 00 03 00 00 00 F1"),
    (bp.encode_write(1, [(C["mode"], 2)]), "FF FF 01 07 05 01 02 00 00 00 EF"),
    (bp.encode_write(1, [(C["p_gain_position"], 60.0), (C["d_gain_position"], 1.0)]),
     "FF FF 01 0C 05 0D 00 00 70 42 0F 00 00 80 3F 60"),
    (bp.encode_write(2, [(S["goal_position"], 11.0)]), "FF FF 02 07 03 05 00 00 30 41 7D"),
    (bp.encode_status_values(1, 0x80, [S["present_position"]], [1.0]), "FF FF 01 06 80 00 00 80 3F B9"),
    (bp.encode_status_values(1, 0x80, [S["present_position"], S["present_velocity"], S["present_iq"]],
                             [0.5, -2.0, 1.25]), "FF FF 01 0E 80 00 00 00 3F 00 00 00 C0 00 00 A0 3F 92"),
    (bp.encode_bulk([1, 2], [S["present_position"], S["present_velocity"]], []),
     "FF FF FE 08 12 02 20 09 08 01 02 B1"),
    (bp.encode_bulk([1, 2], [S["present_position"], S["present_velocity"]], [S["goal_iq"]], [[0.5], [-0.5]]),
     "FF FF FE 11 12 02 21 09 08 03 01 00 00 00 3F 02 00 00 00 BF A6"),
    (bp.encode_bulk([1, 2], [], [S["goal_iq"]], [[0.5], [-0.5]]),
     "FF FF FE 0F 12 02 01 03 01 00 00 00 3F 02 00 00 00 BF D9"),
])
def test_bear_vectors(packet, hexstr):
    assert packet == h(hexstr)


def test_bear_checksum_and_lengths():
    assert bp.checksum(bytes((1, 2, 1))) == 0xFB
    assert bp.bulk_len(10, 3, 0) == 17 and bp.bulk_len(10, 2, 1) == 57 and bp.bulk_len(10, 3, 3) == 140
    pkt = bp.encode_bulk(list(range(1, 11)), [S["present_position"], S["present_velocity"]], [S["goal_iq"]],
                         [[0.0]] * 10)
    assert len(pkt) == 61 and pkt[3] == 57
    assert bp.reply_size(2) == 14
    with pytest.raises(ValueError):  # LEN > 255
        bp.encode_bulk(list(range(1, 20)), [S["present_position"]] * 3, [S["goal_iq"]] * 3, [[0, 0, 0]] * 19)
    with pytest.raises(ValueError):  # mixed tables
        bp.encode_read(1, [S["present_position"], C["mode"]])
    with pytest.raises(ValueError):  # bulk on config registers
        bp.encode_bulk([1], [C["mode"]], [])


def test_u32_in_bulk_and_values():
    pkt = bp.encode_bulk([3], [], [S["torque_enable"]], [[3]])
    assert pkt[-5:-1] == struct.pack("<I", 3)
    assert bp.decode_values([S["present_position"], S["torque_enable"]], struct.pack("<fI", 0.25, 7)) == [0.25, 7]
    assert bp.decode_values([S["present_position"]], b"\0\0\0") is None
    with pytest.raises(ValueError):
        bp.pack_value(S["torque_enable"], -1)


def test_frame_parser_splits_resyncs_and_counts():
    good = [h("FF FF 01 06 80 00 00 80 3F B9"), h("FF FF 01 0E 80 00 00 00 3F 00 00 00 C0 00 00 A0 3F 92")]
    bad = bytearray(good[0])
    bad[6] ^= 0x10  # corrupted data byte -> checksum error
    stream = b"\x00\x13\xff" + good[0] + b"\xff\xff\xff" + bytes(bad) + good[1]
    p = bp.FrameParser()
    frames = []
    for k in range(0, len(stream), 3):  # arbitrary chunking
        frames += p.feed(stream[k: k + 3])
    assert [f.encode() for f in frames] == good
    assert frames[0].ident == 1 and frames[0].code == 0x80
    assert p.checksum_errors >= 1 and p.garbage_bytes >= 3 + 3 + len(bad) - 1


def test_classify_status():
    fr = bp.FrameParser().feed(h("FF FF 01 06 80 00 00 80 3F B9"))[0]
    assert bp.classify_status(fr, 1, {1, 2}, set()) == "ok"
    assert bp.classify_status(fr, 2, {1, 2}, set()) == "bad_length"
    assert bp.classify_status(fr, 1, {2}, set()) == "wrong_id"
    assert bp.classify_status(fr, 1, {1}, {1}) == "duplicate"
    bad = bp.FrameParser().feed(bp.encode_status_values(1, 0x00, [S["present_position"]], [1.0]))[0]
    assert bp.classify_status(bad, 1, {1}, set()) == "invalid_err"


def test_error_byte_decoding():
    e = bp.decode_err(0x80)
    assert e.valid and e.ok and not e.faults and e.names() == []
    e = bp.decode_err(0x80 | 0x08 | 0x01)
    assert e.estop and e.warnings == 1 and e.faults == 0x08 and e.names() == ["communication", "estop"]
    assert bp.decode_err(0x7F).names() == ["invalid"] and not bp.decode_err(0x7F).valid
    assert bp.decode_err(0xFF).names() == ["communication", "overheat", "absolute_position", "estop",
                                           "joint_limit", "hardware_fault", "initialization"]


IMU_VECTOR = h("FF 1B 00 00 00 00 00 00 00 00 0A E8 1C 41 00 00 00 00 00 00 00 00 00 00 00 00 85 10 FE")


def test_imu_frame_vector():
    assert ip.encode_frame((0.0, 0.0, 9.80665), (0.0, 0.0, 0.0), (True, False, True, False)) == IMU_VECTOR
    fr = ip.decode_frame(IMU_VECTOR)
    assert fr is not None and fr.contact == (True, False, True, False) and not fr.calibration
    assert fr.acc[2] == pytest.approx(9.80665, rel=1e-7) and fr.contact_byte == 0x85


@pytest.mark.parametrize("mode, cooling, hexstr", [
    (0, 0, "FF 03 00 FC FE"), (1, 0, "FF 03 01 FB FE"), (2, 0, "FF 03 02 FA FE"), (3, 0, "FF 03 03 F9 FE"),
    (1, 2, "FF 03 09 F3 FE"), (1, 11, "FF 03 01 FB FE"),  # cooling outside 0..10 is sent as 0
])
def test_imu_command_vectors(mode, cooling, hexstr):
    assert ip.encode_command(mode, cooling) == h(hexstr)
    assert ip.decode_command(h(hexstr)) == (mode, cooling if cooling <= 10 else 0)


def test_imu_parser_boot_text_resync_and_rejects():
    cal = ip.encode_frame((0.1, 0.2, 0.3), (0.01, 0.02, 0.03), calibration=True)
    bad_chk = bytearray(IMU_VECTOR)
    bad_chk[5] ^= 1
    bad_contact = bytearray(ip.encode_frame((0, 0, 1), (0, 0, 0)))
    bad_contact[26] = 0x05  # bit 7 clear: invalid even with a valid checksum
    bad_contact[27] = ip.frame_checksum(bad_contact[1:27])
    nan = ip.encode_frame((math.nan, 0, 0), (0, 0, 0))
    stream = (b"Pinging IMU ...\r\nPinging IMU Succeed.\r\n" + bytes(bad_chk) + IMU_VECTOR + bytes(bad_contact)
              + nan + cal + IMU_VECTOR[:10])
    p = ip.ImuParser()
    frames = p.feed(stream)
    assert len(frames) == 2 and frames[1].calibration and frames[1].gyro[2] == pytest.approx(0.03)
    assert p.bad_frames >= 3 and not p.legacy_seen
    frames = p.feed(IMU_VECTOR[10:])
    assert len(frames) == 1 and frames[0].contact_byte == 0x85
    p2 = ip.ImuParser()
    p2.feed(b"\xff\xff\x33\x80" + bytes(50))
    assert p2.legacy_seen


def test_mit_pack_roundtrip_and_clamp():
    lim = mc.MitLimits(p_max=12.5, v_max=45.0, kp_max=500.0, kd_max=5.0, t_max=18.0, i_max=40.0, truncate=False)
    d = mc.pack_command(lim, 1.0, -2.0, 50.0, 1.5, 3.0)
    assert len(d) == 8
    p, v, kp, kd, t = mc.unpack_command(lim, d)
    assert p == pytest.approx(1.0, abs=mc.resolution(-12.5, 12.5, 16))
    assert v == pytest.approx(-2.0, abs=mc.resolution(-45, 45, 12))
    assert kp == pytest.approx(50.0, abs=mc.resolution(0, 500, 12))
    assert kd == pytest.approx(1.5, abs=mc.resolution(0, 5, 12))
    assert t == pytest.approx(3.0, abs=mc.resolution(-18, 18, 12))
    # zero command: mid-scale fields (rounded up with rounding, one below with the original's truncation)
    z = mc.pack_command(lim, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert z == bytes((0x80, 0x00, 0x80, 0x00, 0x00, 0x00, 0x08, 0x00))
    orig = mc.MitLimits(12.5, 65.0, 500.0, 5.0, 18.0, 40.0, truncate=True)
    assert mc.pack_command(orig, 0.0, 0.0, 0.0, 0.0, 0.0) == bytes((0x7F, 0xFF, 0x7F, 0xF0, 0x00, 0x00, 0x07, 0xFF))
    # clamping: beyond the per-motor range goes to full scale, never wraps
    big = mc.unpack_command(lim, mc.pack_command(lim, 100.0, -1e3, 1e4, -1.0, 1e9))
    assert big == pytest.approx((12.5, -45.0, 500.0, 0.0, 18.0))
    other = mc.MitLimits(p_max=4 * math.pi, v_max=30.0, kp_max=200.0, kd_max=3.0, t_max=10.5, i_max=30.0,
                         truncate=True)
    assert mc.unpack_command(other, mc.pack_command(other, 20.0, 0, 0, 0, 0))[0] == pytest.approx(4 * math.pi)


def test_mit_reply_roundtrip():
    lim = mc.MitLimits(12.5, 45.0, 500.0, 5.0, 18.0, 40.0, truncate=False)
    r = mc.pack_reply(lim, 7, -0.5, 3.0, -10.0, "current")
    assert len(r) == 6 and r[0] == 7
    ident, p, v, i = mc.unpack_reply(lim, r, "current")
    assert ident == 7 and p == pytest.approx(-0.5, abs=4e-4) and v == pytest.approx(3.0, abs=0.03)
    assert i == pytest.approx(-10.0, abs=0.02)
    assert mc.unpack_reply(lim, r[:5], "current") is None
    assert mc.unpack_reply(lim, r + b"\x20\x00", "current") is not None  # 8-byte variants (temperature, error)
    # the original firmware's third field is torque, +-t_max
    r = mc.pack_reply(lim, 7, 0.0, 0.0, 17.0, "torque")
    assert mc.unpack_reply(lim, r, "torque")[3] == pytest.approx(17.0, abs=0.01)
    assert mc.unpack_reply(lim, r, "current")[3] == pytest.approx(17.0 * 40 / 18, abs=0.03)
    with pytest.raises(ValueError):
        mc.pack_reply(lim, 7, 0.0, 0.0, 1.0, "amps")


def test_bulk_encoder_matches_encode_bulk():
    ids = list(range(1, 11))
    read = [S["present_position"], S["present_velocity"], S["present_iq"]]
    for write in ([S["goal_iq"]], [S["goal_iq"], S["goal_position"], S["goal_velocity"]], [S["torque_enable"]], []):
        rows = [[(k + 1) * 0.25 if r.kind == "f" else k % 4 for r in write] for k in range(10)]
        enc = bp.BulkEncoder(ids, read, write)
        assert enc.encode([x for row in rows for x in row]) == bp.encode_bulk(ids, read, write, rows if write else ())
    # the reference vector through the fast path
    enc = bp.BulkEncoder([1, 2], [S["present_position"], S["present_velocity"]], [S["goal_iq"]])
    assert enc.encode([0.5, -0.5]) == h("FF FF FE 11 12 02 21 09 08 03 01 00 00 00 3F 02 00 00 00 BF A6")
    with pytest.raises(ValueError):
        enc.encode([0.5])
