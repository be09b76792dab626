"""The hardware driver process on the one loop: ``python -m bruce.threads.hardware [options]``.

:class:`bruce.hw.driver_component.HardwareDriverComponent` (the robot's devices, or emulated ones) run by the same
pieces as every other process of the stack (:mod:`bruce.threads.loop`): the real-time clock (absolute deadlines at
``config/hardware.toml`` ``driver.rate_hz``), :class:`~bruce.threads.loop.LoopHealth` (period and work histograms,
the overrun rule, the ``loop_driver`` segment the supervisor watches, the periodic :meth:`Segment.verify` of every
segment it reads or writes), the scheduling of ``config/runtime.toml`` (role ``driver``: SCHED_FIFO, CPU, mlockall)
and the collector frozen before the first bus cycle. What stays the hardware's own is its reaction, latched
hardware damping (:meth:`bruce.hw.driver.HardwareDriver.estop`) with the reason, to: the supervisor's damping verdict
(``supervisor.damp``, read every 10 cycles), the e-stop latch and ``user.estop``, a segment that changed under it.

Writes ``sense``, ``joints`` (every cycle) and ``hw_health`` (every 100 cycles); reads ``command_joints`` (a new
record is passed with the segment's monotonic write time: its age is judged by the driver's one command
interpretation, :mod:`bruce.control.joint_command`), ``user`` and ``supervisor``, attached lazily (the control
processes may start later). Unlike a simulated driver it does not wait for the stack's RUNNING: it brings the robot
to standing and holds it while the controllers warm up. It always ends in damping (SIGTERM, SIGINT, a dead parent,
an exception, the end of ``--duration``), then removes its segments and writes ``--summary-file`` and ``--stats``.
``python -m bruce.hw.process`` (the documented command) hands over to this program.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

from bruce.config import load_runtime
from bruce.errors import UserError
from bruce.hw.driver import DriverState
from bruce.hw.driver_component import HardwareDriverComponent
from bruce.hw.health import HW_HEALTH, health_record
from bruce.hw.process import HardwareSetup, hardware_summary, open_hardware
from bruce.jsonout import to_jsonable
from bruce.shm import Segment
from bruce.shm.errors import ShmError
from bruce.shm.estop import EstopMonitor
from bruce.shm.schemas import JOINTS, SENSE, get_schema
from bruce.threads.loop import LoopHealth, RealtimeClock, parent_alive, removes_own_outputs, supervisor_gone
from bruce.threads.overrun import FaultKind
from bruce.threads.process import set_parent_death_signal
from bruce.threads.rt import apply_realtime, freeze_gc, normal_scheduling, thaw_gc

_ATTACH_EVERY = 100      # cycles between attempts to attach an input that does not exist yet (a syscall each)
_VERDICT_EVERY = 10      # cycles between reads of the supervisor's verdict
_HEALTH_EVERY = 100      # cycles between hw_health records


def _try_attach(name: str, ns: str) -> Segment | None:
    try:
        return Segment.attach(name, get_schema(name), namespace=ns)
    except ShmError:
        return None


def _verdict_reason(srec) -> str | None:
    """The supervisor's latched damping verdict as a reason (None: no verdict)."""
    if not int(srec["damp"]):
        return None
    n = int(srec["n_proc"])
    why = next((srec["fault_text"][i].decode(errors="replace") for i in range(n) if srec["fault_code"][i]), "fault")
    return f"supervisor: {why}"


def drive_hardware(comp: HardwareDriverComponent, ns: str, health: LoopHealth, stop, duration: float | None,
                   outs: dict[str, Segment], ins: dict[str, Segment]) -> None:
    """The loop: one bus cycle per deadline until ``stop()`` or ``duration`` [s]. ``ins`` is filled as the
    inputs appear (the caller closes them)."""
    drv = comp.drv
    sense_seg, joints_seg, health_seg = outs["sense"], outs["joints"], outs["hw_health"]
    latch = EstopMonitor(ns)     # the e-stop any local tool latches (bruce shm estop), whoever writes `user` (#19)
    clock = RealtimeClock(comp.rate_hz)
    t_start = time.monotonic_ns()
    t_end = None if not duration else t_start + int(duration * 1e9)
    last_cmd_seq = -1
    k = 0
    try:
        clock.start()
        while not stop():
            t0 = time.monotonic_ns()
            if t_end is not None and t0 >= t_end:
                break
            for j, name in enumerate(("command_joints", "supervisor", "user")):
                if name not in ins and k % _ATTACH_EVERY == j * _ATTACH_EVERY // 4:
                    seg = _try_attach(name, ns)
                    if seg is not None:
                        ins[name] = seg
                        health.watch([*outs.values(), *ins.values()])
            sup = ins.get("supervisor")
            if sup is not None and k % _VERDICT_EVERY == 5 and drv.state != DriverState.DAMPED:
                srec, sseq, _ = sup.read()
                why = _verdict_reason(srec) if sseq else None
                if why is not None:
                    drv.estop(why)          # latched hardware damping, as the e-stop
            inputs: dict = {"command_joints": None, "user": None}
            written: dict[str, int] = {}
            cmd_seg = ins.get("command_joints")
            if cmd_seg is not None:
                rec, seq, _ = cmd_seg.read()
                if seq and seq != last_cmd_seq:
                    # a new record, with the monotonic write time the segment header recorded (never a stamp
                    # inside the record); the same record is not offered again: it ages in the interpreter
                    inputs["command_joints"], written["command_joints"] = rec, cmd_seg.last_write_ns()
                    last_cmd_seq = seq
            user_seg = ins.get("user")
            if user_seg is not None:
                urec, useq, _ = user_seg.read()
                inputs["user"] = urec if useq else None
            if latch.active():          # polled every cycle: latches the driver's hardware damping
                u = inputs["user"].copy() if inputs["user"] is not None else get_schema("user").zeros()
                u["estop"] = 1
                inputs["user"] = u
            now = time.monotonic_ns()
            out = comp.step(k, (now - t_start) * 1e-9, inputs, written_ns=written, now_ns=now)
            sense_seg.write(out["sense"])
            joints_seg.write(out["joints"])
            if k % _HEALTH_EVERY == 0:
                health_seg.write(health_record(drv, health.work.percentile(50) or float("nan"),
                                               health.work.percentile(99) or float("nan"), health.late_total))
            health.account(t0, time.monotonic_ns(), k, time.monotonic_ns() - t_start)
            if health.fault == FaultKind.SEGMENT and drv.state != DriverState.DAMPED:
                drv.estop(health.fault_text)   # a segment replaced, chmod-ed or truncated: latched, with the reason
            k += 1
            clock.wait()
    finally:
        latch.close()


