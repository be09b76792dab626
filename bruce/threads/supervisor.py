"""The one orchestrator: a declarative :class:`StackSpec` in, a :class:`RunResult` out (``Supervisor.run(spec)``).

``bruce sim`` (lockstep, realtime), ``bruce launch sim`` and ``bruce launch robot [--emulated]`` are front-ends that
build a spec. The supervisor starts the stack's processes in order (control components first, the driver, the clock,
last), waits until all are ready, watches them, and stops them all.

It owns the ``supervisor`` segment (per-process pid, state, heartbeat, loop periods, overruns, fault code and text).
It watches every loop through its ``loop_<name>`` segment (:mod:`bruce.threads.loop`): a loop that raised the
overrun rule gets ``fault_code`` OVERRUN (:class:`bruce.threads.overrun.FaultKind`), the stack state becomes FAULT,
and every loop's gate reads the verdict (:func:`bruce.threads.overrun.safe_action`: damping after an overrun of the
driver or the low level, stop walking otherwise). A fall is raised by the driver's gate itself.

Children are started with ``python -I -m ...`` from ``/`` (the operator's working directory and ``PYTHONPATH`` are
never on their import path), get ``--parent PID`` and ``PR_SET_PDEATHSIG`` so a dead supervisor takes them down at
any point of their start-up; on any exit path (end of run, Ctrl-C, a second Ctrl-C, SIGTERM, a child failing) every
child is terminated (SIGTERM, then SIGKILL after a grace period), every segment of the namespace is removed, what
could not be removed is named, and the run folder (``/tmp/bruce-run-*``) is deleted unless ``keep_run_dir``.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bruce.config import load_robot, load_runtime
from bruce.enums import ProcState, Source, UserMode
from bruce.errors import UserError
from bruce.hw.settings import load_hardware
from bruce.model.arms import load_arms
from bruce.shm import Segment
from bruce.shm.admin import remove, scan
from bruce.shm.errors import ForeignSegment, ShmError, WriterExists
from bruce.shm.names import list_segments, shm_path
from bruce.shm.schemas import ARM_JOINTS, SCHEMAS
from bruce.threads.loop import LOOP, loop_segment_name
from bruce.threads.overrun import Action, FaultKind, safe_action
from bruce.threads.rt import apply_realtime, normal_scheduling
from bruce.threads.simrun import summary_from_result
from bruce.threads.stack import PIPELINE, driver_settings, stack_rates

START_ORDER = (*PIPELINE, "driver")
"""Control processes first (they attach to the driver's segments with a timeout), the clock last."""

DRIVERS = ("sim", "hil", "hardware")
ARM_DRIVERS = ("hil", "hardware")
"""Drivers whose stack has the arms process (bruce.threads.arms): the robot's Dynamixel chain, or an emulated one."""


def child_argv(module: str, *args: str) -> list[str]:
    """``python -I -m module args``: isolated mode (no working directory, no PYTHONPATH, no user site on the
    import path), so a ``bruce/`` folder where the operator stands is never imported by a control process."""
    return [sys.executable, "-I", "-m", module, *args]


SINGLE_THREADED_MATH = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                        "NUMBA_NUM_THREADS": "1"}
"""Every child does its linear algebra in its own thread: a BLAS worker thread would run under the normal scheduler
(created at import, before the loop asks for SCHED_FIFO) and the SCHED_FIFO loop would wait for it behind every
CPU hog of the machine (measured: 100-300 ms stalls of the high and low level beside two hogs)."""


def child_env() -> dict[str, str]:
    return {**os.environ, **SINGLE_THREADED_MATH}


