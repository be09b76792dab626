"""The BEAR chain emulator against a client this package's protocol module did not build: the PyBEAR-style
independent packer of the benchmark (struct only, PyBEAR's transaction rules). Behaviour only; the turnaround
figures are in ``bruce bench hw`` (pybear_style). Deadlines here are hang guards, not assertions.
"""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from bruce.bench.hw import PyBearStyleClient
from bruce.hw import bear_protocol as bp
from bruce.hw.bear_emulator import BearChainEmulator
from bruce.hw.physics import RigidRotors

GUARD = 0.5  # s: hang guard of every wait (a loaded 2-core machine)
POS, VEL, IQ = 0x09, 0x08, 0x07
TE, GOAL_POS, GOAL_VEL = 0x00, 0x05, 0x04
CFG_ID, CFG_MODE, LIM_VMAX, LIM_PMIN, LIM_PMAX = 0x00, 0x01, 0x15, 0x16, 0x17


def frozen(n):
    r = RigidRotors(n, p0=0.1 * np.arange(1, n + 1))
    r.frozen = True
    return r


def f32(x):
    return struct.pack("<f", x)


def u32(x):
    return struct.pack("<I", x)


@pytest.fixture
def chain():
    with BearChainEmulator(list(range(1, 11)), physics=frozen(10)) as emu:
        cl = PyBearStyleClient(emu.port, ping_timeout_s=GUARD, bulk_timeout_s=GUARD, read_timeout_s=GUARD,
                               bulk_attempts=1, read_attempts=1)
        yield emu, cl
        cl.close()
        assert emu.error is None


def test_independent_packer_matches_the_reference_vectors():
    assert PyBearStyleClient.packet(1, 0x01).hex(" ") == "ff ff 01 02 01 fb"
    assert PyBearStyleClient.packet(1, 0x03, b"\x05" + f32(1.0)).hex(" ") == "ff ff 01 07 03 05 00 00 80 3f 30"
    cl = PyBearStyleClient.__new__(PyBearStyleClient)
    assert cl.bulk_packet([1, 2], bytes((POS, VEL))).hex(" ") == "ff ff fe 08 12 02 20 09 08 01 02 b1"
    assert cl.bulk_packet([1, 2], bytes((POS, VEL)), b"\x03", [f32(0.5), f32(-0.5)]).hex(" ") == \
        "ff ff fe 11 12 02 21 09 08 03 01 00 00 00 3f 02 00 00 00 bf a6"


def test_ping_read_and_the_10x3_bulk(chain):
    emu, cl = chain
    err, data = cl.ping(4)
    assert err == 0x80 and len(data) == 4
    ids = list(range(1, 11))
    res = cl.bulk(ids, cl.bulk_packet(ids, bytes((POS, VEL, IQ))), 3)
    assert [r[0] for r in res] == ids and all(r[1] == 0x80 for r in res)
    for k, (_, _, data) in enumerate(res):
        p, v, i = struct.unpack("<fff", data)
        assert p == pytest.approx(0.1 * (k + 1), rel=1e-6) and v == 0.0 and i == 0.0
    err, data = cl.read(3, bytes((CFG_MODE, LIM_PMAX)), cfg=True)
    assert err == 0x80 and struct.unpack("<If", data) == (0, pytest.approx(8 * np.pi))
    assert cl.failures == dict.fromkeys(cl.failures, 0)


def test_id_change_takes_effect_at_once(chain):
    emu, cl = chain
    cl.write(3, [(CFG_ID, u32(20))], cfg=True)
    cl.write(20, [(LIM_VMAX, f32(7.0))], cfg=True)  # the next packet already uses the new ID
    assert cl.ping(20)[0] == 0x80
    assert cl.ping(3) is None
    assert emu.motor(20).c("limit_velocity_max") == pytest.approx(7.0) and emu.motor(20).slot == 2
    res = cl.bulk([1, 2, 20], cl.bulk_packet([1, 2, 20], bytes((POS,))), 1)
    assert [r[0] for r in res] == [1, 2, 20]
    assert struct.unpack("<f", res[2][2])[0] == pytest.approx(0.3, rel=1e-6)  # same motor, same position
    cl.write(20, [(CFG_ID, u32(0xFD))], cfg=True)  # outside 0..0xFC: ignored
    assert cl.ping(20)[0] == 0x80


def test_two_motors_with_one_id_collide(chain):
    emu, cl = chain
    cl.write(2, [(CFG_ID, u32(1))], cfg=True)
    r = cl.ping(5)
    assert r is not None  # the others are unaffected
    cl.ping(1)  # both answer in the same slot: the host reads their bytewise AND
    assert emu.collisions >= 1
    res = cl.bulk([1, 3], cl.bulk_packet([1, 3], bytes((POS,))), 1)
    assert res is None  # the two position replies differ: the overlapped packet fails its checksum


