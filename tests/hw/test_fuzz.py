"""Fuzzing the BEAR and IMU parsers (hypothesis): random and mutated byte streams, including frames that carry a
valid checksum but are wrong in content. Properties: no exception escapes; nothing is accepted that was not sent
(single-byte corruption is always caught); valid frames behind garbage are always recovered."""

from __future__ import annotations

import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bruce.hw import bear_protocol as bp
from bruce.hw import imu_protocol as ip

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
REGS = [bp.STAT["present_position"], bp.STAT["present_velocity"], bp.STAT["present_iq"]]
floats32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    idx = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(idx, idx[1:])]


@st.composite
def bear_replies(draw):
    """A list of valid 3-register status packets with distinct IDs 1..10."""
    ids = draw(st.lists(st.integers(1, 10), min_size=1, max_size=6, unique=True))
    return [bp.encode_status_values(i, 0x80 | draw(st.integers(0, 0x7F)), REGS,
                                    [draw(floats32) for _ in REGS]) for i in ids]


def parse_all(parser, chunks):
    out = []
    for c in chunks:
        out += parser.feed(c)
    return out


@FUZZ
@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=8))
def test_bear_parser_random_bytes(data, cuts):
    p = bp.FrameParser()
    for fr in parse_all(p, chunked(data, cuts)):
        enc = fr.encode()
        assert enc in data  # everything accepted is a checksum-valid packet really present in the stream


@FUZZ
@given(bear_replies(), st.lists(st.binary(max_size=20).map(lambda b: b.replace(b"\xff", b"\x00")), min_size=1,
                                max_size=8), st.lists(st.integers(0, 10_000), max_size=8))
def test_bear_parser_recovers_frames_behind_garbage(frames, garbage, cuts):
    stream = b"".join(garbage[k % len(garbage)] + f for k, f in enumerate(frames)) + garbage[0]
    got = parse_all(bp.FrameParser(), chunked(stream, cuts))
    assert [g.encode() for g in got] == frames


@FUZZ
@given(bear_replies(), st.integers(0, 10_000), st.integers(1, 255), st.lists(st.integers(0, 10_000), max_size=8))
def test_bear_single_corruption_never_accepted(frames, pos, xor, cuts):
    """One corrupted byte anywhere: the accepted set (after the driver's semantic checks) is a subset of what was
    sent, and the corrupted frame itself is never accepted in altered form."""
    stream = bytearray(b"".join(frames))
    pos %= len(stream)
    stream[pos] ^= xor
    p = bp.FrameParser()
    seen: set[int] = set()
    for fr in parse_all(p, chunked(bytes(stream), cuts)):
        if bp.classify_status(fr, len(REGS), range(1, 11), seen) == bp.REPLY_OK:
            seen.add(fr.ident)
            assert fr.encode() in frames


@st.composite
def bad_but_checksummed(draw):
    """Status packets with a valid checksum but wrong content: length, ID outside the set, ERR bit 7 clear."""
    kind = draw(st.sampled_from(["short", "long", "id", "err"]))
    vals = [draw(floats32) for _ in REGS]
    data = b"".join(struct.pack("<f", v) for v in vals)
    if kind == "short":
        return bp.encode_status(draw(st.integers(1, 10)), 0x80, data[: draw(st.integers(0, 11))])
    if kind == "long":
        return bp.encode_status(draw(st.integers(1, 10)), 0x80, data + draw(st.binary(min_size=1, max_size=8)))
    if kind == "id":
        return bp.encode_status(draw(st.integers(11, 0xFE)), 0x80, data)
    return bp.encode_status(draw(st.integers(1, 10)), draw(st.integers(0, 0x7F)), data)


@FUZZ
@given(st.lists(bad_but_checksummed(), min_size=1, max_size=6), bear_replies())
def test_bear_valid_checksum_wrong_content_rejected(bad, good):
    p = bp.FrameParser()
    stream = b"".join(bad) + b"".join(good)
    seen: set[int] = set()
    accepted = []
    reasons = []
    for fr in p.feed(stream):
        r = bp.classify_status(fr, len(REGS), range(1, 11), seen)
        reasons.append(r)
        if r == bp.REPLY_OK:
            seen.add(fr.ident)
            accepted.append(fr.encode())
    assert accepted == good
    assert reasons.count(bp.REPLY_OK) == len(good) and len(reasons) >= len(bad) + len(good) - 0


# ---------------------------------------------------------------------------------------------------------- IMU
@st.composite
def imu_frames(draw):
    n = draw(st.integers(1, 6))
    out = []
    for _ in range(n):
        acc = tuple(draw(floats32) for _ in range(3))
        gyro = tuple(draw(floats32) for _ in range(3))
        contact = tuple(draw(st.booleans()) for _ in range(4))
        out.append(ip.encode_frame(acc, gyro, contact, calibration=draw(st.booleans())))
    return out


@FUZZ
@given(st.binary(max_size=800), st.lists(st.integers(0, 10_000), max_size=8))
def test_imu_parser_random_bytes(data, cuts):
    p = ip.ImuParser()
    for fr in parse_all(p, chunked(data, cuts)):
        assert ip.encode_frame(fr.acc, fr.gyro, fr.contact, fr.calibration) in data


@FUZZ
@given(imu_frames(), st.lists(st.binary(max_size=40).map(lambda b: b.replace(b"\xff", b"\x00")), min_size=1,
                              max_size=6), st.lists(st.integers(0, 10_000), max_size=8))
def test_imu_parser_recovers_frames_behind_garbage(frames, garbage, cuts):
    stream = b"Pinging IMU ...\r\n" + b"".join(garbage[k % len(garbage)] + f for k, f in enumerate(frames))
    got = parse_all(ip.ImuParser(), chunked(stream, cuts))
    assert [ip.encode_frame(g.acc, g.gyro, g.contact, g.calibration) for g in got] == frames


@FUZZ
@given(imu_frames(), st.integers(0, 10_000), st.integers(1, 255))
def test_imu_single_corruption_never_accepted(frames, pos, xor):
    stream = bytearray(b"".join(frames))
    pos %= len(stream)
    stream[pos] ^= xor
    for fr in ip.ImuParser().feed(bytes(stream)):
        assert ip.encode_frame(fr.acc, fr.gyro, fr.contact, fr.calibration) in frames


@FUZZ
@given(st.integers(0, 255), st.binary(min_size=24, max_size=24), imu_frames())
def test_imu_valid_checksum_wrong_content(contact_byte, payload, good):
    """Frames with a correct checksum whose contact byte is invalid or whose floats are not finite: rejected."""
    vals = struct.unpack("<6f", payload)
    cb_ok = contact_byte == 0xFF or (contact_byte & 0x80 and not contact_byte & 0x70)
    finite = all(v == v and abs(v) != float("inf") for v in vals)
    body = bytes((27,)) + payload + bytes((contact_byte,))
    fr = bytes((0xFF,)) + body + bytes((ip.frame_checksum(body), 0xFE))
    got = ip.ImuParser().feed(fr + b"".join(good))
    n_good = len(good)
    if cb_ok and finite:
        assert len(got) == n_good + 1
    else:
        assert [ip.encode_frame(g.acc, g.gyro, g.contact, g.calibration) for g in got] == good