@dataclass(frozen=True)
class StackSpec:
    """What to run. ``driver``: "sim" (MuJoCo), "hil" (MuJoCo behind the emulated hardware and the real serial
    driver) or "hardware" (the robot, real time only). ``scenario`` None: no scenario operator (``user`` is left to
    ``bruce teleop`` / ``bruce shm set``), the stack runs for ``duration`` [s] (None: until interrupted).
    ``faults``: ``(process, "kill"|"stop", t)`` applied deterministically at simulated time t (the driver holds its
    clock); ``corrupt``: per process, ``(t, duration)`` windows of NaN outputs; ``slow``: per process, ``(t, ms)``:
    ms of extra work per tick from t; ``inject``/``seed``: HIL device faults; ``tools``: ``(name, argv)`` of extra
    processes (the Zenoh bridge, the gain monitor) started once the stack runs; ``record``: MCAP file;
    ``bringup``: the hardware or HIL driver in bring-up mode (torque limits x ``[health] bringup_torque_scale``);
    ``on_starting(namespace)``: called once the launch is past its refusals, before the processes start;
    ``on_running(namespace)``: called once every process is ready; ``policy``: "fifo" or "other" instead of the
    scheduling policy of ``config/runtime.toml`` (benchmarks compare both)."""

    namespace: str
    scenario: Any = None
    runner: str = "lockstep"
    driver: str = "sim"
    gait: str = "walk"
    duration: float | None = None
    components: tuple[str, ...] = PIPELINE
    faults: tuple[tuple[str, str, float], ...] = ()
    corrupt: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    slow: dict[str, tuple[float, float]] = field(default_factory=dict)
    inject: tuple[str, ...] = ()
    seed: int = 0
    record: str | None = None
    tools: tuple[tuple[str, tuple[str, ...]], ...] = ()
    keep_run_dir: bool = False
    on_running: Callable[[str], None] | None = None
    on_starting: Callable[[str], None] | None = None
    policy: str | None = None       # override config/runtime.toml's scheduling policy ("fifo", "other")
    bringup: bool = False
    wbc_rate: int | None = None     # --wbc-rate: the low level's rate [Hz] (bruce.threads.stack.stack_rates; #22)

    def check(self) -> None:
        if self.runner not in ("lockstep", "realtime"):
            raise UserError(f"unknown runner {self.runner!r} (lockstep or realtime)")
        if self.driver not in DRIVERS:
            raise UserError(f"unknown driver {self.driver!r} ({', '.join(DRIVERS)})")
        if self.policy not in (None, "fifo", "other"):
            raise UserError(f"unknown scheduling policy {self.policy!r} (fifo or other)")
        if self.bringup and self.driver not in ("hil", "hardware"):
            raise UserError("bring-up mode is a hardware driver mode: launch robot [--emulated] --bringup")
        if self.driver == "hardware" and self.runner != "realtime":
            raise UserError("the real robot runs in real time: --runner lockstep needs --emulated")
        rates = stack_rates(self.wbc_rate)
        if self.driver != "hardware":
            driver_settings(rates)          # the simulated driver ticks at the WBC rate: its timestep must divide it
        elif rates.wbc_hz is not None and rates.wbc_hz > load_hardware().driver.rate_hz:
            raise UserError(f"--wbc-rate {rates.wbc_hz}: above the hardware driver's bus cycle "
                            f"({load_hardware().driver.rate_hz:g} Hz, config/hardware.toml driver.rate_hz)")
        for name in (*self.corrupt, *self.slow, *(f[0] for f in self.faults)):
            if name not in START_ORDER:
                raise UserError(f"no process named {name!r} (processes: {', '.join(START_ORDER)})")


@dataclass
class RunResult:
    """A finished run: the JSON summary, the driver's trajectory log (empty for the hardware driver), where it ran,
    and whether the operator interrupted it."""

    summary: dict[str, Any]
    log: dict[str, np.ndarray]
    namespace: str
    interrupted: bool = False
    run_dir: str | None = None


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    stats_path: str
    ready_fd: int = -1
    keep_channel: bool = False
    ready: bool = False
    exit_reported: bool = False
    fault: str = ""
    fault_code: int = 0
    loop: Segment | None = None
    loop_rec: Any = None


