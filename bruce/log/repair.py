"""``bruce log repair``: rewrite a recording cut short by a crash into a complete MCAP (summary, index, footer).

Everything readable is kept (every intact chunk, CRC-checked), with the original schemas, channels, metadata, times
and sequence numbers, so that seeking readers (``mcap`` tools, ``mcap.reader.make_reader``, Foxglove) open the
result. The input is walked record by record (opcode, length, body); a record that does not parse -- a damaged
length field sends a stream reader into the middle of the data, and it used to give up there with most of the file
unread -- is skipped by resynchronising on the next position where an intact chunk (its CRC checks) starts. Channels
are registered from wherever they appear (a chunk, or the summary section at the end), so messages of a channel
whose first chunk was damaged are still kept when its definition is found elsewhere.
"""

from __future__ import annotations

import io
import os
import struct
from typing import Any

from bruce.errors import UserError
from bruce.log import format as fmt
from bruce.log.reader import open_mcap

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_CHUNK, OP_DATA_END = 0x01, 0x02, 0x06, 0x0F
MAX_OPCODE = 0x10


def _parse_one(data: bytes, pos: int) -> tuple[Any, int] | None:
    """The record at ``pos`` and the position after it, or None if no valid record starts there (a chunk must
    also pass its CRC)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, breakup_chunk

    if pos + 9 > len(data):
        return None
    op = data[pos]
    (length,) = struct.unpack_from("<Q", data, pos + 1)
    if not 1 <= op <= MAX_OPCODE or pos + 9 + length > len(data):
        return None
    end = pos + 9 + length
    recs = []
    try:  # the stream reader yields the record, then raises EndOfFile at the end of this one-record stream
        for r in StreamReader(io.BytesIO(data[pos:end]), skip_magic=True, emit_chunks=True).records:
            recs.append(r)
    except Exception:  # noqa: BLE001 - EndOfFile after the record, or not a record at all
        pass
    if len(recs) != 1:
        return None
    r = recs[0]
    if isinstance(r, Chunk):
        try:
            r = ("chunk", breakup_chunk(r, validate_crc=True))
        except Exception:  # noqa: BLE001 - damaged chunk (CRC, compression, framing)
            return None
    return r, end


def _resync(data: bytes, pos: int) -> int:
    """The next position after ``pos`` where an intact chunk starts (len(data) if none)."""
    p = pos + 1
    while True:
        p = data.find(b"\x06", p)
        if p < 0:
            return len(data)
        got = _parse_one(data, p)
        if got is not None and isinstance(got[0], tuple):
            return p
        p += 1


def repair(src: str, dst: str) -> dict[str, Any]:
    """Copy every readable record of ``src`` into a new complete MCAP ``dst``; returns what was copied
    (``messages``, ``chunks`` kept, ``corrupt_chunks`` / ``skipped_bytes`` for what was damaged)."""
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.writer import Writer

    if os.path.abspath(src) == os.path.abspath(dst):
        raise UserError(f"{dst}: write the repaired file to another path than the input")
    d = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(d):
        raise UserError(f"{dst}: directory {d} does not exist")
    f = open_mcap(src)
    try:
        data = f.read()
    finally:
        f.close()
    stats = {"messages": 0, "chunks": 0, "corrupt_chunks": 0, "damaged_regions": 0, "skipped_bytes": 0, "metadata": 0,
             "complete_input": False}
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    messages: list[Any] = []
    metadata: list[Any] = []

    def take(r: Any) -> None:
        if isinstance(r, Schema):
            schemas.setdefault(r.id, r)
        elif isinstance(r, Channel):
            channels.setdefault(r.id, r)
        elif isinstance(r, Message):
            messages.append(r)

    pos = len(MAGIC)
    in_summary = False
    while pos < len(data):
        if data[pos:pos + len(MAGIC)] == MAGIC and pos + len(MAGIC) == len(data):
            break  # the trailing magic of a complete file
        got = _parse_one(data, pos)
        if got is None:
            nxt = _resync(data, pos)
            if data[pos] == OP_CHUNK:
                stats["corrupt_chunks"] += 1
            stats["damaged_regions"] += 1
            stats["skipped_bytes"] += nxt - pos
            pos = nxt
            continue
        r, pos = got
        if isinstance(r, tuple):
            stats["chunks"] += 1
            for x in r[1]:
                take(x)
        elif isinstance(r, Metadata):
            if not in_summary:
                metadata.append(r)
        elif isinstance(r, Footer):
            stats["complete_input"] = True
        else:
            if type(r).__name__ == "DataEnd":
                in_summary = True  # what follows repeats schemas/channels (kept if new) and indexes (dropped)
            take(r)
    with open(dst, "wb") as out:
        w = Writer(out)
        w.start(profile=fmt.PROFILE, library="bruce.log.repair")
        sids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in sorted(schemas.items())}
        cids = {cid: w.register_channel(c.topic, c.message_encoding, sids.get(c.schema_id, 0), c.metadata)
                for cid, c in sorted(channels.items())}
        for m in metadata:
            w.add_metadata(m.name, dict(m.metadata))
            stats["metadata"] += 1
        for m in messages:
            if m.channel_id in cids:
                w.add_message(cids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                stats["messages"] += 1
        w.finish()
    return {"input": src, "output": dst, **stats}
