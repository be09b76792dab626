"""Does watching slow the robot? Realtime factor of the lockstep default scenario alone, with ``bruce view`` attached
(a WebSocket client drains everything the page would receive), and with ``bruce foxglove`` attached (a Foxglove
protocol client subscribed to every topic). Optionally ``--browser``: a headless Chromium renders the page on the
same machine (on 2 cores that measures the browser's own CPU use, not the viewer's; a real browser is elsewhere).

The cases are interleaved (A B C A B C ...) so that drift in the machine's load spreads over all of them. With
``--runner realtime`` the stack is paced at 500 Hz instead and the figures that matter are the processes' deadline
misses (``overruns``) and loop period p99.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from typing import Any

from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="demo", help="scenario to time (default: demo, the lockstep default)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--repeats", type=int, default=3, help="runs per case (default 3)")
    p.add_argument("--runner", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (default: realtime factor) or realtime (paced at 500 Hz: deadline misses and "
                   "loop period p99 of the four processes)")
    p.add_argument("--browser", action="store_true",
                   help="also a case with headless Chromium rendering the view (needs chromium)")


def _start(args: list[str], pattern: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        m = re.search(pattern, line)
        if m:
            threading.Thread(target=p.stdout.read, daemon=True).start()   # keep draining its output
            return p, m.group(1)
    p.kill()
    raise RuntimeError(f"{args[0]} did not start")


def _drain_ws(url: str, stop: threading.Event, counter: dict[str, int], subprotocols: list[str] | None = None,
              subscribe_all: bool = False) -> None:
    """Receive everything on ``url`` until ``stop`` (reconnecting while the server is not up yet)."""
    while not stop.is_set():
        try:
            if subscribe_all:
                from bruce.viz.foxglove_client import FoxgloveClient

                with FoxgloveClient(url) as c:
                    chans = c.wait_channels(["/state"], timeout=30)
                    c.subscribe(sorted(chans))
                    while not stop.is_set():
                        m = c.recv(0.2)
                        if m is not None:
                            counter["messages"] += 1
                            if m[0] == "/state":
                                counter["state"] = counter.get("state", 0) + 1
            else:
                from websockets.sync.client import connect

                with connect(url, subprotocols=subprotocols, max_size=2**26) as ws:
                    while not stop.is_set():
                        try:
                            ws.recv(timeout=0.2)
                            counter["messages"] += 1
                        except TimeoutError:
                            pass
            return
        except Exception:
            time.sleep(0.2)


class _Attached:
    """A viewer process (and its client) for one run."""

    def __init__(self, kind: str, ns: str):
        self.kind, self.stop, self.counter = kind, threading.Event(), {"messages": 0}
        self.procs: list[Any] = []
        self.browser = None
        self.thread = None
        if kind in ("view", "view+browser"):
            p, url = _start(["view", "--robot", ns, "--port", "0"], r"bruce view: (http://\S+/)")
            self.procs.append(p)
            if kind == "view":
                import viser

                self.thread = threading.Thread(target=_drain_ws, args=(url.replace("http", "ws"), self.stop,
                                                                       self.counter),
                                               kwargs={"subprotocols": [f"viser-v{viser.__version__}"]}, daemon=True)
            else:
                from bruce.viz.browser import Browser

                self.browser = Browser()
                self.browser.goto(url)
        elif kind == "foxglove":
            p, url = _start(["foxglove", "--robot", ns, "--port", "0"], r"bruce foxglove: (ws://\S+)")
            self.procs.append(p)
            self.thread = threading.Thread(target=_drain_ws, args=(url, self.stop, self.counter),
                                           kwargs={"subscribe_all": True}, daemon=True)
        if self.thread is not None:
            self.thread.start()

    def cpu_s(self) -> float:
        """CPU seconds (user + system) used so far by the viewer process (not its client or a browser)."""
        total = 0.0
        for p in self.procs:
            try:
                with open(f"/proc/{p.pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
            except (OSError, IndexError, ValueError):
                pass
        return total

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join(5)
        if self.browser is not None:
            self.browser.close()
        for p in self.procs:
            p.terminate()
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from bruce.threads.supervisor import run_process_scenario

    robot = load_robot()
    sc = with_overrides(scenario(args.scenario), duration=args.duration)
    cases = ["baseline", "view", "foxglove"] + (["view+browser"] if args.browser else [])
    res: dict[str, dict[str, Any]] = {c: {"realtime_factor": [], "messages": [], "fell": [], "cpu": [],
                                          "state_fraction": []} for c in cases}
    for r in range(args.repeats):
        for case in cases:
            ns = f"benchview{os.getpid()}r{r}"
            att = None if case == "baseline" else _Attached(case, ns)
            try:
                c0 = att.cpu_s() if att is not None else 0.0
                _, s = run_process_scenario(robot, sc, runner=args.runner, robot_name=ns)
                wall = s["timing"].get("total_wall_s") or s["timing"]["wall_s"]
                if att is not None:
                    res[case]["cpu"].append((att.cpu_s() - c0) / wall)
                    if case == "foxglove":   # /state messages per state record written (500 Hz simulated)
                        res[case]["state_fraction"].append(att.counter.get("state", 0) / (sc.duration * 500.0))
            finally:
                if att is not None:
                    att.close()
            res[case]["realtime_factor"].append(s["timing"]["realtime_factor"])
            procs = s["timing"]["processes"]
            res[case].setdefault("overruns", []).append(sum(int((v or {}).get("overruns") or 0)
                                                            for v in procs.values()))
            res[case].setdefault("period_p99_us", []).append(
                {k: (v or {}).get("period_p99_us") for k, v in procs.items()})
            res[case]["fell"].append(bool(s["fell"]))
            res[case]["messages"].append(att.counter["messages"] if att is not None else 0)
    base = float(np.median(res["baseline"]["realtime_factor"]))
    out: dict[str, Any] = {"scenario": sc.name, "simulated_s": sc.duration, "repeats": args.repeats,
                           "runner": args.runner}
    for case in cases:
        rtf = res[case]["realtime_factor"]
        out[case] = {"realtime_factor_median": float(np.median(rtf)), "realtime_factor": rtf,
                     "relative_to_baseline": float(np.median(rtf)) / base, "fell": res[case]["fell"],
                     "overruns": res[case]["overruns"], "period_p99_us": res[case]["period_p99_us"]}
        if case != "baseline":
            out[case]["client_messages"] = res[case]["messages"]
            out[case]["viewer_cpu_fraction_of_one_core"] = float(np.median(res[case]["cpu"]))
        if res[case]["state_fraction"]:
            out[case]["state_records_streamed_fraction"] = res[case]["state_fraction"]
    return out