@dataclass
class Supervisor:
    namespace: str
    runner: str = "lockstep"
    workdir: str = field(default_factory=lambda: tempfile.mkdtemp(prefix="bruce-run-"))
    children: list[Child] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)
    keep_run_dir: bool = False
    recorder: Any = None       # the stack's recorder handle (bruce.log.recorder.start_recorder), polled by poll()
    recorder_fault: str = ""   # why it stopped by itself ("" while it records)
    started: bool = False      # every process got ready once: the namespace is this stack's (stop() removes it all)

    def __post_init__(self) -> None:
        # first the janitor (bruce.threads.janitor): if this process is killed before its first child exists,
        # someone must still remove what it is about to create
        self._janitor = subprocess.Popen(
            child_argv("bruce.threads.janitor", "--parent", str(os.getpid()), "--robot", self.namespace,
                       *([] if self.keep_run_dir else ["--workdir", self.workdir])),
            cwd="/", env=child_env(), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        self._before = _segment_files(self.namespace)   # what a failed launch must leave: not its own
        self.seg = Segment.create("supervisor", SCHEMAS["supervisor"], namespace=self.namespace)
        self.rec = SCHEMAS["supervisor"].zeros()
        self.t_stack_ns = 0
        self.final_stats: dict[str, Any] | None = None
        self._publish(ProcState.STARTING)

    # ------------------------------------------------------------------ the one entry point
    @classmethod
    def run(cls, spec: StackSpec) -> RunResult:
        """Run the stack ``spec`` describes to its end (or Ctrl-C), then stop and clean up everything."""
        spec.check()
        _refuse_live_writer(spec.namespace)
        _refuse_held_names(spec.namespace)
        ctrl_c = _OneInterrupt()
        old = signal.signal(signal.SIGINT, ctrl_c) if _main_thread() else None
        try:
            return _run(spec, ctrl_c)
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)

    # ------------------------------------------------------------------ process table
    def _publish(self, state: ProcState) -> None:
        r = self.rec
        r["t_ns"] = time.monotonic_ns()
        r["n_proc"] = len(self.children) + (self.recorder is not None)
        r["stack_state"] = int(state)
        if self.recorder is not None:       # the last slot: the recorder's own health (#19)
            i = min(len(self.children), len(r["pid"]) - 1)
            r["name"][i] = b"recorder"
            r["pid"][i] = self.recorder.pid
            r["state"][i] = int(ProcState.FAULT if self.recorder_fault else state)
            r["fault_code"][i] = int(FaultKind.RECORDER) if self.recorder_fault else 0
            path = f"{getattr(self.recorder, 'path', '')}: "   # the row has 48 bytes: the reason, not the path
            why = self.recorder_fault
            r["fault_text"][i] = (why[len(path):] if why.startswith(path) else why).encode()[:48]
            if not self.recorder_fault:
                r["heartbeat_ns"][i] = r["t_ns"]
        for i, c in enumerate(self.children[: len(r["pid"])]):
            r["name"][i] = c.name.encode()[:16]
            r["pid"][i] = c.proc.pid
            rc = c.proc.poll()
            r["state"][i] = int(ProcState.RUNNING if rc is None and c.ready and not c.fault_code else
                                ProcState.STARTING if rc is None and not c.fault_code else
                                ProcState.STOPPED if rc == 0 else ProcState.FAULT)
            r["fault_code"][i] = c.fault_code
            r["fault_text"][i] = c.fault.encode()[:48]
            if rc is None:
                r["heartbeat_ns"][i] = c.loop.last_write_ns() if c.loop is not None else r["t_ns"]
            lp = c.loop_rec
            if lp is not None:          # the loop's own figures (its loop_<name> segment), no file read
                r["period_p50_us"][i] = float(lp["period_p50_us"])
                r["period_p99_us"][i] = float(lp["period_p99_us"])
                r["overruns"][i] = int(lp["late"])
        self.seg.write(r)

    def _spawn(self, name: str, argv: list[str], keep_channel: bool = False, stdout=None) -> Child:
        rfd, wfd = os.pipe()
        stats = os.path.join(self.workdir, f"{name}.stats.json")
        proc = subprocess.Popen([*argv, "--ready-fd", str(wfd)], pass_fds=(wfd,), cwd="/", env=child_env(),
                                stdin=subprocess.PIPE if keep_channel else subprocess.DEVNULL,
                                stdout=stdout, text=True if keep_channel else None)
        os.close(wfd)
        c = Child(name, proc, stats, rfd, keep_channel)
        self.children.append(c)
        return c

    def spawn(self, name: str, extra: list[str], keep_channel: bool = False) -> Child:
        """Start a component process of :mod:`bruce.threads.process`. ``keep_channel``: keep its ready pipe open
        afterwards and give it a stdin pipe (the driver's fault-injection handshake)."""
        stats = os.path.join(self.workdir, f"{name}.stats.json")
        return self._spawn(name, child_argv("bruce.threads.process", name, "--robot", self.namespace, "--runner",
                                            self.runner, "--stats", stats, "--parent", str(os.getpid()), *extra),
                           keep_channel)

    def spawn_cmd(self, name: str, argv: list[str]) -> Child:
        """Start a tool process of the stack (e.g. the Zenoh bridge) that reports ``ready`` on ``--ready-fd``."""
        return self._spawn(name, argv, stdout=sys.stderr.fileno())   # keep our stdout for the summary (--json)

    def wait_ready(self, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        pending = {c.ready_fd: c for c in self.children if not c.ready}
        while pending:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("timed out waiting for: " + ", ".join(c.name for c in pending.values()))
            r, _, _ = select.select(list(pending), [], [], min(left, 0.5))
            for fd in r:
                c = pending.pop(fd)
                data = os.read(fd, 256)
                if not c.keep_channel:
                    os.close(fd)
                if not data.startswith(b"ready"):  # EOF: it exited (its own message is on stderr above)
                    try:
                        code = c.proc.wait(timeout=5.0)
                    except subprocess.TimeoutExpired:
                        code = None
                    raise RuntimeError(f"process {c.name} exited during start-up (exit code {code})")
                c.ready = True
            for c in self.children:
                if c.proc.poll() is not None and not c.ready:
                    raise RuntimeError(f"process {c.name} exited during start-up (exit code {c.proc.returncode})")
        for c in self.children:     # before RUNNING: a fault a loop names in its first tick is read, even on exit
            if c.loop is None:
                self._watch_loop(c)
        self._publish(ProcState.RUNNING)

    def _watch_loop(self, c: Child) -> None:
        """Read a child's ``loop_<name>`` segment: its stack time and a fault its loop raised."""
        if c.loop is None:
            try:
                c.loop = Segment.attach(loop_segment_name(c.name), LOOP, namespace=self.namespace)
            except ShmError:
                return
        rec = c.loop_rec = c.loop.read()[0]
        if c.name == "driver":
            self.t_stack_ns = int(rec["t_ns"])
        kind = int(rec["fault"])
        if kind and not c.fault_code:
            c.fault_code = kind
            c.fault = rec["fault_text"].decode()
            if kind in (FaultKind.OVERRUN, FaultKind.SEGMENT, FaultKind.DEVICE):   # a fall: in the driver's result
                t_f = self.t_stack_ns if kind == FaultKind.DEVICE else int(rec["fault_t_ns"])  # arms: own wall clock
                self.faults.append({"process": c.name, "kind": FaultKind(kind).name.lower(),
                                    "t": t_f * 1e-9, "reason": c.fault, "t_wall": time.monotonic()})

    def _poll_recorder(self) -> None:
        """A recorder that stopped by itself (the disk filled up, it died) is a named fault of the stack, live
        (#19). It is reported, not acted on: the robot keeps its control (damping a walking robot because a log
        cannot be written would be the worse fault), so it does not make the stack state FAULT either."""
        if self.recorder is None or self.recorder_fault:
            return
        why = self.recorder.failure()
        if why:
            self.recorder_fault = why
            self.faults.append({"process": "recorder", "kind": "recorder", "reason": why,
                                "t": self.t_stack_ns * 1e-9, "t_wall": time.monotonic()})

    def poll(self) -> None:
        """Record processes that ended, were stopped or raised a fault since the last poll."""
        self._poll_recorder()
        for c in self.children:
            rc = c.proc.poll()
            if rc is None:
                self._watch_loop(c)
            if rc is None and not c.exit_reported and _is_stopped(c.proc.pid):
                c.exit_reported = True
                c.fault, c.fault_code = f"{c.name} stopped (SIGSTOP)", int(FaultKind.STOPPED)
                self.faults.append({"process": c.name, "kind": "stopped", "reason": "stopped (SIGSTOP)",
                                    "t": self.t_stack_ns * 1e-9, "t_wall": time.monotonic()})
                continue
            if rc is not None and not c.exit_reported:
                c.exit_reported = True
                if c.loop is not None:
                    self._watch_loop(c)     # its loop's last word: a fault it named on its way out (#19)
                if rc != 0:
                    why = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}"
                    if c.fault_code != FaultKind.SEGMENT:    # the named cause stays in its row
                        c.fault, c.fault_code = f"{c.name} {why}", int(FaultKind.EXITED)
                    self.faults.append({"process": c.name, "kind": "exited", "reason": why,
                                        "t": self.t_stack_ns * 1e-9, "t_wall": time.monotonic()})
        if safe_action([(c.name, FaultKind(c.fault_code)) for c in self.children
                        if c.fault_code in FaultKind._value2member_map_]) >= Action.DAMP:
            self.rec["damp"] = 1      # latched: the hardware driver reads it (the runners' gates compute it too)
        self._publish(ProcState.FAULT if any(c.fault_code for c in self.children)
                      or any(f["kind"] != "recorder" for f in self.faults) else ProcState.RUNNING)

    def stop(self, grace: float = 5.0) -> list[str]:
        """Terminate every child (SIGTERM, SIGCONT for stopped ones, SIGKILL after ``grace``), remove every segment
        of the namespace and the run folder. Returns the segments that could not be removed. SIGINT is ignored
        meanwhile: a second Ctrl-C cannot interrupt the clean-up."""
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
        try:
            try:
                self._publish(ProcState.STOPPED)   # first: a child told to stop knows the supervisor cleans up
            except Exception:  # noqa: BLE001
                pass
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
                if c.loop is not None:
                    c.loop.close()
                    c.loop = None
                if c.ready_fd >= 0 and c.keep_channel:
                    try:
                        os.close(c.ready_fd)
                    except OSError:
                        pass
            try:
                self._publish(ProcState.STOPPED)
            except Exception:  # noqa: BLE001
                pass
            self.seg.close(unlink=True)
            if self.started:
                remove_namespace(self.namespace)
                left = list_segments(self.namespace)
            else:   # a failed launch: only what this stack created, never another live writer's (#19)
                left = self._remove_own()
            self.final_stats = self.stats()      # the children wrote them on their way out
            if not self.keep_run_dir:
                shutil.rmtree(self.workdir, ignore_errors=True)
            self._janitor.terminate()   # cleaned up: the janitor has nothing to do
            self._janitor.wait()
            normal_scheduling()
            return left
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)

    def _remove_own(self) -> list[str]:
        """Unlink the namespace's segments this launch created (files that were not there when it started, closed
        ones included: a closed writer leaves no pid) or that its processes write; returns those that could not be
        removed. Another process's segment (a second stack's child, a ``bruce shm set`` or teleop writer of
        ``user``, a file of another user) is left alone: it is not ours to judge."""
        ours = {os.getpid(), *(c.proc.pid for c in self.children)}
        if self.recorder is not None:
            ours.add(self.recorder.pid)
        now = _segment_files(self.namespace)
        left = []
        for e in scan(self.namespace):
            writer = int(e.status.writer_pid) if e.status is not None else 0
            other_live = e.state == "live" and writer not in ours
            created = e.name in now and self._before.get(e.name) != now[e.name]
            if e.foreign or other_live or not (created or writer in ours):
                continue
            try:
                remove(self.namespace, e.name)
            except ShmError:
                left.append(e.name)
        return left

    def stats(self) -> dict[str, Any]:
        """Every child's loop statistics (after :meth:`stop`: as they were when the run folder was removed)."""
        if self.final_stats is not None:
            return self.final_stats
        out = {}
        for c in self.children:
            try:
                out[c.name] = json.loads(Path(c.stats_path).read_text())
            except (OSError, ValueError):
                out[c.name] = None
        return out


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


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


