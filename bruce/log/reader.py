"""Read a bruce recording (MCAP, :mod:`bruce.log.format`) into numpy arrays, one per segment.

The file is read front to back with the ``mcap`` package's stream reader (chunk CRCs checked); a file without footer
(the recorder was killed) gives everything up to its last complete chunk and is flagged ``truncated``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bruce.errors import UserError
from bruce.log import format as fmt


@dataclass
class Channel:
    """Every recorded write of one segment, in recording order.

    ``records``: structured array of the segment's dtype; ``seq``: sequence numbers (mod 2**32, as recorded);
    ``t_ns``: writer stamps (ns, monotonic or simulated); ``log_ns``: recorder wall clock (Unix ns).
    """

    topic: str
    segment: str
    schema: fmt.SchemaInfo
    records: np.ndarray
    seq: np.ndarray
    t_ns: np.ndarray
    log_ns: np.ndarray

    def __len__(self) -> int:
        return len(self.seq)

    def gaps(self) -> tuple[int, int, int]:
        """``(missed writes, gap events, restarts)`` from the sequence numbers (+2 per write; a decrease is a
        restart of the segment, not a gap)."""
        if len(self.seq) < 2:
            return 0, 0, 0
        d = (np.diff(self.seq.astype(np.int64)) % fmt.SEQ_MOD).astype(np.int64)
        restart = d >= fmt.SEQ_MOD // 2  # went backwards: a new segment of the same name
        jump = (d > 2) & ~restart
        return int(np.sum(d[jump] // 2 - 1)), int(np.sum(jump)), int(np.sum(restart))


@dataclass
class Log:
    """A recording: its channels by segment name, the recorder's metadata, whether the file was cut short."""

    path: str
    channels: dict[str, Channel]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False
    chunks: int = 0
    corrupt_chunks: int = 0
    recorded: list[str] = field(default_factory=list)  # every segment in the file (also those not loaded)
    bad_channels: dict[str, str] = field(default_factory=dict)  # topic -> why it was skipped (unreadable schema)

    def channel(self, segment: str) -> Channel:
        try:
            return self.channels[segment]
        except KeyError:
            raise UserError(f"{self.path}: no segment {segment!r} recorded (segments: "
                            f"{', '.join(self.recorded or self.channels) or 'none'})") from None


def open_mcap(path: str) -> Any:
    """Open ``path`` for reading after checking it exists and starts with the MCAP magic (UserError otherwise)."""
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not an MCAP file")
    try:
        f = open(path, "rb")
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    if f.read(8) != b"\x89MCAP0\r\n":
        f.close()
        raise UserError(f"{path}: not an MCAP file (bad magic)")
    f.seek(0)
    return f


