"""The hardware driver's devices: opening them (the robot's ports, or emulators), the run summary, and the
documented command ``python -m bruce.hw.process``.

The process loop itself is the stack's one loop (:mod:`bruce.threads.hardware`: real-time clock, loop health and
overrun rule, the scheduling of ``config/runtime.toml``, segment checks); this module only knows the hardware, and
``bruce.hw`` does not import ``bruce.threads`` (layers import downwards), so this command hands over to that
program with ``exec`` (same pid: ``--parent`` and ``--ready-fd`` keep working).

    python -m bruce.hw.process [--robot NS] [--emulated [--no-hil] [--inject KIND:RATE ...]]
                               [--ports-file F] [--duration S] [--summary-file F]

``--emulated`` starts ``bruce.hw.emulate`` (the devices on pseudo-terminals, MuJoCo-backed unless ``--no-hil``)
as a child process and drives it through the real serial code; ``--ports-file`` connects to an emulator already
running; neither: the real ports of config/hardware.toml.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bruce.config import load_robot
from bruce.hw.driver import HardwareDriver
from bruce.hw.imu_driver import ImuBoard
from bruce.hw.link import SerialLink
from bruce.hw.rig import make_bear_backend, open_devices
from bruce.hw.settings import HardwareSettings, load_hardware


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



@dataclass
class HardwareSetup:
    """The opened devices of one hardware driver process, and the emulator it started (if any).
    ``emulated``: the devices are emulators (``--emulated`` or ``--ports-file``): Python threads on a shared
    machine, run with :func:`emulated_settings`."""

    driver: HardwareDriver
    settings: HardwareSettings
    emulated: bool
    emu_proc: subprocess.Popen | None = None
    emu_summary: str | None = None
    tmpdir: str | None = None

    def after_start(self) -> None:
        """The devices are configured: the emulated bus cycles get the emulated run's deadline again."""
        if self.emulated:
            self.driver.act.bus.margin_ns = int(self.settings.bear.timeout_margin_s * 1e9)

    def close(self) -> dict | None:
        """Stop the emulator this process started and return its summary (None without one); the temporary
        folder (ports and summary files) is removed, not left in /tmp."""
        out = None
        if self.emu_proc is not None:
            self.emu_proc.send_signal(signal.SIGTERM)
            try:
                self.emu_proc.wait(10)
            except subprocess.TimeoutExpired:
                self.emu_proc.kill()
                self.emu_proc.wait()
            if self.emu_summary and os.path.exists(self.emu_summary):
                out = json.loads(Path(self.emu_summary).read_text())
            self.emu_proc = None
        if self.tmpdir is not None:
            shutil.rmtree(self.tmpdir, ignore_errors=True)
            self.tmpdir = None
        return out


def open_hardware(ns: str, emulated: bool = False, hil: bool = True, inject: list[str] | None = None,
                  ports_file: str | None = None, bringup: bool = False) -> HardwareSetup:
    """The hardware driver over the robot's ports (config/hardware.toml), over emulators it starts
    (``emulated``), or over running emulators (``ports_file``). Not started yet (:meth:`HardwareDriver.start`)."""
    robot = load_robot()
    settings = load_hardware()
    setup = None
    tmpdir = emu_proc = emu_summary = None
    try:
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
        setup = HardwareSetup(drv, settings, ports is not None, emu_proc, emu_summary, tmpdir)
        return setup
    finally:
        if setup is None:          # the devices could not be opened: nothing left behind
            HardwareSetup(None, settings, True, emu_proc, emu_summary, tmpdir).close()  # type: ignore[arg-type]


def hardware_summary(setup: HardwareSetup, start_report: dict, work_p50_us: float | None,
                     work_p99_us: float | None, overruns: int) -> dict:
    """The hardware process's JSON summary (``--summary-file``): start-up report, hardware faults and counters,
    bus cycle time p50/p99 [us], overruns (late cycles by the overrun rule), final state and its reason."""
    drv = setup.driver
    nan = float("nan")
    return {"start": start_report, "hw_faults": drv.health(),
            "cycle_p50_us": nan if work_p50_us is None else float(work_p50_us),
            "cycle_p99_us": nan if work_p99_us is None else float(work_p99_us), "overruns": int(overruns),
            "final_state": drv.state.name.lower(), "reason": drv.reason}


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
    cmd = [sys.executable, "-I", "-m", "bruce.threads.hardware", "--robot", a.robot or load_robot().name]
    for flag, on in (("--emulated", a.emulated), ("--no-hil", a.no_hil), ("--skip-ramp", a.skip_ramp),
                     ("--bringup", a.bringup)):
        if on:
            cmd.append(flag)
    for opt, val in (("--ports-file", a.ports_file), ("--duration", a.duration), ("--summary-file", a.summary_file),
                     ("--ready-fd", a.ready_fd), ("--parent", a.parent), ("--stats", a.stats)):
        if val is not None:
            cmd += [opt, str(val) if not isinstance(val, float) else repr(val)]
    for x in a.inject:
        cmd += ["--inject", x]
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, cmd)    # the one loop (bruce.threads.hardware); does not return


if __name__ == "__main__":
    raise SystemExit(main())