def _arms_argv(spec: StackSpec, sup: Supervisor) -> list[str]:
    """The arms process (bruce.threads.arms): ``--emulated`` behind the HIL driver; its stats file carries its
    summary (``arms``: health, faults), read before the run folder goes."""
    argv = child_argv("bruce.threads.arms", "--robot", spec.namespace, "--stats",
                      os.path.join(sup.workdir, "arms.stats.json"), "--parent", str(os.getpid()))
    if spec.driver == "hil" and _hil_arm_chain():   # the chain is the HIL driver's, MuJoCo's arms behind it
        argv += ["--emulated", "--ports-file", os.path.join(sup.workdir, "dynamixel-port.json")]
    elif spec.driver == "hil":
        argv.append("--emulated")
        for x in spec.inject:    # --inject reaches every emulator: the arm chain drops/corrupts/delays too
            argv += ["--inject", x]
    if spec.policy:
        argv += ["--sched-policy", spec.policy]
    return argv


def _hil_arm_chain() -> bool:
    """Arm bodies: the HIL driver runs the arms' emulated Dynamixel chain, backed by MuJoCo's arms (#25)."""
    robot = load_robot()
    return bool(robot.arms) and load_arms(robot).bodies


def _driver_argv(spec: StackSpec, sup: Supervisor, duration: float, scen_path: str | None,
                 pauses: list[float]) -> list[str]:
    result = os.path.join(sup.workdir, "result.json")
    stats = os.path.join(sup.workdir, "driver.stats.json")
    if spec.driver == "hardware":
        argv = child_argv("bruce.hw.process", "--robot", spec.namespace, "--summary-file",
                          os.path.join(sup.workdir, "hw-summary.json"), "--stats", stats,
                          "--parent", str(os.getpid()))
        if spec.scenario is not None:
            argv += ["--duration", repr(duration)]
        if spec.bringup:
            argv += ["--bringup"]
        return argv
    argv = child_argv("bruce.threads.process", "driver", "--robot", spec.namespace, "--runner", spec.runner,
                      "--driver", spec.driver, "--gait", spec.gait, "--duration", repr(duration), "--result", result,
                      "--stats", stats, "--parent", str(os.getpid()), "--seed", str(spec.seed),
                      *stack_rates(spec.wbc_rate).argv())
    if spec.policy:
        argv += ["--sched-policy", spec.policy]
    for x in spec.inject:
        argv += ["--inject", x]
    if spec.bringup:
        argv += ["--bringup"]
    if spec.driver == "hil" and _hil_arm_chain():
        argv += ["--arm-ports-file", os.path.join(sup.workdir, "dynamixel-port.json")]
    if scen_path is not None:
        argv += ["--scenario", scen_path]
    if pauses:
        argv += ["--pause-at", ",".join(repr(t) for t in pauses)]
    if spec.corrupt.get("driver"):
        argv += ["--corrupt", ",".join(f"{t!r}:{d!r}" for t, d in spec.corrupt["driver"])]
    if "driver" in spec.slow:
        argv += ["--slow", "%r:%r" % spec.slow["driver"]]
    return argv


