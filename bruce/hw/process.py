"""The hardware driver process: :class:`bruce.hw.driver.HardwareDriver` looped over the blackboard.

Writes ``sense``, ``joints`` (every cycle) and ``hw_health`` (every ``health_every`` cycles); reads
``command_joints`` (the newest record; stale when its publication, the segment's monotonic write time, is older
than ``command_deadline_s``: :mod:`bruce.control.joint_command`) and ``user.estop``. Those two segments may appear later (attached lazily). Paced at
``driver.rate_hz`` by sleeping to each deadline. Always ends in damping (SIGTERM, SIGINT, an exception, the end of
``--duration``), then removes its segments.

    python -m bruce.hw.process [--robot NS] [--emulated [--no-hil] [--inject KIND:RATE ...]]
                               [--ports-file F] [--duration S] [--summary-file F]

``--emulated`` starts ``bruce.hw.emulate`` (the devices on pseudo-terminals, MuJoCo-backed unless ``--no-hil``)
as a child process and drives it through the real serial code; ``--ports-file`` connects to an emulator already
running; neither: the real ports of config/hardware.toml.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from bruce.config import load_robot
from bruce.errors import UserError
from bruce.hw.driver import HardwareDriver
from bruce.hw.health import HW_HEALTH, health_record
from bruce.hw.settings import HardwareSettings, load_hardware
from bruce.shm.errors import ShmError, segment_fault_text
from bruce.shm.estop import EstopMonitor


def _try_attach(name: str, ns: str):
    from bruce.shm import Segment
    from bruce.shm.errors import ShmError

    try:
        return Segment.attach(name, None if name == "hw_health" else _schema(name), namespace=ns)
    except ShmError:
        return None


def _schema(name: str):
    from bruce.shm.schemas import get_schema

    return get_schema(name)


def emulated_settings(s: HardwareSettings) -> HardwareSettings:
    """Emulation on a shared development machine: wider deadlines (the emulator is Python, sharing 2 cores with
    the whole stack; stalls of 100 ms were seen at load average 10) and a 1 s actuator watchdog (20 ms trips on
    scheduler stalls that no real BEAR sees). The fault reactions themselves are tested with the real settings."""
    return s.with_(bear={"timeout_margin_s": max(s.bear.timeout_margin_s, 0.005),
                         "watchdog_us": max(s.bear.watchdog_us, 1_000_000)},
                   driver={"joint_deadline_s": max(s.driver.joint_deadline_s, 1.0)})


def emulated_startup_settings(s: HardwareSettings) -> HardwareSettings:
    """The start-up transactions (ping, configuration read-back, enable) of an emulated run: not real-time, so
    their per-transaction deadline is a hang guard of 1 s (a reply that arrives after a short deadline is flushed
    by the next transaction: a Python emulator descheduled for tens of ms on a loaded machine failed the start)."""
    return s.with_(bear={"timeout_margin_s": max(s.bear.timeout_margin_s, 1.0)})


def start_emulator(hil: bool, inject: list[str], workdir: str, ns: str | None = None
                   ) -> tuple[subprocess.Popen, dict, str]:
    pf = os.path.join(workdir, "ports.json")
    sf = os.path.join(workdir, "emulator-summary.json")
    cmd = [sys.executable, "-m", "bruce.hw.emulate", "--ports-file", pf, "--summary-file", sf]
    if ns:
        cmd += ["--robot", ns]
    if not hil:
        cmd.append("--no-hil")
    for x in inject:
        cmd += ["--inject", x]
    proc = subprocess.Popen(cmd)
    t_end = time.monotonic() + 60.0
    while not os.path.exists(pf):
        if proc.poll() is not None or time.monotonic() > t_end:
            proc.kill()
            raise RuntimeError("the emulator process did not start")
        time.sleep(0.02)
    return proc, json.loads(Path(pf).read_text()), sf


def run(ns: str | None = None, emulated: bool = False, hil: bool = True, inject: list[str] | None = None,
        ports_file: str | None = None, duration: float | None = None, summary_file: str | None = None,
        skip_ramp: bool = False, health_every: int = 100, stop: threading.Event | None = None,
        ready_fd: int | None = None, bringup: bool = False) -> dict:
    from bruce.hw.imu_driver import ImuBoard
    from bruce.hw.link import SerialLink
    from bruce.hw.rig import make_bear_backend, open_devices
    from bruce.shm import Segment
    from bruce.shm.schemas import JOINTS, SENSE

    robot = load_robot()
    ns = ns or robot.name
    settings = load_hardware()
    stop = stop or threading.Event()
    emu_proc, emu_summary, tmpdir = None, None, None
    if emulated:
        tmpdir = tempfile.mkdtemp(prefix="bruce-hw-")
        emu_proc, ports, emu_summary = start_emulator(hil, inject or [], tmpdir, ns)
    elif ports_file:
        ports = json.loads(Path(ports_file).read_text())
    else:
        ports = None
    if ports is not None:
        settings = emulated_settings(settings)
        drv = HardwareDriver(robot, settings, make_bear_backend(robot, emulated_startup_settings(settings),
                                                                ports["bear"]),
                             ImuBoard(SerialLink(ports["imu"], settings.imu.baud), settings.imu))
    else:
        drv = open_devices(robot, settings)
    drv.power.bringup = bool(bringup)  # explicit only: torque limits x [health] bringup_torque_scale (#19)
    segs = [Segment.create("sense", SENSE, namespace=ns), Segment.create("joints", JOINTS, namespace=ns),
            Segment.create("hw_health", HW_HEALTH, namespace=ns)]
    sense_seg, joints_seg, health_seg = segs
    cmd_seg = user_seg = sup_seg = None
    sup_damped = False
    latch = EstopMonitor(ns)  # the e-stop any local tool latches (bruce shm estop), whoever writes `user` (#19)
    period_ns = int(1e9 / settings.driver.rate_hz)
    verify_every = max(1, int(settings.driver.rate_hz) // 2)   # Segment.verify costs two syscalls: every 0.5 s
    durations: deque[int] = deque(maxlen=2000)
    overruns = 0
    summary: dict = {}
    try:
        gc.collect()
        gc.freeze()  # before enabling: a full collection must not stall the first cycles (actuator watchdog)
        summary["start"] = drv.start(skip_ramp=skip_ramp)
        if ports is not None:  # the bus cycles from now on: the emulated run's deadline again
            drv.act.bus.margin_ns = int(settings.bear.timeout_margin_s * 1e9)
        if ready_fd is not None:  # the runtime's start-up handshake: devices configured, segments exist
            os.write(ready_fd, f"ready driver {os.getpid()}\n".encode())
            os.close(ready_fd)
        t_end = time.monotonic() + duration if duration else None
        next_t = time.monotonic_ns()
        k = 0
        last_cmd_seq = -1
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            t0 = time.monotonic_ns()
            if cmd_seg is None and k % 100 == 0:
                cmd_seg = _try_attach("command_joints", ns)
            if user_seg is None and k % 100 == 50:
                user_seg = _try_attach("user", ns)
            if sup_seg is None and k % 100 == 25:
                sup_seg = _try_attach("supervisor", ns)
            if sup_seg is not None and k % 10 == 5:   # the supervisor's verdict gates this actuator path too (#19)
                srec, sseq, _ = sup_seg.read()
                if sseq and srec["damp"] and not sup_damped:
                    n = int(srec["n_proc"])
                    why = next((srec["fault_text"][i].decode(errors="replace") for i in range(n)
                                if srec["fault_code"][i]), "fault")
                    drv.estop(f"supervisor: {why}")   # latched hardware damping, as the e-stop
                    sup_damped = True
            cmd = written = None
            if cmd_seg is not None:
                rec, seq, _ = cmd_seg.read()
                if seq and seq != last_cmd_seq:
                    # judged by the driver's one command interpretation: age = now minus the monotonic write time
                    # the segment header recorded (never a stamp inside the record)
                    cmd, written = rec, cmd_seg.last_write_ns()
                    last_cmd_seq = seq
            estop = False
            if user_seg is not None:
                urec, useq, _ = user_seg.read()
                estop = bool(useq and urec["estop"])
            estop = latch.active() or estop  # polled every cycle: latches the driver's hardware damping
            if k % verify_every == 0:   # the blackboard still the stack's: not replaced, chmod-ed, truncated (#19)
                for seg in (*segs, cmd_seg, user_seg, sup_seg):
                    try:
                        if seg is not None:
                            seg.verify()
                    except ShmError as e:
                        drv.estop(segment_fault_text(seg.name, e))   # latched hardware damping, with the reason
                        break
            out = drv.step(cmd, written, user_estop=estop)
            sense_seg.write(SENSE.record(**out.sense))
            joints_seg.write(JOINTS.record(**out.joints))
            dur = time.monotonic_ns() - t0
            durations.append(dur)
            if k % health_every == 0:
                d = np.asarray(durations, float) / 1e3
                health_seg.write(health_record(drv, float(np.percentile(d, 50)), float(np.percentile(d, 99)),
                                               overruns))
            k += 1
            next_t += period_ns
            now = time.monotonic_ns()
            if now > next_t:
                overruns += 1
                next_t = now
            else:
                time.sleep((next_t - now) / 1e9)
    finally:
        try:
            drv.stop()
        finally:
            gc.unfreeze()
            d = np.asarray(durations, float) / 1e3 if durations else np.array([np.nan])
            summary["hw_faults"] = drv.health()
            summary["cycle_p50_us"] = float(np.percentile(d, 50))
            summary["cycle_p99_us"] = float(np.percentile(d, 99))
            summary["overruns"] = overruns
            summary["final_state"] = drv.state.name.lower()
            summary["reason"] = drv.reason
            for s in segs:
                s.close(unlink=True)
            for seg in (cmd_seg, user_seg, sup_seg):
                if seg is not None:
                    seg.close()
            latch.close()
            if emu_proc is not None:
                emu_proc.send_signal(signal.SIGTERM)
                try:
                    emu_proc.wait(10)
                except subprocess.TimeoutExpired:
                    emu_proc.kill()
                if emu_summary and os.path.exists(emu_summary):
                    summary["emulator"] = json.loads(Path(emu_summary).read_text())
            if tmpdir is not None:  # the emulator's ports and summary files: read, not left in /tmp
                shutil.rmtree(tmpdir, ignore_errors=True)
            if summary_file:
                from bruce.jsonout import to_jsonable

                Path(summary_file).write_text(json.dumps(to_jsonable(summary)))
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bruce.hw.process", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", help="blackboard namespace (default: robot name from config)")
    ap.add_argument("--emulated", action="store_true", help="start the device emulators (HIL) as a child process")
    ap.add_argument("--no-hil", action="store_true", help="with --emulated: simple rotors instead of MuJoCo")
    ap.add_argument("--inject", action="append", default=[], metavar="KIND:RATE",
                    help="with --emulated: fault injection, e.g. corrupt:0.005 drop:0.01")
    ap.add_argument("--ports-file", help="connect to a running emulator (JSON written by bruce.hw.emulate)")
    ap.add_argument("--duration", type=float, help="stop (in damping) after this many seconds")
    ap.add_argument("--summary-file", help="write the JSON summary (hw_faults, timing) here at exit")
    ap.add_argument("--skip-ramp", action="store_true", help="hold the measured pose instead of ramping to stand")
    ap.add_argument("--bringup", action="store_true", help="bring-up mode: torque limits scaled by hardware.toml "
                    "[health] bringup_torque_scale (robot on a stand; shown in `bruce shm ls`, docs/safety.md)")
    ap.add_argument("--ready-fd", type=int, help="write 'ready driver PID' here once the devices are up")
    ap.add_argument("--parent", type=int, help="the supervisor's pid: stop (in damping) when it is gone")
    ap.add_argument("--stats", help="loop statistics JSON file, written at exit (the supervisor's run summary)")
    a = ap.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if a.parent is not None:      # a dead supervisor (SIGKILL) must not leave the robot running: check every 0.2 s
        def watch_parent() -> None:
            while not stop.wait(0.2):
                if os.getppid() != a.parent:
                    stop.set()

        threading.Thread(target=watch_parent, daemon=True).start()
    try:
        out = run(a.robot, a.emulated, not a.no_hil, a.inject, a.ports_file, a.duration, a.summary_file, a.skip_ramp,
                  stop=stop, ready_fd=a.ready_fd, bringup=a.bringup)
    except UserError as e:  # a device that cannot be opened, a bad config: one line, as every bruce command
        sys.stderr.write(f"bruce hardware driver: error: {e}\n")
        return 2
    if a.stats:
        Path(a.stats).write_text(json.dumps({"period_p99_us": None, "work_p50_us": out.get("cycle_p50_us"),
                                             "work_p99_us": out.get("cycle_p99_us"), "overruns": out.get("overruns"),
                                             "policy": "other"}))
    return 0 if out.get("final_state") == "damped" else 1


if __name__ == "__main__":
    raise SystemExit(main())
