"""The supervisor: start the stack's processes in order, wait until all are ready, watch them, stop them all.

It owns the ``supervisor`` segment (per-process pid, state, loop statistics, faults). Children get
``PR_SET_PDEATHSIG`` so a dead supervisor takes them down; on any exit path (end of run, Ctrl-C, SIGTERM, a child
failing) every child is terminated (SIGTERM, then SIGKILL after a grace period) and every segment of the namespace
is removed, so a new launch starts clean.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bruce.errors import UserError
from bruce.shm import Segment
from bruce.shm.schemas import SCHEMAS, ProcState
from bruce.threads.stack import PIPELINE

START_ORDER = (*PIPELINE, "driver")
"""Control processes first (they attach to the driver's segments with a timeout), the clock last."""


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    stats_path: str
    ready: bool = False
    exit_reported: bool = False
    fault: str = ""


@dataclass
class Supervisor:
    namespace: str
    runner: str = "lockstep"
    workdir: str = field(default_factory=lambda: tempfile.mkdtemp(prefix="bruce-run-"))
    children: list[Child] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.seg = Segment.create("supervisor", SCHEMAS["supervisor"], namespace=self.namespace)
        self.rec = SCHEMAS["supervisor"].zeros()
        self._publish(ProcState.STARTING)

    # ------------------------------------------------------------------ process table
    def _publish(self, state: ProcState) -> None:
        r = self.rec
        r["t_ns"] = time.monotonic_ns()
        r["n_proc"] = len(self.children)
        r["stack_state"] = int(state)
        for i, c in enumerate(self.children[: len(r["pid"])]):
            r["name"][i] = c.name.encode()[:16]
            r["pid"][i] = c.proc.pid
            rc = c.proc.poll()
            r["state"][i] = int(ProcState.RUNNING if rc is None and c.ready else
                                ProcState.STARTING if rc is None else
                                ProcState.STOPPED if rc == 0 else ProcState.FAULT)
            r["fault_text"][i] = c.fault.encode()[:48]
            r["heartbeat_ns"][i] = r["t_ns"] if rc is None else r["heartbeat_ns"][i]
            st = self._live_stats(c)
            if st:
                r["period_p50_us"][i] = st.get("period_p50_us") or 0.0
                r["period_p99_us"][i] = st.get("period_p99_us") or 0.0
                r["overruns"][i] = st.get("overruns") or 0
        self.seg.write(r)

    def _live_stats(self, c: Child) -> dict | None:
        try:
            return json.loads(Path(c.stats_path).read_text())
        except (OSError, ValueError):
            return None

    def spawn(self, name: str, extra: list[str], keep_channel: bool = False) -> Child:
        """Start a component process. ``keep_channel``: keep its ready pipe open afterwards and give it a stdin pipe
        (the driver's fault-injection handshake)."""
        rfd, wfd = os.pipe()
        stats = os.path.join(self.workdir, f"{name}.stats.json")
        cmd = [sys.executable, "-m", "bruce.threads.process", name, "--robot", self.namespace, "--runner", self.runner,
               "--ready-fd", str(wfd), "--stats", stats, *extra]
        proc = subprocess.Popen(cmd, pass_fds=(wfd,), stdin=subprocess.PIPE if keep_channel else subprocess.DEVNULL,
                                text=True if keep_channel else None)
        os.close(wfd)
        c = Child(name, proc, stats)
        c._ready_fd = rfd  # type: ignore[attr-defined]
        c._keep = keep_channel  # type: ignore[attr-defined]
        self.children.append(c)
        return c

    def spawn_cmd(self, name: str, argv: list[str]) -> Child:
        """Start a tool process of the stack (e.g. the Zenoh bridge) that reports ``ready`` on ``--ready-fd``."""
        rfd, wfd = os.pipe()
        proc = subprocess.Popen([*argv, "--ready-fd", str(wfd)], pass_fds=(wfd,), stdin=subprocess.DEVNULL,
                                stdout=sys.stderr.fileno())   # keep our stdout for the summary (--json)
        os.close(wfd)
        c = Child(name, proc, os.path.join(self.workdir, f"{name}.stats.json"))
        c._ready_fd = rfd  # type: ignore[attr-defined]
        c._keep = False  # type: ignore[attr-defined]
        self.children.append(c)
        return c

    def wait_ready(self, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        pending = {c._ready_fd: c for c in self.children if not c.ready}  # type: ignore[attr-defined]
        while pending:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("timed out waiting for: " + ", ".join(c.name for c in pending.values()))
            r, _, _ = select.select(list(pending), [], [], min(left, 0.5))
            for fd in r:
                c = pending.pop(fd)
                data = os.read(fd, 256)
                if not c._keep:  # type: ignore[attr-defined]
                    os.close(fd)
                if not data.startswith(b"ready"):
                    raise RuntimeError(f"process {c.name} exited during start-up (exit code {c.proc.poll()})")
                c.ready = True
            for c in self.children:
                if c.proc.poll() is not None and not c.ready:
                    raise RuntimeError(f"process {c.name} exited during start-up (exit code {c.proc.returncode})")
        self._publish(ProcState.RUNNING)

    def poll(self) -> None:
        """Record processes that ended or were stopped since the last poll (with the signal or exit code)."""
        for c in self.children:
            rc = c.proc.poll()
            if rc is None and not c.exit_reported and _is_stopped(c.proc.pid):
                c.exit_reported = True
                c.fault = f"{c.name} stopped (SIGSTOP)"
                self.faults.append({"process": c.name, "reason": "stopped (SIGSTOP)", "t_wall": time.monotonic()})
                continue
            if rc is not None and not c.exit_reported:
                c.exit_reported = True
                if rc != 0:
                    why = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}"
                    c.fault = f"{c.name} {why}"
                    self.faults.append({"process": c.name, "reason": why, "t_wall": time.monotonic()})
        self._publish(ProcState.FAULT if self.faults else ProcState.RUNNING)

    def stop(self, grace: float = 5.0) -> None:
        """Terminate every child (SIGTERM, SIGCONT for stopped ones, SIGKILL after ``grace``) and clean up."""
        for c in self.children:
            if c.proc.poll() is None:
                try:
                    c.proc.send_signal(signal.SIGTERM)
                    c.proc.send_signal(signal.SIGCONT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for c in self.children:
            try:
                c.proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
        try:
            self._publish(ProcState.STOPPED)
        except Exception:  # noqa: BLE001
            pass
        self.seg.close(unlink=True)
        remove_namespace(self.namespace)

    def stats(self) -> dict[str, Any]:
        out = {}
        for c in self.children:
            try:
                out[c.name] = json.loads(Path(c.stats_path).read_text())
            except (OSError, ValueError):
                out[c.name] = None
        return out


def _is_stopped(pid: int) -> bool:
    """Whether a process is stopped (state T in /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] in ("T", "t")
    except (OSError, IndexError):
        return False


def remove_namespace(ns: str) -> int:
    """Unlink every segment of namespace ``ns`` (after the stack stopped). Returns how many were removed."""
    import posix_ipc

    n = 0
    prefix = f"bruce.{ns}."
    for f in os.listdir("/dev/shm"):
        if f.startswith(prefix):
            try:
                posix_ipc.unlink_shared_memory("/" + f)
                n += 1
            except posix_ipc.ExistentialError:
                pass
    return n


def run_process_scenario(robot, scenario, runner: str = "lockstep", gait: str = "walk",
                         robot_name: str | None = None, faults: list[tuple[str, str, float]] = (),
                         duration: float | None = None, on_running=None,
                         corrupt: dict[str, list[tuple[float, float]]] | None = None,
                         record: str | None = None, tools: list[tuple[str, list[str]]] = ()):
    """Run a scenario as a supervised stack of processes. ``faults``: ``(process, "kill"|"stop", t_sim)``, applied
    deterministically: the driver holds the clock at ``t_sim`` until the fault is in place. ``scenario`` None: no
    scenario operator (the ``user`` segment is left to ``bruce teleop`` / ``bruce shm set``) and the stack runs for
    ``duration`` (default: until interrupted). ``on_running(namespace)`` is called once every process is ready.
    ``tools``: ``(name, argv)`` of extra processes (the Zenoh bridge) started once the stack runs.

    Returns ``(log_holder, summary)`` like the inline runner (``log_holder.log.arrays()``).
    """
    from bruce.sim.scenario import scenario_to_json
    from bruce.threads.simrun import summary_from_result

    ns = robot_name or f"sim{os.getpid()}"
    _refuse_live_writer(ns)
    recorder = None
    if record:
        from bruce.shm.record import start_recorder

        recorder = start_recorder(ns, record)   # before any segment exists: it records them from their creation
    sup = Supervisor(ns, runner)
    result_path = os.path.join(sup.workdir, "result.json")
    scen_path = os.path.join(sup.workdir, "scenario.json")
    if scenario is not None:
        Path(scen_path).write_text(scenario_to_json(scenario))
        duration = scenario.duration if duration is None else duration
    else:
        _create_user_segment(ns)
    duration = 1e9 if duration is None else duration
    by_time: dict[float, list[tuple[str, str]]] = {}
    for proc_name, kind, t_f in faults:
        by_time.setdefault(float(t_f), []).append((proc_name, kind))
    fault_log: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    wall = 0.0
    try:
        for name in START_ORDER:
            extra = ["--gait", gait]
            if corrupt and corrupt.get(name):
                extra += ["--corrupt", ",".join(f"{t!r}:{d!r}" for t, d in corrupt[name])]
            if name == "driver":
                extra += ["--duration", repr(duration), "--result", result_path]
                if scenario is not None:
                    extra += ["--scenario", scen_path]
                if by_time:
                    extra += ["--pause-at", ",".join(repr(t) for t in sorted(by_time))]
            sup.spawn(name, extra, keep_channel=(name == "driver" and bool(by_time)))
        sup.wait_ready()
        for name, argv in tools:
            sup.spawn_cmd(name, argv)
        if tools:
            sup.wait_ready()
        if on_running is not None:
            on_running(ns)
        t_start = time.perf_counter()
        driver = next(c for c in sup.children if c.name == "driver")
        chan = driver._ready_fd if by_time else None  # type: ignore[attr-defined]
        buf = b""
        while driver.proc.poll() is None:
            if chan is not None:
                r, _, _ = select.select([chan], [], [], 0.05)
                if r:
                    data = os.read(chan, 256)
                    buf += data
                    while b"\n" in buf:
                        line, buf = buf.split(b"\n", 1)
                        parts = line.decode().split()
                        if parts and parts[0] == "pause":
                            t_req, t_sim = float(parts[1]), float(parts[2])
                            for proc_name, kind in by_time.get(t_req, []):
                                _inject(sup, proc_name, kind)
                                fault_log.append({"process": proc_name, "kind": kind, "t": t_sim})
                            sup.poll()
                            driver.proc.stdin.write("go\n")
                            driver.proc.stdin.flush()
                    if not data:
                        chan = None
            else:
                time.sleep(0.05)
            sup.poll()
        sup.poll()
        wall = time.perf_counter() - t_start
        if driver.proc.returncode != 0 or not os.path.exists(result_path):
            raise RuntimeError(f"the driver process failed (exit code {driver.proc.returncode})")
    finally:
        sup.stop()
        rec_stats = recorder.stop() if recorder is not None else None
    result = json.loads(Path(result_path).read_text())
    log = dict(np.load(result_path + ".npz"))
    summary = summary_from_result(scenario, result, wall, sup.stats(), time.perf_counter() - t0)
    if rec_stats is not None:
        summary["record"] = {"file": os.path.abspath(record), "messages": rec_stats["messages"],
                             "gaps": rec_stats["gaps"], "bytes": rec_stats["bytes"]}
    if faults:
        t_fault = min(f["t"] for f in fault_log) if fault_log else None
        damp = [t for t in result["damping_events"] if t_fault is not None and t >= t_fault - 1e-9]
        summary["damping_after_ms"] = (damp[0] - t_fault) * 1e3 if damp else None
        summary["fault"] = {"injected": fault_log,
                            "reported": [{"process": f["process"], "reason": f["reason"]} for f in sup.faults]}
    holder = type("RunLog", (), {"log": type("L", (), {"arrays": staticmethod(lambda: log)})})()
    return holder, summary


def _inject(sup: Supervisor, proc_name: str, kind: str) -> None:
    """SIGKILL or SIGSTOP a child and wait until the kernel has done it."""
    c = next((c for c in sup.children if c.name == proc_name), None)
    if c is None:
        raise UserError(f"no process named {proc_name!r} (processes: {', '.join(START_ORDER)})")
    if kind == "kill":
        c.proc.send_signal(signal.SIGKILL)
        c.proc.wait()
    else:
        c.proc.send_signal(signal.SIGSTOP)
        deadline = time.monotonic() + 5.0
        while not _is_stopped(c.proc.pid) and time.monotonic() < deadline:
            time.sleep(0.001)


def _refuse_live_writer(ns: str) -> None:
    """Refuse to start a second stack in a namespace that a live stack uses."""
    try:
        seg = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=ns)
    except Exception:  # noqa: BLE001 - no segment: free
        return
    try:
        if seg.writer_alive():
            raise UserError(f"a stack is already running in namespace {ns!r} (supervisor pid {seg.writer_pid}); "
                            "stop it or choose another --robot")
    finally:
        seg.close()


def _create_user_segment(ns: str) -> None:
    """Create the operator's ``user`` segment with a safe default (stand, no walking) and release it, so
    ``bruce teleop`` / ``bruce shm set`` can write it."""
    u = Segment.create("user", SCHEMAS["user"], namespace=ns, unlink_on_exit=False)
    rec = SCHEMAS["user"].zeros()
    rec["mode"] = 1
    rec["t_ns"] = time.monotonic_ns()
    u.write(rec)
    u.close(unlink=False)


def check_runner(runner: str) -> None:
    if runner not in ("lockstep", "realtime"):
        raise UserError(f"unknown runner {runner!r}")