class _OneInterrupt:
    """SIGINT handler for one run: the first Ctrl-C raises :class:`KeyboardInterrupt` (the run stops and cleans
    up), every later one is only counted. A terminal sends Ctrl-C to the whole process group, so the driver may
    end on it before this process sees it, and an impatient operator presses it twice: neither may cut the
    clean-up short or turn an interrupted run into an error."""

    def __init__(self) -> None:
        self.count = 0
        self.armed = True     # False once the run is ending anyway: a Ctrl-C then only marks it interrupted

    def __call__(self, signum: int, frame: Any) -> None:
        self.count += 1
        if self.count == 1 and self.armed:
            self.armed = False
            raise KeyboardInterrupt


def _run(spec: StackSpec, ctrl_c: _OneInterrupt) -> RunResult:
    ns = spec.namespace
    recorder = None
    if spec.record:
        from bruce.log.recorder import start_recorder

        recorder = start_recorder(ns, spec.record)   # before any segment exists: it records them from their creation
    sup = Supervisor(ns, spec.runner, keep_run_dir=spec.keep_run_dir, recorder=recorder)
    if spec.on_starting is not None:    # past every refusal: what follows (spawning, warm-up) takes seconds
        spec.on_starting(ns)
    cfg = load_runtime()
    if spec.policy is not None:
        cfg = replace(cfg, policy=spec.policy)
    if spec.runner == "realtime":     # the watchdog of the stack: above every loop (config/runtime.toml)
        apply_realtime("supervisor", cfg)
    scen_path = None
    user = None
    duration = spec.duration
    if spec.scenario is not None:
        duration = spec.scenario.duration if duration is None else duration
        if spec.driver != "hardware":
            from bruce.sim.scenario import scenario_to_json

            scen_path = os.path.join(sup.workdir, "scenario.json")
            Path(scen_path).write_text(scenario_to_json(spec.scenario))
    duration = 1e9 if duration is None else duration
    by_time: dict[float, list[tuple[str, str]]] = {}
    for proc_name, kind, t_f in spec.faults:
        by_time.setdefault(float(t_f), []).append((proc_name, kind))
    fault_log: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    wall = 0.0
    interrupted = False
    result: dict[str, Any] | None = None
    log: dict[str, np.ndarray] = {}
    left: list[str] = []
    try:
        # inside the try: a user segment held by another writer fails the launch through stop() like any other
        if spec.scenario is None:
            _create_user_segment(ns)
            robot = load_robot()
            arms = load_arms(robot) if robot.arms else None
            if arms is not None and (arms.bodies or spec.driver in ARM_DRIVERS):   # the operator's arm goals (#25)
                _create_arms_command_segment(ns, arms.hold)
        elif spec.driver == "hardware":      # the launcher is the operator, on the wall clock
            user = Segment.create("user", SCHEMAS["user"], namespace=ns)
            user.write(SCHEMAS["user"].record(mode=int(UserMode.STAND), source=int(Source.SCRIPT),
                                              t_ns=time.monotonic_ns()))
        for name in spec.components:
            extra = ["--gait", spec.gait, *(["--sched-policy", spec.policy] if spec.policy else []),
                     *stack_rates(spec.wbc_rate).argv()]
            if spec.corrupt.get(name):
                extra += ["--corrupt", ",".join(f"{t!r}:{d!r}" for t, d in spec.corrupt[name])]
            if name in spec.slow:
                extra += ["--slow", "%r:%r" % spec.slow[name]]
            sup.spawn(name, extra)
        if spec.driver in ARM_DRIVERS:    # the arms' Dynamixel process (#25): the robot's servos or an emulated chain
            sup._spawn("arms", _arms_argv(spec, sup))
        driver = sup._spawn("driver", _driver_argv(spec, sup, duration, scen_path, sorted(by_time)),
                            keep_channel=bool(by_time))
        sup.wait_ready(timeout=300.0 if spec.driver == "hardware" else 180.0)
        sup.started = True
        for name, argv in spec.tools:
            sup.spawn_cmd(name, list(argv))
        if spec.tools:
            sup.wait_ready()
        if spec.on_running is not None:
            spec.on_running(ns)
        t_start = time.perf_counter()
        chan = driver.ready_fd if by_time else None
        buf = b""
        poll_s = 0.02 if spec.runner == "realtime" else 0.05   # overrun seen within 20 ms of its rule
        try:
            while driver.proc.poll() is None:
                if user is not None:
                    c = spec.scenario.command_at(time.perf_counter() - t_start)
                    user.write(SCHEMAS["user"].record(mode=int(UserMode.STAND), source=int(Source.SCRIPT),
                                                      walk=int(c.walk), vx=c.vx, vy=c.vy, yaw_rate=c.yaw_rate,
                                                      t_ns=time.monotonic_ns()))
                if chan is not None:
                    r, _, _ = select.select([chan], [], [], poll_s)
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
                    time.sleep(poll_s)
                sup.poll()
        except KeyboardInterrupt:
            interrupted = True
        ctrl_c.armed = False
        interrupted = interrupted or ctrl_c.count > 0
        sup.poll()
        wall = time.perf_counter() - t_start
        result_path = os.path.join(sup.workdir, "result.json")
        if spec.driver == "hardware":
            hw = os.path.join(sup.workdir, "hw-summary.json")
            result = json.loads(Path(hw).read_text()) if os.path.exists(hw) else {}
        elif not interrupted and driver.proc.returncode == 0 and not os.path.exists(result_path):
            # a Ctrl-C to the process group reached the driver first (it stopped cleanly, without a result) and
            # this process's own SIGINT has not come yet: an interrupted run, not a failed driver (the handler
            # is disarmed: that SIGINT, when it comes, is only counted)
            interrupted = True
        elif not interrupted and (driver.proc.returncode != 0 or not os.path.exists(result_path)):
            if driver.fault_code != FaultKind.SEGMENT:  # a segment fault it named: the summary's faults say it
                raise RuntimeError(f"the driver process failed (exit code {driver.proc.returncode})")
        elif not interrupted:
            result = json.loads(Path(result_path).read_text())
            log = dict(np.load(result_path + ".npz"))
    except KeyboardInterrupt:     # during start-up (spawning, warm-up, the announcement): stop as from the loop
        interrupted = True
    finally:
        ctrl_c.armed = False
        try:
            left = sup.stop()
        finally:
            rec_stats = recorder.stop() if recorder is not None else None
            if user is not None:
                user.close(unlink=True)
    stats = sup.stats()
    arms_run = (stats.get("arms") or {}).pop("arms", None)   # the arms process's health and faults (#25)
    faults = [{k: f[k] for k in ("process", "kind", "t", "reason") if k in f} for f in sup.faults]
    if spec.driver == "hardware" or result is None:
        summary: dict[str, Any] = {"scenario": spec.scenario.name if spec.scenario else None, "faults": faults,
                                   "timing": {"wall_s": wall, "total_wall_s": time.perf_counter() - t0,
                                              "processes": stats}}
        if result:
            summary.update({"hw_faults": result.get("hw_faults", {}), "final_state": result.get("final_state"),
                            "cycle_p50_us": result.get("cycle_p50_us"), "cycle_p99_us": result.get("cycle_p99_us"),
                            "overruns": result.get("overruns")})
    else:
        summary = summary_from_result(spec.scenario, result, wall, stats, time.perf_counter() - t0, faults)
        if spec.driver == "hil":
            summary["hw_faults"] = result.get("hw_faults", {})
            summary["emulated"] = True
    if arms_run is not None:
        summary["hw_faults"] = {**(summary.get("hw_faults") or {}), "arms": arms_run}
    if left:
        summary["segments_left"] = left
    if rec_stats is not None:
        summary["record"] = {"file": os.path.abspath(spec.record), "messages": rec_stats["messages"],
                             "gaps": rec_stats["gaps"], "bytes": rec_stats["bytes"],
                             "failed": rec_stats.get("failed") or None}
    if spec.faults and result is not None and "damping_events" in result:
        t_fault = min(f["t"] for f in fault_log) if fault_log else None
        damp = [t for t in result["damping_events"] if t_fault is not None and t >= t_fault - 1e-9]
        summary["damping_after_ms"] = (damp[0] - t_fault) * 1e3 if damp else None
        summary["fault"] = {"injected": fault_log,
                            "reported": [{"process": f["process"], "reason": f["reason"]} for f in sup.faults]}
    if spec.slow and result is not None and "damping_events" in result:
        summary["slow"] = {p: {"t": t, "ms": ms} for p, (t, ms) in spec.slow.items()}
    return RunResult(summary, log, ns, interrupted, sup.workdir if spec.keep_run_dir else None)


