"""``bruce log repair`` after a damaged chunk length: every intact chunk is recovered (#19)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from bruce.log import format as fmt
from bruce.log.reader import read_log
from bruce.log.repair import repair
from bruce.shm.schemas import SENSE

N = 3000


def write_file(path: str, n: int = N, chunk_size: int = 4000, finish: bool = True) -> None:
    """A bruce recording of ``n`` sense records (seq 2, 4, ...) in many small chunks, without a blackboard."""
    from mcap.writer import CompressionType, Writer

    f = open(path, "wb")
    w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
    w.start(profile=fmt.PROFILE, library="test")
    cid = fmt.register_channels(w, "raw", "t", "sense", SENSE.dtype, SENSE.name, SENSE.version, {}, {})
    rec = SENSE.zeros()
    for k in range(1, n + 1):
        rec["tick"] = k
        rec["accel"] = [0.0, 0.0, k]
        w.add_message(cid, k * 1000, rec.tobytes(), k * 2_000_000, 2 * k)
    if finish:
        w.finish()
    else:
        w.flush()  # end the last chunk, no summary: as a killed recorder leaves it
    f.close()


def chunk_offsets(data: bytes) -> list[int]:
    """Offsets of the chunk records, walking the records of the data section."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            out.append(pos)
        if op == 0x0F:  # data end
            break
        pos += 9 + length
    return out


@pytest.mark.parametrize("finish", [True, False])
@pytest.mark.parametrize("how", ["longer", "shorter", "huge"])
def test_repair_recovers_every_intact_chunk_after_a_damaged_length(tmp_path, finish, how):
    """Attack: one damaged chunk length field; repair kept 956 of 2990 messages (all before it)."""
    src = str(tmp_path / "in.mcap")
    write_file(src, finish=finish)
    data = bytearray(open(src, "rb").read())
    chunks = chunk_offsets(bytes(data))
    assert len(chunks) >= 10
    victim = chunks[2]
    (length,) = struct.unpack_from("<Q", data, victim + 1)
    new = {"longer": length + 777, "shorter": length - 333, "huge": 1 << 60}[how]
    struct.pack_into("<Q", data, victim + 1, new)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = str(tmp_path / "fixed.mcap")
    d = repair(str(bad), out)
    log = read_log(out)
    seq = log.channel("sense").seq.astype(np.int64)
    per_chunk = N / len(chunks)
    assert d["damaged_regions"] >= 1
    assert len(seq) >= N - 2 * per_chunk, (len(seq), N, len(chunks))  # only the damaged chunk (and its neighbour
    assert np.all(np.diff(seq) > 0) and seq[-1] == 2 * N                # for "longer") is lost; order kept
    rec = log.channel("sense").records
    assert np.all(rec["accel"][:, 2] * 2 == seq)                        # payloads intact


def test_repair_of_an_intact_file_keeps_everything(tmp_path):
    src = str(tmp_path / "in.mcap")
    write_file(src, n=500)
    d = repair(src, str(tmp_path / "out.mcap"))
    assert d["messages"] == 500 and d["corrupt_chunks"] == 0 and d["skipped_bytes"] == 0 and d["complete_input"]
