"""``bruce log info``: what a recording holds - segments, message counts, rates, sequence gaps, duration."""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.log.reader import Log, recorder_stats


def _rate(t: np.ndarray) -> float | None:
    """Write rate [Hz] from the stamps ``t`` (ns, in recording order): 1 / median interval, so that a stamp from
    another clock (a final record stamped with monotonic time after a simulated run) does not distort it. None for
    fewer than 2 messages or no positive interval."""
    if len(t) < 2:
        return None
    d = np.diff(np.asarray(t, dtype=np.int64))
    d = d[d > 0]
    if len(d) == 0:
        return None
    return 1e9 / float(np.median(d))


def info(log: Log) -> dict[str, Any]:
    """Summary of ``log``.

    Per segment: ``messages``; ``rate_hz`` (1 / median interval) over the writer's stamps (``t_ns``: simulated time in a lockstep run,
    monotonic time otherwise) and ``rate_hz_wall`` over the recorder's clock; ``gaps`` (writes missed: sequence
    jumps), ``gap_events``, ``restarts`` (segment re-created). Top level: ``gaps`` is the total of missed writes,
    ``duration_s`` the span of the recorder's clock, ``truncated`` whether the file was cut short (recorder killed),
    ``corrupt_chunks`` chunks skipped because they failed their CRC.
    """
    segs: dict[str, Any] = {}
    t_lo: list[int] = []
    t_hi: list[int] = []
    for name, ch in log.channels.items():
        gaps, events, restarts = ch.gaps()
        n = len(ch)
        if n:
            t_lo.append(int(ch.log_ns.min()))
            t_hi.append(int(ch.log_ns.max()))
        rate = _rate(ch.t_ns) if n else None
        segs[name] = {
            "schema": ch.schema.schema, "version": ch.schema.version, "hash": ch.schema.hash,
            "record_bytes": int(ch.schema.dtype.itemsize), "messages": n,
            "rate_hz": None if rate is None else round(rate, 3),
            "rate_hz_wall": None if (r := _rate(ch.log_ns)) is None else round(r, 3),
            "gaps": gaps, "gap_events": events, "restarts": restarts,
            "first_seq": int(ch.seq[0]) if n else None, "last_seq": int(ch.seq[-1]) if n else None,
            "t_first_ns": int(ch.t_ns[0]) if n else None, "t_last_ns": int(ch.t_ns[-1]) if n else None,
        }
    meta = log.metadata.get("bruce.recorder", {})
    return {
        "file": log.path,
        "namespace": meta.get("namespace"),
        "truncated": log.truncated,
        "chunks": log.chunks,
        "corrupt_chunks": log.corrupt_chunks,
        "bad_channels": dict(log.bad_channels),
        "duration_s": (max(t_hi) - min(t_lo)) / 1e9 if t_lo else 0.0,
        "messages": sum(s["messages"] for s in segs.values()),
        "gaps": sum(s["gaps"] for s in segs.values()),
        "segments": segs,
        "recorder": recorder_stats(log),
    }


def format_info(d: dict[str, Any]) -> str:
    """The human-readable form of :func:`info`."""
    lines = [f"{d['file']}: namespace {d['namespace'] or '?'}, {d['duration_s']:.2f} s, {d['messages']} messages, "
             f"{d['gaps']} gaps, {d['chunks']} chunks" + ("  (TRUNCATED: recorder did not finish the file)"
                                                          if d["truncated"] else "")
             + (f"  ({d['corrupt_chunks']} CORRUPT chunks skipped)" if d["corrupt_chunks"] else "")
             + "".join(f"\n  skipped channel {t}: {why}" for t, why in d.get("bad_channels", {}).items())]
    rows = [("SEGMENT", "SCHEMA", "MSGS", "RATE_HZ", "WALL_HZ", "GAPS", "RESTARTS")]
    for name, s in d["segments"].items():
        rows.append((name, f"{s['schema'] or 'ad-hoc'} v{s['version']}", str(s["messages"]),
                     "-" if s["rate_hz"] is None else f"{s['rate_hz']:.1f}",
                     "-" if s["rate_hz_wall"] is None else f"{s['rate_hz_wall']:.1f}", str(s["gaps"]),
                     str(s["restarts"])))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join(lines)