def run_process_scenario(robot, scenario, runner: str = "lockstep", gait: str = "walk",
                         robot_name: str | None = None, faults: list[tuple[str, str, float]] = (),
                         duration: float | None = None, on_running=None,
                         corrupt: dict[str, list[tuple[float, float]]] | None = None,
                         record: str | None = None, tools: list[tuple[str, list[str]]] = (),
                         slow: dict[str, tuple[float, float]] | None = None, driver: str = "sim",
                         keep_run_dir: bool = False) -> tuple[RunResult, dict[str, Any]]:
    """``Supervisor.run`` with keyword arguments (tests, benchmarks): returns ``(run_result, summary)``."""
    del robot   # every process loads config/robot.toml itself
    spec = StackSpec(robot_name or f"sim{os.getpid()}", scenario, runner, driver, gait, duration,
                     faults=tuple(faults), corrupt=dict(corrupt or {}), slow=dict(slow or {}), record=record,
                     tools=tuple((n, tuple(a)) for n, a in tools), keep_run_dir=keep_run_dir, on_running=on_running)
    res = Supervisor.run(spec)
    return res, res.summary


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


def _segment_files(ns: str) -> dict[str, int]:
    """The namespace's segment files: name -> inode."""
    out = {}
    prefix = f"bruce.{ns}."
    for f in os.listdir("/dev/shm"):
        if f.startswith(prefix):
            try:
                out[f[len(prefix):]] = os.stat(f"/dev/shm/{f}").st_ino
            except FileNotFoundError:
                pass
    return out