def run(args: argparse.Namespace) -> int:
    parent = args.parent if args.parent is not None else os.getppid()
    flag = {"stop": False}

    def on_signal(signum, frame) -> None:
        flag["stop"] = True

    set_parent_death_signal()           # SIGTERM when the supervisor dies: the loop ends in damping
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def stop() -> bool:     # a dead supervisor (SIGKILL) must not leave the robot running
        return flag["stop"] or (args.parent is not None and not parent_alive(parent))

    cfg = load_runtime()
    if args.sched_policy:
        cfg = replace(cfg, policy=args.sched_policy)
    ns = args.robot
    try:
        setup: HardwareSetup = open_hardware(ns, args.emulated, not args.no_hil, args.inject, args.ports_file,
                                             args.bringup)
    except UserError as e:  # a device that cannot be opened, a bad config: one line, as every bruce command
        sys.stderr.write(f"bruce hardware driver: error: {e}\n")
        return 2
    comp = HardwareDriverComponent(setup.driver, skip_ramp=args.skip_ramp)
    outs: dict[str, Segment] = {}
    ins: dict[str, Segment] = {}
    health = None
    hyg = None
    summary: dict = {}
    try:
        outs = {"sense": Segment.create("sense", SENSE, namespace=ns),
                "joints": Segment.create("joints", JOINTS, namespace=ns),
                "hw_health": Segment.create("hw_health", HW_HEALTH, namespace=ns)}
        hyg = apply_realtime("driver", cfg)
        # emulated devices are Python threads on a shared development machine (their deadlines are widened too,
        # bruce.hw.process.emulated_settings): the overrun rule is the robot's, its figures are still measured
        health = LoopHealth("driver", comp.rate_hz, cfg, ns, judge=not setup.emulated, fifo=hyg.policy == "fifo",
                            priority=hyg.priority)
        health.watch(list(outs.values()))
        freeze_gc(cfg)       # before the devices are enabled: no collection in the first cycles (actuator watchdog)
        comp.start()
        setup.after_start()
        if args.ready_fd is not None:  # the runtime's start-up handshake: devices configured, segments exist
            os.write(args.ready_fd, f"ready driver {os.getpid()}\n".encode())
            os.close(args.ready_fd)
        drive_hardware(comp, ns, health, stop, args.duration, outs, ins)
    finally:
        try:
            comp.stop()               # always ends in damping
        finally:
            normal_scheduling()
            thaw_gc()
            loop = health.summary() if health is not None else {}
            summary = hardware_summary(setup, comp.report, loop.get("work_p50_us"), loop.get("work_p99_us"),
                                       loop.get("overruns", 0))
            unlink = removes_own_outputs(args.parent is not None, supervisor_gone(ns, parent), seg_fault=False)
            for seg in outs.values():
                seg.close(unlink=unlink)
            for seg in ins.values():
                seg.close()
            if health is not None:
                health.close()
            emulator = setup.close()
            if emulator is not None:
                summary["emulator"] = emulator
            if args.summary_file:
                Path(args.summary_file).write_text(json.dumps(to_jsonable(summary)))
            if args.stats:
                if hyg is not None:
                    loop["hygiene"] = hyg.to_json()
                Path(args.stats).write_text(json.dumps(to_jsonable(loop)))
    return 0 if summary.get("final_state") == "damped" else 1


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bruce.threads.hardware", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True, help="blackboard namespace")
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
    ap.add_argument("--sched-policy", choices=("fifo", "other"), help="override config/runtime.toml's policy")
    return ap


def main(argv: list[str] | None = None) -> int:
    return run(parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
