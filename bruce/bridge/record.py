"""Recording a remote robot to MCAP through its Zenoh bridge (``bruce shm record --remote``, ``bruce bridge record``).

The file has the layout of a local recording (:mod:`bruce.log.format`, so ``bruce log info|plot|export`` read it):
one channel per segment, topic ``/<robot>/<segment>``, encodings ``bruce.numpy``, message data = the record's raw
bytes, ``sequence`` = blackboard seq mod 2^32, ``publish_time`` = the robot writer's ``t_ns``, ``log_time`` = our
wall clock at arrival; with ``encoding`` "both" (default) or "protobuf" also (only) the protobuf channel
``/<robot>/<segment>/pb`` that Foxglove, Lichtblick and PlotJuggler plot (:mod:`bruce.log.pbenc`). Differences from a local recording: only the segments the bridge publishes, at the bridge's
rate (``--rate`` decimates), and the recorder metadata says ``"source": "zenoh <endpoint>"``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from bruce.bridge.remote import Received, RemoteRobot
from bruce.errors import UserError
from bruce.log import format as fmt


def remote_record(endpoint: str, path: str, *, robot: str | None = None, segments: tuple[str, ...] | None = None,
                  duration: float | None = None, stop: threading.Event | None = None, session: Any = None,
                  timeout: float = 3.0, config_file: str | None = None, encoding: str = "both") -> dict[str, Any]:
    """Record until ``duration`` s pass, ``stop`` is set, or Ctrl-C; returns a summary (messages, gaps per segment).

    ``segments``: None = every segment the bridge publishes (from its ``_bridge/ls`` answer).
    ``session``: an open Zenoh session to use instead of connecting to ``endpoint``.
    """
    import json
    import socket

    from mcap.writer import CompressionType, Writer


    with RemoteRobot(endpoint, robot, session=session, timeout=timeout, config_file=config_file) as rr:
        info = rr.ls(timeout=timeout)[0]
        rr.robot = info["robot"]
        published = [s["name"] for s in info["segments"] if s.get("published")]
        todo = list(published if segments is None else segments)
        if not todo:
            raise UserError(f"the bridge of {rr.robot!r} publishes no segment that exists")
        lock = threading.Lock()
        counts: dict[str, int] = {}
        with open(path, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
            w.start(profile=fmt.PROFILE, library="bruce.bridge.record")
            w.add_metadata(fmt.META_RECORDER, {
                "namespace": rr.robot, "host": socket.gethostname(), "start_unix_ns": str(time.time_ns()),
                "format": f"{fmt.SCHEMA_ENCODING}/{fmt.FORMAT_VERSION}", "segments": ",".join(todo),
                "encoding": encoding,
                "source": f"zenoh {endpoint or 'session'}"})
            channels: dict[str, int] = {}
            schemas = {}
            encoders: dict[int, Any] = {}
            also: dict[int, list[tuple[int, Any]]] = {}
            for seg in todo:
                sch = rr.schema(seg, None, timeout)
                channels[seg] = fmt.register_channels(
                    w, encoding, sch.robot, seg, sch.dtype, sch.name, sch.version, encoders, also,
                    {"log_time": "receiver wall clock, unix ns", "source": "zenoh bridge"})
                schemas[seg] = sch
                counts[seg] = 0

            def on(r: Received) -> None:
                with lock:
                    if w is None:
                        return
                    cid, data, now = channels[r.segment], r.record.tobytes(), time.time_ns()
                    enc = encoders.get(cid)
                    w.add_message(cid, now, data if enc is None else enc.encode_bytes(data), max(int(r.t_ns), 0),
                                  r.seq % fmt.SEQ_MOD)
                    for xcid, xenc in also.get(cid, ()):
                        w.add_message(xcid, now, xenc.encode_bytes(data), max(int(r.t_ns), 0), r.seq % fmt.SEQ_MOD)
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
                stats = {s.segment: s.stats() for s in subs}
                with lock:
                    w.add_metadata(fmt.META_STATS, {"json": json.dumps(
                        {k: {"messages": counts[k], "gaps": stats[k]["gaps"]} for k in todo})})
                    w.finish()
                    w = None  # type: ignore[assignment]
    return {"robot": info["robot"], "file": path, "messages": sum(counts.values()),
            "segments": {k: {"messages": counts[k], "gaps": stats[k]["gaps"], "mismatched": stats[k]["mismatched"]}
                         for k in todo}}