def read_log(path: str, segments: list[str] | None = None, payload: bool = True) -> Log:
    """Every message of the recording at ``path`` (``segments``: only these), decoded to numpy arrays.

    ``payload=False``: keep only sequence numbers and times (``records`` left empty): what ``info`` needs, without
    holding the data of a long recording in memory.

    The file is read front to back with mcap's stream reader; every chunk's CRC is checked and a corrupt chunk is
    skipped (``Log.corrupt_chunks``). A file that ends before its footer (recorder killed) gives everything up to
    the last complete record, with ``truncated=True``. Raises UserError (one line) for a missing file, a file that
    is not MCAP, or an MCAP without bruce channels.
    """
    from mcap.records import Chunk, Footer, Metadata
    from mcap.stream_reader import StreamReader

    f = open_mcap(path)
    raw: dict[int, list[tuple[bytes, int, int, int]]] = {}
    chans: dict[int, Any] = {}
    schemas: dict[int, Any] = {}
    meta: dict[str, dict[str, str]] = {}
    truncated = True
    chunks = corrupt = 0
    want = None if segments is None else set(segments)
    try:
        sr = StreamReader(f, emit_chunks=True)
        try:
            for rec in sr.records:
                if isinstance(rec, Chunk):
                    chunks += 1
                    if not _read_chunk(rec, schemas, chans, raw, payload, want):
                        corrupt += 1
                elif isinstance(rec, Metadata):
                    meta[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    truncated = False
                else:
                    _take(rec, schemas, chans, raw, payload, want)
        except Exception:  # noqa: BLE001 - cut short (crash) or garbage: keep what was read before
            truncated = True
    finally:
        f.close()
    out: dict[str, Channel] = {}
    recorded: set[str] = set()
    bad: dict[str, str] = {}
    for cid, ch in chans.items():
        if ch.message_encoding != fmt.MESSAGE_ENCODING:
            continue
        sc = schemas.get(ch.schema_id)
        if sc is None or sc.encoding != fmt.SCHEMA_ENCODING:
            continue
        try:  # one unreadable schema skips its channel (listed in Log.bad_channels), never the whole file
            info = fmt.parse_schema(sc.data)
        except (ValueError, KeyError, TypeError) as e:
            bad[ch.topic] = str(e).splitlines()[0][:120] if str(e) else type(e).__name__
            continue
        recorded.add(info.segment)
        if segments is not None and info.segment not in segments:
            continue
        msgs = raw.get(cid, [])
        try:
            out_ch = _decode(ch.topic, info, msgs)
        except (ValueError, TypeError) as e:
            bad[ch.topic] = str(e).splitlines()[0][:120]
            continue
        if info.segment in out:  # the same segment re-created with another dtype: keep the longer channel
            if len(out[info.segment]) >= len(out_ch):
                continue
        out[info.segment] = out_ch
    if not out and not chans:
        raise UserError(f"{path}: MCAP file without any channel" + (" (truncated before its first chunk)"
                                                                      if truncated else ""))
    if not out and segments is None:
        why = f" ({len(bad)} channel(s) with an unreadable schema: {next(iter(bad.values()))})" if bad else ""
        raise UserError(f"{path}: not a bruce recording (no readable {fmt.MESSAGE_ENCODING} channel){why}")
    return Log(path, dict(sorted(out.items())), meta, truncated, chunks, corrupt, sorted(recorded), bad)


def _take(rec: Any, schemas: dict, chans: dict, raw: dict, payload: bool, want: set[str] | None) -> None:
    from mcap.records import Channel as McapChannel
    from mcap.records import Message, Schema

    if isinstance(rec, Schema):
        schemas[rec.id] = rec
    elif isinstance(rec, McapChannel):
        chans[rec.id] = rec
    elif isinstance(rec, Message) and rec.channel_id in chans:  # (a message of an unknown channel is dropped)
        if want is not None and chans[rec.channel_id].topic.rsplit("/", 1)[-1] not in want:
            return
        data = rec.data if payload else None
        raw.setdefault(rec.channel_id, []).append((data, rec.sequence, rec.publish_time, rec.log_time))


def _read_chunk(chunk: Any, schemas: dict, chans: dict, raw: dict, payload: bool,
                want: set[str] | None) -> bool:
    """Take the records of one chunk; False (nothing taken) if it fails its CRC or does not decode."""
    from mcap.stream_reader import breakup_chunk

    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001 - corrupt chunk (CRC, decompression, record framing)
        return False
    for r in records:
        _take(r, schemas, chans, raw, payload, want)
    return True


def _decode(topic: str, info: fmt.SchemaInfo, msgs: list[tuple[bytes | None, int, int, int]]) -> Channel:
    dt = info.dtype
    if msgs and msgs[0][0] is None:  # payload not kept
        good = msgs
        records = np.zeros(0, dt)
    else:
        good = [m for m in msgs if m[0] is not None and len(m[0]) == dt.itemsize]
        records = np.frombuffer(b"".join(m[0] for m in good), dtype=dt) if good else np.zeros(0, dt)
    return Channel(topic, info.segment, info, records,
                   np.array([m[1] for m in good], dtype=np.uint32),
                   np.array([m[2] for m in good], dtype=np.int64),
                   np.array([m[3] for m in good], dtype=np.int64))


def recorder_stats(log: Log) -> dict[str, Any] | None:
    """The stats the recorder stored on a clean stop (None for a truncated file)."""
    m = log.metadata.get(fmt.META_STATS)
    if not m or "json" not in m:
        return None
    try:
        return json.loads(m["json"])
    except ValueError:
        return None
