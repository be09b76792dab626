"""Zenoh bridge: blackboard write -> Zenoh sample latency, and sequence gaps of a 500 Hz ``state`` over 10 s.

The bridge runs as its own process (``bruce bridge zenoh``, loopback TCP, peer mode, no scouting); this process
holds the receiving Zenoh session.

Cases:
  state_latency        {p50_us, p99_us, n}: this process writes ``state`` (Segment.write), the bridge process,
                       blocked in wait_newer, wakes and puts the sample; timed until this process's subscriber
                       callback has it (one record in flight at a time, one write every --period-ms).
  state_latency_rt     the same with the bridge's segment thread at SCHED_FIFO 1 (only if permitted)
  state_gaps           a writer process at 500 Hz for --gap-seconds: samples received, sequence gaps at the
                       receiver, records the bridge reports it missed (normal scheduling)
  state_gaps_rt        the same with --rt-priority 1 (only if permitted)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from bruce.bench.harness import percentiles_us
from bruce.bridge.bridge import fifo_permitted
from bruce.bridge.remote import RemoteRobot
from bruce.shm import Segment
from bruce.shm.schemas import STATE

WRITER = r"""
import sys, time
from bruce.shm import Segment
from bruce.shm.schemas import STATE
ns, dur, hz = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
w = Segment.create("state", STATE, namespace=ns)
print("ready", flush=True)
sys.stdin.readline()
rec = STATE.zeros(); period = 1.0 / hz; nxt = time.monotonic(); t_end = nxt + dur; n = 0
while time.monotonic() < t_end:
    rec["tick"] = n; w.write(rec); n += 1; nxt += period
    now = time.monotonic()
    if nxt < now:  # late: skip the tick rather than write a burst (as a control loop does)
        nxt = now + period
    time.sleep(nxt - now)
print(n, flush=True)
w.close(unlink=True)
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=3000, help="records timed in the latency cases (default 3000)")
    p.add_argument("--period-ms", type=float, default=2.0, help="time between writes in the latency cases")
    p.add_argument("--gap-seconds", type=float, default=10.0, help="duration of the gap cases (default 10)")
    p.add_argument("--port", type=int, default=17400 + os.getpid() % 500, help="loopback TCP port of the bridge")


def _start_bridge(ns: str, port: int, rt: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "bruce.cli.main", "bridge", "zenoh", "--robot", ns, "--segments", "state",
           "--listen", f"tcp/127.0.0.1:{port}", "--json"]
    if rt:
        cmd += ["--rt-priority", str(rt)]
    rfd, wfd = os.pipe()  # "ready" on a pipe of its own: stdout carries only the JSON summary
    p = subprocess.Popen([*cmd, "--ready-fd", str(wfd)], pass_fds=(wfd,), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    os.close(wfd)
    with os.fdopen(rfd, "rb") as r:
        line = r.readline()
    if line.strip() != b"ready":
        p.kill()
        raise RuntimeError(f"bridge did not start: {line!r} {p.stderr.read() if p.stderr else ''}")
    return p


def _stop_bridge(p: subprocess.Popen) -> dict[str, Any]:
    import json

    p.terminate()
    out, _err = p.communicate(timeout=10)
    lines = [x for x in out.splitlines() if x.startswith("{")]
    return json.loads(lines[-1]) if lines else {}


def _latency(ns: str, port: int, n: int, period_s: float, rt: int) -> dict[str, Any]:
    w = Segment.create("state", STATE, namespace=ns)
    br = None
    try:
        w.write(STATE.zeros())
        br = _start_bridge(ns, port, rt)
        ev = threading.Event()
        got: dict[str, int] = {}

        def on(r: Any) -> None:
            got["t"] = time.monotonic_ns()
            got["seq"] = r.seq
            ev.set()

        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            rr.subscribe("state", STATE, callback=on)
            time.sleep(0.5)
            rec = STATE.zeros()
            out = np.empty(n, dtype=np.int64)
            lost = 0
            for i in range(n + 200):
                ev.clear()
                time.sleep(period_s)
                rec["tick"] = i
                t0 = time.monotonic_ns()
                seq = w.write(rec, t_ns=t0)
                while ev.wait(1.0) and got.get("seq", 0) < seq:
                    ev.clear()
                if got.get("seq", 0) < seq:
                    lost += 1
                    continue
                if i >= 200:
                    out[i - 200] = got["t"] - t0
            res = percentiles_us(out[: n - lost] if lost else out)
            res["lost"] = lost
        res["bridge"] = _stop_bridge(br)["segments"]["state"]
        br = None
        return res
    finally:
        if br is not None:
            br.kill()
        w.close(unlink=True)


def _gaps(ns: str, port: int, seconds: float, rt: int) -> dict[str, Any]:
    wp = subprocess.Popen([sys.executable, "-c", WRITER, ns, str(seconds), "500"], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True)
    br = None
    try:
        assert wp.stdout is not None and wp.stdin is not None
        if wp.stdout.readline().strip() != "ready":
            raise RuntimeError("writer did not start")
        br = _start_bridge(ns, port, rt)
        with RemoteRobot(f"tcp/127.0.0.1:{port}", ns) as rr:
            sub = rr.subscribe("state", STATE)
            time.sleep(0.5)
            wp.stdin.write("go\n")
            wp.stdin.flush()
            written = int(wp.stdout.readline())
            wp.wait(timeout=10)
            time.sleep(0.5)
            st = sub.stats()
        bst = _stop_bridge(br)["segments"]["state"]
        br = None
        return {"seconds": seconds, "written": written, "received": st["received"], "gaps": st["gaps"],
                "out_of_order": st["out_of_order"], "bridge_missed": bst["missed"],
                "lost_in_transport": st["gaps"] - bst["missed"], "load_1min": os.getloadavg()[0]}
    finally:
        if br is not None:
            br.kill()
        if wp.poll() is None:
            wp.kill()


def run(args: argparse.Namespace) -> dict[str, Any]:
    ns = f"benchbr{os.getpid()}"

    rt_ok = fifo_permitted(1)
    out: dict[str, Any] = {"load_1min": os.getloadavg()[0], "rt_permitted": rt_ok}
    out["state_latency"] = _latency(ns, args.port, args.n, args.period_ms / 1e3, 0)
    if rt_ok:
        out["state_latency_rt"] = _latency(ns, args.port + 1, args.n, args.period_ms / 1e3, 1)
    out["state_gaps"] = _gaps(ns, args.port + 2, args.gap_seconds, 0)
    if rt_ok:
        out["state_gaps_rt"] = _gaps(ns, args.port + 3, args.gap_seconds, 1)
    out["target_p99_us"] = 1000.0
    return out