def test_position_limit_sets_joint_limit_and_damps(chain):
    emu, cl = chain
    cl.write(4, [(TE, u32(1))])
    assert struct.unpack("<I", cl.read(4, bytes((TE,)))[1])[0] == 1
    cl.write(4, [(LIM_PMAX, f32(0.2))], cfg=True)  # motor 4 sits at 0.4 rad
    err, data = cl.read(4, bytes((TE,)))
    assert err == 0x80 | bp.ErrBit.JOINT_LIMIT and struct.unpack("<I", data)[0] == 3  # damping
    cl.write(4, [(TE, u32(0))])  # still outside: the bit stays
    assert cl.read(4, bytes((TE,)))[0] & bp.ErrBit.JOINT_LIMIT
    cl.write(4, [(LIM_PMAX, f32(1.0))], cfg=True)
    cl.write(4, [(TE, u32(0))])
    assert cl.read(4, bytes((TE,)))[0] == 0x80
    # mode 3 does not enforce the limits (manual)
    cl.write(5, [(CFG_MODE, u32(3)), (LIM_PMAX, f32(0.2))], cfg=True)
    cl.write(5, [(TE, u32(1))])
    err, data = cl.read(5, bytes((TE,)))
    assert err == 0x80 and struct.unpack("<I", data)[0] == 1
    assert emu.limit_trips == 1


def test_position_and_velocity_goals_are_clamped_into_the_limits(chain):
    emu, cl = chain
    cl.write(1, [(CFG_MODE, u32(2)), (LIM_PMIN, f32(-0.5)), (LIM_PMAX, f32(0.5))], cfg=True)
    cl.write(2, [(CFG_MODE, u32(1)), (LIM_VMAX, f32(10.0))], cfg=True)
    cl.write(1, [(GOAL_POS, f32(2.0)), (TE, u32(1))])
    cl.write(2, [(GOAL_VEL, f32(-50.0)), (TE, u32(1))])
    cl.ping(1)  # the writes are done once the ping is answered (one thread, in order)
    with emu._lock:
        d = emu._drive()
    assert d.p_ref[0] == pytest.approx(0.5) and d.v_ref[1] == pytest.approx(-10.0)


def test_partial_and_unknown_bulks(chain):
    emu, cl = chain
    # an ID not on the chain: the others answer back to back in list order, no gap (PyBEAR's equal slices then
    # fail on the short stream; bruce's driver matches replies by ID)
    got = cl.bulk([1, 42, 3], cl.bulk_packet([1, 42, 3], bytes((POS,))), 1)
    assert got is None and cl.failures["bulk_none"] == 1
    cl.ser.reset_input_buffer()
    cl._send(cl.bulk_packet([1, 42, 3], bytes((POS,))))
    assert cl._wait(2 * 10, time.perf_counter_ns(), GUARD)
    stream = cl.ser.read(100)
    assert [fr.ident for fr in bp.FrameParser().feed(stream)] == [1, 3]
    # a truncated bulk followed by a ping: the parser resynchronises on the ping
    full = cl.bulk_packet([1, 2], bytes((POS,)))
    cl._send(full[:7] + PyBearStyleClient.packet(2, 0x01))
    assert cl._wait(10, time.perf_counter_ns(), GUARD)
    assert [fr.ident for fr in bp.FrameParser().feed(cl.ser.read(100))] == [2]
    # LEN inconsistent with M, R, W: ignored by every motor
    bad = bytearray(full)
    bad[5] = 3  # says 3 motors, lists 2
    bad[-1] = (~sum(bad[2:-1])) & 0xFF
    assert cl.bulk([1, 2, 3], bytes(bad), 1) is None
    # an unknown status register in a bulk read: zeros and the Communication warning, for that exchange only
    res = cl.bulk([1, 2], cl.bulk_packet([1, 2], bytes((POS, 0x3F))), 2)
    assert [r[1] for r in res] == [0x81, 0x81] and all(r[2][4:] == b"\0\0\0\0" for r in res)
    assert cl.ping(1)[0] == 0x80
    # write-only bulk: no reply at all
    emu.tx_log = []
    cl._send(cl.bulk_packet([1, 2], b"", b"\x03", [f32(0.1), f32(0.2)]))
    assert cl.ping(2)[0] == 0x80
    assert len(emu.tx_log) == 1  # the ping's reply only
    assert emu.motor(2).s("goal_iq") == pytest.approx(0.2)


def test_reply_first_answers_from_the_last_sample_then_advances():
    with BearChainEmulator([1, 2], physics=frozen(2), reply_first=True) as emu:
        cl = PyBearStyleClient(emu.port, ping_timeout_s=GUARD, bulk_timeout_s=GUARD, read_timeout_s=GUARD,
                               bulk_attempts=1, read_attempts=1)
        res = cl.bulk([1, 2], cl.bulk_packet([1, 2], bytes((POS,)), b"\x03", [f32(0.5), f32(-0.5)]), 1)
        assert [struct.unpack("<f", r[2])[0] for r in res] == [pytest.approx(0.1), pytest.approx(0.2)]
        assert cl.ping(1)[0] == 0x80  # the write and the physics step after the reply are done by now
        assert emu.motor(2).s("goal_iq") == -0.5
        cl.close()
        assert emu.error is None
