"""Recording a remote robot to MCAP through its Zenoh bridge (``bruce bridge record``, ``bruce.bridge.remote_record``).

File layout (MCAP, chunked): one channel per segment, topic ``bruce/<robot>/<segment>`` (the Zenoh key),
message encoding ``bruce-record/1``: the message data is the record's raw bytes as published; the channel's schema
(encoding ``bruce-record/1``) is the schema JSON of :func:`bruce.bridge.wire.schema_json` (dtype description,
hash, fields and units), so the file decodes without this package: ``numpy.frombuffer(data, dtype)``. Per message:
``log_time`` = our wall clock at arrival (ns since the Unix epoch), ``publish_time`` = the robot writer's ``t_ns``
(its monotonic or simulated clock), ``sequence`` = blackboard seq / 2 (mod 2^32). Channel metadata carries the
robot and the schema hash. The summary counts messages and sequence gaps per segment.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from bruce.errors import UserError

ENCODING = "bruce-record/1"


def remote_record(endpoint: str, path: str, *, robot: str | None = None, segments: tuple[str, ...] | None = None,
                  duration: float | None = None, stop: threading.Event | None = None, session: Any = None,
                  timeout: float = 3.0) -> dict[str, Any]:
    """Record until ``duration`` s pass, ``stop`` is set, or Ctrl-C; returns a summary (messages, gaps per segment).

    ``segments``: None = every segment the bridge publishes (from its ``_bridge/ls`` answer).
    ``session``: an open Zenoh session to use instead of connecting to ``endpoint``.
    """
    from mcap.writer import CompressionType, Writer

    from bruce.bridge import wire
    from bruce.bridge.remote import Received, RemoteRobot

    with RemoteRobot(endpoint, robot, session=session, timeout=timeout) as rr:
        info = rr.ls(timeout=timeout)[0]
        rr.robot = info["robot"]
        published = [s["name"] for s in info["segments"] if s.get("published")]
        todo = list(published if segments is None else segments)
        if not todo:
            raise UserError(f"the bridge of {rr.robot!r} publishes no segment that exists")
        lock = threading.Lock()
        counts: dict[str, int] = {}
        with open(path, "wb") as f:
            w = Writer(f, compression=CompressionType.NONE)
            w.start(profile="", library="bruce.bridge.record")
            channels: dict[str, int] = {}
            schemas = {}
            for seg in todo:
                sch = rr.schema(seg, None, timeout)
                raw = wire.schema_json(sch.robot, seg, sch.dtype, sch.name, sch.version, sch.rate_hz)
                sid = w.register_schema(f"bruce.{sch.name or seg}.v{sch.version}", ENCODING, raw)
                channels[seg] = w.register_channel(wire.data_key(sch.robot, seg), ENCODING, sid,
                                                   {"robot": sch.robot, "schema_hash": sch.hash.hex()})
                schemas[seg] = sch
                counts[seg] = 0

            def on(r: Received) -> None:
                with lock:
                    if w is None:
                        return
                    w.add_message(channels[r.segment], time.time_ns(), r.record.tobytes(), int(r.t_ns),
                                  (r.seq // 2) & 0xFFFFFFFF)
                    counts[r.segment] += 1

            subs = [rr.subscribe(seg, schemas[seg], callback=on) for seg in todo]
            t_end = None if duration is None else time.monotonic() + duration
            try:
                while (t_end is None or time.monotonic() < t_end) and not (stop is not None and stop.is_set()):
                    time.sleep(0.05)
            except KeyboardInterrupt:
                pass
            finally:
                for s in subs:
                    s.close()
                with lock:
                    w.finish()
                    w = None  # type: ignore[assignment]
        stats = {s.segment: s.stats() for s in subs}
    return {"robot": info["robot"], "file": path, "messages": sum(counts.values()),
            "segments": {k: {"messages": counts[k], "gaps": stats[k]["gaps"], "mismatched": stats[k]["mismatched"]}
                         for k in todo}}
