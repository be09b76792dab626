"""Issue #20 measurement: what the subprotocol relay in front of foxglove-sdk's server costs.

Run: nice -n 5 python docs/dev/issue-20-relay-measure.py [SECONDS REPEATS]

One process: a writer thread writes `state` at 500 Hz, a FoxgloveStreamer serves it, and a Foxglove-protocol
client (bruce.viz.foxglove_client, subprotocol foxglove.sdk.v1) subscribed to /state receives for SECONDS, either
straight from the SDK's loopback port ("direct", no relay in the path) or through the relay on the public port
("relay"). Reported per case: process CPU (getrusage, every thread: writer, streamer, SDK, relay, client) per
second, and /state messages received per second. Cases alternate in each repeat (shared machine).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import threading
import time

import numpy as np

from bruce.config import load_robot
from bruce.shm import Segment, schemas
from bruce.viz.foxglove_client import FoxgloveClient
from bruce.viz.foxglove_stream import FoxgloveStreamer


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    seconds, reps = (float(sys.argv[1]), int(sys.argv[2])) if len(sys.argv) > 2 else (8.0, 3)
    ns = f"m20r{os.getpid()}"
    seg = Segment.create("state", schemas.STATE, namespace=ns)
    stop = threading.Event()

    def writer() -> None:
        rng = np.random.default_rng(0)
        rec = schemas.STATE.zeros()
        k = 0
        nxt = time.monotonic()
        while not stop.is_set():
            rec["tick"] = k
            rec["p_wb"] = rec["p_wb"] + 1e-3 * rng.normal(size=3)
            seg.write(rec)
            k += 1
            nxt += 0.002
            time.sleep(max(0.0, nxt - time.monotonic()))

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    fs = FoxgloveStreamer(load_robot(), ns, "127.0.0.1", 0, 30.0)
    try:
        for r in range(reps):
            out = {}
            for case, port in (("direct", fs.server.port), ("relay", fs.port)):
                with FoxgloveClient(f"ws://127.0.0.1:{port}") as c:
                    c.wait_channels(["/state"])
                    c.subscribe(["/state"])
                    while c.recv(2.0) is None:
                        pass
                    c0, t0, n = cpu(), time.monotonic(), 0
                    while time.monotonic() - t0 < seconds:
                        m = c.recv(0.5)
                        n += m is not None and m[0] == "/state"
                    dt = time.monotonic() - t0
                    out[case] = {"cpu_ms_per_s": round(1e3 * (cpu() - c0) / dt, 1), "msgs_per_s": round(n / dt, 1)}
                time.sleep(0.5)
            print(json.dumps({"repeat": r, **out}), flush=True)
    finally:
        fs.stop()
        stop.set()
        th.join(2)
        seg.close(unlink=True)


if __name__ == "__main__":
    main()
