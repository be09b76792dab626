"""``bruce log repair``: rewrite a recording cut short by a crash into a complete MCAP (summary, index, footer).

Everything the stream reader can read is kept (every completed chunk, CRC-checked; corrupt chunks are dropped), with
the original schemas, channels, metadata, times and sequence numbers, so that seeking readers (``mcap`` tools,
``mcap.reader.make_reader``, Foxglove) open the result.
"""

from __future__ import annotations

import os
from typing import Any

from bruce.errors import UserError
from bruce.log import format as fmt
from bruce.log.reader import open_mcap


def repair(src: str, dst: str) -> dict[str, Any]:
    """Copy every readable record of ``src`` into a new complete MCAP ``dst``; returns what was copied."""
    from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap.writer import Writer

    if os.path.abspath(src) == os.path.abspath(dst):
        raise UserError(f"{dst}: write the repaired file to another path than the input")
    d = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(d):
        raise UserError(f"{dst}: directory {d} does not exist")
    f = open_mcap(src)
    out = open(dst, "wb")
    w = Writer(out)
    w.start(profile=fmt.PROFILE, library="bruce.log.repair")
    sids: dict[int, int] = {}
    cids: dict[int, int] = {}
    stats = {"messages": 0, "chunks": 0, "corrupt_chunks": 0, "metadata": 0, "complete_input": False}

    def take(r: Any) -> None:
        if isinstance(r, Schema) and r.id not in sids:
            sids[r.id] = w.register_schema(r.name, r.encoding, r.data)
        elif isinstance(r, Channel) and r.id not in cids:
            cids[r.id] = w.register_channel(r.topic, r.message_encoding, sids.get(r.schema_id, 0), r.metadata)
        elif isinstance(r, Message) and r.channel_id in cids:
            w.add_message(cids[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)
            stats["messages"] += 1

    try:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    stats["chunks"] += 1
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception:  # noqa: BLE001 - corrupt chunk: dropped
                        stats["corrupt_chunks"] += 1
                        continue
                    for r in inner:
                        take(r)
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                    stats["metadata"] += 1
                elif isinstance(rec, Footer):
                    stats["complete_input"] = True
                else:
                    take(rec)
        except Exception:  # noqa: BLE001 - the input ends (crash) or turns to garbage here
            pass
        w.finish()
    finally:
        out.close()
        f.close()
    return {"input": src, "output": dst, **stats}
