"""The arms process of the hardware stack on the one loop: ``python -m bruce.threads.arms --robot NS [options]``.

:class:`bruce.hw.arm_process.ArmsComponent` (the Dynamixel servos of the robot, or an emulated chain on a pty with
``--emulated``) run by the stack's loop pieces (:mod:`bruce.threads.loop`): :class:`~bruce.threads.loop.RealtimeClock`
at ``config/hardware.toml [dynamixel] rate_hz`` (100 Hz), :class:`~bruce.threads.loop.LoopHealth` (the ``loop_arms``
segment the supervisor watches, the overrun rule, the periodic :meth:`Segment.verify` of its segments), the
scheduling of ``config/runtime.toml`` (role ``arms``: no entry, so the normal scheduler: the arms are not on the
balance path, their servos hold their goals by themselves).

Writes ``arms`` every cycle; reads ``arms_command`` (the operator's goals, created by the supervisor; attached
lazily, never waited for: without it the arms hold ``robot.toml [arms] hold``), ``plan`` (the arm swing while
walking when ``config/arms.toml [swing] enabled``) and the verdict (``supervisor.damp`` or the e-stop latch: the
arms' safe state, ``[safe]``, the simulator's rule: :mod:`bruce.control.arm_swing`). The driver's own fault (a hardware
error status: torque off on every arm servo, or a silent servo) is raised as the process's fault, kind ``device``,
with the driver's one line: ``bruce shm ls`` and the run summary's ``faults`` name it; the legs are not damped for it
(:func:`bruce.threads.overrun.safe_action` does not act on it). It keeps publishing the arms' state (torque_on 0).
On SIGTERM/SIGINT, a dead parent or the end of ``--duration``: torque off, segments removed, ``--summary-file``
(:meth:`ArmsComponent.summary` and the loop's figures) and ``--stats`` written (with that summary as ``arms``: the
supervisor puts it in the run summary, ``hw_faults.arms``).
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

import numpy as np

from bruce.config import load_robot, load_runtime
from bruce.errors import UserError
from bruce.hw.arm_process import ArmsComponent, open_arms
from bruce.hw.backend import HardwareError
from bruce.jsonout import to_jsonable
from bruce.model.arms import load_arms
from bruce.shm import Segment
from bruce.shm.errors import ShmError
from bruce.shm.estop import EstopMonitor
from bruce.shm.schemas import ARMS, get_schema
from bruce.threads.loop import LoopHealth, RealtimeClock, parent_alive
from bruce.threads.overrun import FaultKind
from bruce.threads.process import set_parent_death_signal
from bruce.threads.rt import apply_realtime, normal_scheduling

_ATTACH_EVERY = 100     # cycles between attempts to attach an input while it does not exist (a syscall each)
_INPUTS = ("arms_command", "plan", "supervisor")


def _verdict(ins: dict[str, Segment], latch: EstopMonitor) -> bool:
    """The stack's damping verdict for the arms: the supervisor's latched ``damp`` (a fall, an overrun on the torque
    path, a foreign segment) or the e-stop latch (the hardware driver's two sources, :mod:`bruce.threads.hardware`)."""
    sup = ins.get("supervisor")
    if sup is not None:
        rec, seq, _ = sup.read()
        if seq and int(rec["damp"]):
            return True
    return latch.active()


def drive_arms(comp: ArmsComponent, ns: str, health: LoopHealth, stop, duration: float | None, out: Segment,
               ins: dict[str, Segment]) -> None:
    """One arm cycle per deadline until ``stop()`` or ``duration`` [s]. Inputs attached lazily, never waited for:
    ``arms_command`` (the operator's goals), ``plan`` (the swing, config/arms.toml), ``supervisor`` and the e-stop
    latch (the verdict: the arms' safe state)."""
    latch = EstopMonitor(ns)
    try:
        clock = RealtimeClock(comp.rate_hz)
        t_start = time.monotonic_ns()
        t_end = None if not duration else t_start + int(duration * 1e9)
        k = 0
        clock.start()
        while not stop():
            t0 = time.monotonic_ns()
            if t_end is not None and t0 >= t_end:
                break
            for j, name in enumerate(_INPUTS):
                if name not in ins and k % _ATTACH_EVERY == j:
                    try:
                        ins[name] = Segment.attach(name, get_schema(name), namespace=ns)
                        health.watch([out, *ins.values()])
                    except ShmError:
                        pass
            got: dict[str, np.void | None] = {"arms_command": None, "plan": None}
            for name in got:
                seg = ins.get(name)
                if seg is not None:
                    rec, seq, _ = seg.read()
                    got[name] = rec if seq else None
            try:
                rec = comp.step(got["arms_command"], got["plan"], _verdict(ins, latch))
            except HardwareError as e:
                # the port went away. At a stop (Ctrl-C reaches the emulated chain's process as it reaches this
                # one, and may end it first) that is the end of the run; otherwise a named device fault, one line,
                # and out through the clean-up (torque off) rather than a traceback
                end = time.monotonic() + 0.5
                while not stop() and time.monotonic() < end:
                    time.sleep(0.01)
                if not stop() and health.fault == FaultKind.NONE:
                    health.raise_fault(FaultKind.DEVICE, time.monotonic_ns() - t_start, f"port lost: {e}"[:48])
                    sys.stderr.write(f"bruce arms process: {e}\n")
                break
            out.write(rec, t_ns=int(rec["t_ns"]))
            if comp.fault and health.fault == FaultKind.NONE:
                health.raise_fault(FaultKind.DEVICE, time.monotonic_ns() - t_start, comp.fault)
            health.account(t0, time.monotonic_ns(), k, time.monotonic_ns() - t_start)
            k += 1
            clock.wait()
    finally:
        latch.close()


def run(args: argparse.Namespace) -> int:
    parent = args.parent if args.parent is not None else os.getppid()
    flag = {"stop": False}

    def on_signal(signum, frame) -> None:
        flag["stop"] = True

    set_parent_death_signal()
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def stop() -> bool:
        return flag["stop"] or (args.parent is not None and not parent_alive(parent))

    cfg = load_runtime()
    if args.sched_policy:
        cfg = replace(cfg, policy=args.sched_policy)
    ns = args.robot
    robot = load_robot()
    try:
        setup = open_arms(args.emulated, args.port, tuple(args.inject), robot, ports_file=args.ports_file, stop=stop)
    except (UserError, HardwareError) as e:   # no port, a bad config: one line, as every bruce command
        sys.stderr.write(f"bruce arms process: error: {e}\n")
        return 2
    comp = ArmsComponent(setup.arms, load_arms(robot), setup.chain_ended)
    out = None
    ins: dict[str, Segment] = {}
    health = None
    hyg = None
    summary: dict = {}
    code = 0
    try:
        out = Segment.create("arms", ARMS, namespace=ns)
        hyg = apply_realtime("arms", cfg)
        # an emulated chain is a Python process on a shared machine: its figures are measured, not judged
        health = LoopHealth("arms", comp.rate_hz, cfg, ns, judge=not setup.emulated, fifo=hyg.policy == "fifo",
                            priority=hyg.priority)
        health.watch([out])
        try:
            comp.start()
        except (UserError, HardwareError) as e:
            sys.stderr.write(f"bruce arms process: error: {e}\n")
            code = 2
            return code
        if args.ready_fd is not None:
            os.write(args.ready_fd, f"ready arms {os.getpid()}\n".encode())
            os.close(args.ready_fd)
        drive_arms(comp, ns, health, stop, args.duration, out, ins)
    finally:
        try:
            comp.stop()
        except (UserError, HardwareError):
            pass
        finally:
            normal_scheduling()
            loop = health.summary() if health is not None else {}
            summary = {**comp.summary(), "cycle_p50_us": loop.get("work_p50_us"),
                       "cycle_p99_us": loop.get("work_p99_us"), "overruns": loop.get("overruns", 0),
                       "emulated": setup.emulated}
            setup.close()
            if out is not None:
                out.close(unlink=True)
            for seg in ins.values():
                seg.close()
            if health is not None:
                health.close()
            if args.summary_file:
                Path(args.summary_file).write_text(json.dumps(to_jsonable(summary)))
            if args.stats:
                if hyg is not None:
                    loop["hygiene"] = hyg.to_json()
                loop["arms"] = summary    # the supervisor moves it into the run summary's hw_faults
                Path(args.stats).write_text(json.dumps(to_jsonable(loop)))
    return code


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bruce.threads.arms", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True, help="blackboard namespace")
    ap.add_argument("--emulated", action="store_true", help="start an emulated Dynamixel chain (a process, on a pty)")
    ap.add_argument("--port", help="the Dynamixel port (default: config/hardware.toml [dynamixel] port)")
    ap.add_argument("--ports-file", help="with --emulated: the running chain named in this JSON file (the HIL "
                    "driver's, MuJoCo's arms behind it), waited for")
    ap.add_argument("--inject", action="append", default=[], metavar="KIND:RATE",
                    help="with --emulated: fault injection into the emulated chain (drop, corrupt, delay)")
    ap.add_argument("--duration", type=float, help="stop (torque off) after this many seconds")
    ap.add_argument("--summary-file", help="write the JSON summary (health, faults, timing) here at exit")
    ap.add_argument("--ready-fd", type=int, help="write 'ready arms PID' here once the servos hold")
    ap.add_argument("--parent", type=int, help="the supervisor's pid: stop (torque off) when it is gone")
    ap.add_argument("--stats", help="loop statistics JSON file, written at exit (the supervisor's run summary)")
    ap.add_argument("--sched-policy", choices=("fifo", "other"), help="override config/runtime.toml's policy")
    return ap


def main(argv: list[str] | None = None) -> int:
    return run(parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
