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
        self.seg.write(r)

    def spawn(self, name: str, extra: list[str]) -> Child:
        rfd, wfd = os.pipe()
        stats = os.path.join(self.workdir, f"{name}.stats.json")
        cmd = [sys.executable, "-m", "bruce.threads.process", name, "--robot", self.namespace, "--runner", self.runner,
               "--ready-fd", str(wfd), "--stats", stats, *extra]
        proc = subprocess.Popen(cmd, pass_fds=(wfd,), stdin=subprocess.DEVNULL)
        os.close(wfd)
        c = Child(name, proc, stats)
        c._ready_fd = rfd  # type: ignore[attr-defined]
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
                         robot_name: str | None = None, faults: list[tuple[str, str, float]] = ()):
    """Run a scenario as a supervised stack of processes. ``faults``: ``(process, "kill"|"stop", t_sim)``.

    Returns ``(log_dict_holder, summary)`` like the inline runner (the first item has ``.log.arrays()``).
    """
    from bruce.sim.scenario import scenario_to_json
    from bruce.threads.simrun import summary_from_result

    ns = robot_name or f"sim{os.getpid()}"
    sup = Supervisor(ns, runner)
    result_path = os.path.join(sup.workdir, "result.json")
    scen_path = os.path.join(sup.workdir, "scenario.json")
    Path(scen_path).write_text(scenario_to_json(scenario))
    interrupted = False
    t0 = time.perf_counter()
    try:
        for name in START_ORDER:
            extra = ["--gait", gait]
            if name == "driver":
                extra += ["--scenario", scen_path, "--duration", str(scenario.duration), "--result", result_path]
            sup.spawn(name, extra)
        sup.wait_ready()
        t_start = time.perf_counter()
        driver = next(c for c in sup.children if c.name == "driver")
        pending = sorted(faults, key=lambda f: f[2])
        sense = Segment.attach("sense", SCHEMAS["sense"], namespace=ns, timeout=10.0) if pending else None
        fault_log = []
        while driver.proc.poll() is None:
            if pending and sense is not None:
                t_sim = int(sense.read()[0]["t_ns"]) * 1e-9
                while pending and t_sim >= pending[0][2]:
                    proc_name, kind, t_f = pending.pop(0)
                    c = next(c for c in sup.children if c.name == proc_name)
                    os.kill(c.proc.pid, signal.SIGKILL if kind == "kill" else signal.SIGSTOP)
                    fault_log.append({"process": proc_name, "kind": kind, "t_requested": t_f, "t_sim": t_sim})
            sup.poll()
            time.sleep(0.001 if pending else 0.05)
        if sense is not None:
            sense.close()
        sup.poll()
        wall = time.perf_counter() - t_start
        if driver.proc.returncode != 0 or not os.path.exists(result_path):
            raise RuntimeError(f"the driver process failed (exit code {driver.proc.returncode})")
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        stats_wait = time.perf_counter()
        sup.stop()
        _ = stats_wait, interrupted
    result = json.loads(Path(result_path).read_text())
    log = dict(np.load(result_path + ".npz"))
    summary = summary_from_result(scenario, result, wall, sup.stats(), time.perf_counter() - t0)
    if faults:
        summary["fault"] = {"injected": fault_log, "supervisor": sup.faults}
    holder = type("RunLog", (), {"log": type("L", (), {"arrays": staticmethod(lambda: log)})})()
    return holder, summary


def check_runner(runner: str) -> None:
    if runner not in ("lockstep", "realtime"):
        raise UserError(f"unknown runner {runner!r}")