def _refuse_held_names(ns: str) -> None:
    """Before anything is created: a segment name of the namespace that another user holds, or that a live process
    writes, makes the launch fail in one line naming the file and its owner or writer (#19), instead of a child
    failing its start-up on it. The e-stop latch is written by any tool for an instant: not a holder."""
    for e in scan(ns):
        if e.foreign:
            raise ForeignSegment(e.error)
        if e.state == "live" and e.name != "estop" and e.status is not None:
            raise WriterExists(f"{shm_path(ns, e.name)} is written by live pid {e.status.writer_pid}, not by a stack "
                               f"of this namespace: stop it or choose another --robot")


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


def _create_arms_command_segment(ns: str, hold: np.ndarray) -> None:
    """Create the operator's ``arms_command`` segment (``active`` 0: the arms hold the configured posture; the goal
    fields hold it too, so that `bruce shm set arms_command active=1 r_elbow=1.2` moves one joint) and release it,
    as :func:`_create_user_segment` does for ``user``; the driver reads it (issue 25)."""
    a = Segment.create("arms_command", SCHEMAS["arms_command"], namespace=ns, unlink_on_exit=False)
    rec = SCHEMAS["arms_command"].zeros()
    for name, q in zip(ARM_JOINTS, hold):
        rec[name] = q
    rec["t_ns"] = time.monotonic_ns()
    a.write(rec)
    a.close(unlink=False)


def check_runner(runner: str) -> None:
    if runner not in ("lockstep", "realtime"):
        raise UserError(f"unknown runner {runner!r}")
