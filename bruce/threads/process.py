"""One component per OS process over the blackboard: ``python -m bruce.threads.process NAME [options]``.

Every process of a stack is this program (the supervisor starts it with ``python -I -m``, from ``/``): the control
components (estimation, high_level, low_level) and the driver (``--driver sim``: MuJoCo; ``--driver hil``: MuJoCo
behind the emulated BEAR chain and IMU board and the real serial driver). The loop pieces are in
:mod:`bruce.threads.loop`.

Runners
    ``lockstep``: the simulator is the clock. The driver publishes tick k; each control process blocks (futex wait,
    no busy poll) until its trigger input of a newer tick arrives, steps, and publishes its outputs stamped with the
    same tick; the driver waits for the command of tick k before advancing. The result is bit-identical between
    runs and to the inline runner. If the command does not come within ``--stall-timeout`` wall seconds (a
    controller died or was stopped) the driver stops waiting and keeps simulating: the stale command turns into
    damping after its deadline, as on the robot.
    ``realtime``: every process loops at its own rate to absolute deadlines, on the latest inputs, under the
    scheduling of ``config/runtime.toml`` (:mod:`bruce.threads.rt`), its ticks judged by the overrun rule.

Start-up handshake: a process creates its outputs and its ``loop_<name>`` segment, attaches its inputs, warms up
(numba, OSQP), writes ``ready`` on ``--ready-fd`` and waits for the supervisor segment to say RUNNING. Every wait of
the start-up checks every 0.2 s that its parent lives (and PR_SET_PDEATHSIG sends SIGTERM when it dies), so a child
outlives its parent by at most a fraction of a second. It stops on SIGTERM/SIGINT, publishing its safe outputs and
unlinking its own segments. Loop statistics go to ``--stats FILE`` (every second, and at exit).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import signal
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from bruce.config import RobotConfig, load_robot, load_runtime
from bruce.shm import Segment
from bruce.shm.errors import ShmError, segment_fault_text
from bruce.shm.schemas import SCHEMAS
from bruce.enums import ProcState
from bruce.threads.inline import stamp
from bruce.threads.loop import (Gate, LockstepClock, LoopHealth, RealtimeClock, SlowInjection, attach_inputs,
                                driver_step, fall_rule, fell_fault, parent_alive, stack_running,
                                removes_own_outputs, supervisor_gone)
from bruce.threads.overrun import FaultKind
from bruce.threads.rt import apply_realtime, freeze_gc, normal_scheduling, thaw_gc

_STOP = {"flag": False}
_INITIAL_SEQ = 2
"""Sequence number of a segment holding only the initial record its creator writes (one write: +2)."""


def _on_signal(signum, frame) -> None:  # noqa: ARG001
    first = not _STOP["flag"]
    _STOP["flag"] = True
    if first and not _STOP.get("looping"):
        # during start-up (warm-up, attach waits): leave at once, through the clean-up. Only once: a dying
        # multi-threaded parent sends its death signal twice (re-parenting to a sibling thread, then to init), and
        # the second must not abort the clean-up
        raise SystemExit(0)


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux; no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def _build(args: argparse.Namespace, robot: RobotConfig):
    from bruce.threads.stack import driver_settings, make_component, stack_rates

    rates = stack_rates(args.wbc_rate)
    if args.name == "driver":
        from bruce.sim.scenario import scenario_from_json

        sc = scenario_from_json(open(args.scenario).read()) if args.scenario else None
        settings = driver_settings(rates)   # --wbc-rate: the simulated driver ticks at the WBC rate
        if args.driver == "hil":
            from bruce.threads.hil_driver import HilDriverComponent

            return HilDriverComponent(robot, settings, sc, inject=tuple(args.inject), seed=args.seed,
                                      bringup=args.bringup, arm_ports_file=args.arm_ports_file)
        from bruce.threads.sim_driver import SimDriverComponent

        return SimDriverComponent(robot, settings, sc)

    windows = [tuple(float(x) for x in w.split(":")) for w in args.corrupt.split(",")] if args.corrupt else None
    return make_component(args.name, robot, args.gait, corrupt=windows, rates=rates)


def run(args: argparse.Namespace) -> int:
    # the supervisor's pid comes on the command line: if it died before this line, getppid() is already someone else
    parent = args.parent if args.parent is not None else os.getppid()
    set_parent_death_signal()
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    if not parent_alive(parent):      # it died while this process started (before its death signal was set)
        _clean_after_supervisor(args.robot, parent)
        return 0

    def stop() -> bool:
        return _STOP["flag"] or not parent_alive(parent)

    robot = load_robot()
    cfg = load_runtime()
    if args.sched_policy:
        cfg = replace(cfg, policy=args.sched_policy)
    if args.wbc_rate is not None and args.wbc_rate > cfg.state_rate_hz:   # the placement of the fast stack (#22)
        cfg = replace(cfg, cpus={**cfg.cpus, **cfg.fast_cpus})
    ns = args.robot
    realtime = args.runner == "realtime"
    comp = None
    outs: dict[str, Segment] = {}
    ins: dict[str, Segment] = {}
    health = gate = None
    seg_fault = False
    try:
        comp = _build(args, robot)
        if realtime and args.name != "driver":   # the clock will not wait for a slow first tick
            from bruce.threads.warmup import warm_up_controllers

            warm_up_controllers(robot, args.gait)
        comp.warmup()
        outs = {n: Segment.create(n, SCHEMAS[n], namespace=ns) for n in comp.outputs}
        for n, seg in outs.items():      # a defined initial record (tick -1) before anybody reads
            seg.write(SCHEMAS[n].zeros(), t_ns=0)
        ins = attach_inputs(comp.inputs, ns, stop)
        hyg = apply_realtime(args.name, cfg) if realtime else None
        health = LoopHealth(args.name, comp.rate_hz, cfg, ns, judge=realtime,
                            fifo=hyg is not None and hyg.policy == "fifo", priority=hyg.priority if hyg else 0)
        gate = Gate(ns, fall_rule(robot) if args.name == "driver" else None, health)
        health.watch([*outs.values(), *ins.values()])   # Segment.verify every 0.5 s of stack time (#19)
        if realtime:
            # before `ready`, not after RUNNING: collecting the warmed-up heap takes 30-100 ms, and after RUNNING
            # the driver's clock already runs (measured: the high level's first tick came 94 ms after the driver's
            # first, BRUCE was damped for want of a command through its first 0.1 s and fell at its first steps)
            freeze_gc(cfg)
        if args.ready_fd is not None:
            os.write(args.ready_fd, f"ready {args.name} {os.getpid()}\n".encode())
            if not args.pause_at:
                os.close(args.ready_fd)
        stack_running(ns, stop)
        _STOP["looping"] = True      # from here a stop request ends the loop after its tick
        if args.name == "driver":
            result = drive(comp, outs, ins, args, health, gate, stop)
            # the clock has stopped: the result (the log: ~100 ms of work) is written under the normal scheduler, not
            # at the driver's priority above the low level that shares its CPU until the supervisor stops it
            # (measured: a 100 ms low_level stall and an "overrun" fault at the end of every real-time run)
            normal_scheduling()
            thaw_gc()
            result["loop"] = health.summary()
            if hyg is not None:
                result["loop"]["hygiene"] = hyg.to_json()
            if args.result:
                _finish_driver(comp, result)
                np.savez(args.result + ".npz", **comp.log.arrays())
                with open(args.result, "w") as fh:
                    json.dump(_jsonable(result), fh)
        else:
            control(comp, outs, ins, args, health, gate, stop)
            # stopped: the clean-up (the collector's first full pass over the heap) under the normal scheduler, not
            # at this loop's priority above a loop on its CPU that has not seen its SIGTERM yet (a 240-290 ms
            # high_level period at the end of every run, behind the estimation's clean-up)
            normal_scheduling()
            thaw_gc()
        if args.stats:
            _dump(args.stats, health, hyg)
    except ShmError as e:
        # a segment changed under the loop (its owner/mode, truncated; the read/write path's own check): a named
        # fault the supervisor reads, one line, and out through the clean-up (outputs stale: the stack damps) (#19)
        if health is not None and _STOP.get("looping") and health.fault == FaultKind.NONE:
            health.raise_fault(FaultKind.SEGMENT, int(health.rec["t_ns"]), _segment_of(e, ins, outs))
        seg_fault = bool(_STOP.get("looping"))   # at start-up (a name refused) the outputs go as usual
        print(f"{args.name}: {e}", file=sys.stderr, flush=True)
        return 3
    finally:
        for n, seg in outs.items():
            try:
                last = comp.safe_outputs(-1, 0.0).get(n)  # type: ignore[union-attr] - outs exist only with comp
                if last is not None:
                    seg.write(last)
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        gone = supervisor_gone(ns, parent)
        unlink = removes_own_outputs(args.parent is not None, gone, seg_fault)
        for seg in outs.values():
            seg.close(unlink=unlink)
        for seg in ins.values():
            seg.close()
        if health is not None:
            health.close()
        if gate is not None:
            gate.close()
        if comp is not None and hasattr(comp, "close"):
            comp.close()               # the HIL driver ends in damping
        _clean_after_supervisor(ns, parent, gone)
    return 0


def _segment_of(e: ShmError, ins: dict[str, Segment], outs: dict[str, Segment]) -> str:
    """The SEGMENT fault's text for an error raised by one of the loop's segments (named by its file)."""
    name = next((n for n in (*outs, *ins) if f".{n} " in f"{e} " or f".{n}:" in str(e)), "?")
    return segment_fault_text(name, e)


def _clean_after_supervisor(ns: str, parent: int, gone: bool | None = None) -> None:
    """The supervisor died (SIGKILL), at any point of the start-up or the run: nobody else will remove its own
    segments (every child tries; the first one does it). ``gone``: :func:`supervisor_gone`, if already asked."""
    if not (supervisor_gone(ns, parent) if gone is None else gone):
        return
    import posix_ipc

    for n in ("supervisor", "user", "arms_command"):
        try:
            posix_ipc.unlink_shared_memory(f"/bruce.{ns}.{n}")
        except posix_ipc.ExistentialError:
            pass


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _finish_driver(comp, result: dict) -> None:
    """Driver-specific parts of the result (the HIL driver's hardware faults)."""
    if hasattr(comp, "hw_faults"):
        state_at_end = comp.hwd.state.name.lower()
        comp.close()
        result["hw_faults"] = comp.hw_faults()
        result["hw_faults"]["state_at_end_of_run"] = state_at_end


def _dump(path: str, health: LoopHealth, hyg) -> None:
    d = health.summary()
    d["live"] = True
    if hyg is not None:
        d["hygiene"] = hyg.to_json()
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(d, fh)
    os.replace(tmp, path)


class _Dumper:
    """The loop's figures to ``--stats`` in lockstep, about once a second (in real time the loop writes no file:
    a file write under I/O load blocked a SCHED_FIFO loop for 100 ms; the supervisor reads ``loop_<name>``)."""

    def __init__(self, path: str | None, health: LoopHealth, realtime: bool) -> None:
        self.path = None if realtime else path
        self.health = health
        self.next = time.monotonic() + 1.0

    def __call__(self) -> None:
        if self.path is not None and time.monotonic() >= self.next:
            self.next = time.monotonic() + 1.0
            _dump(self.path, self.health, None)


def _publish(outs: dict[str, Segment], records: dict[str, np.void], tick: int, t_ns: int) -> None:
    for n in outs:           # creation order = the component's declared output order (user, joints, sense last)
        rec = records.get(n)
        if rec is not None:
            stamp(rec, tick, t_ns)
            outs[n].write(rec, t_ns=t_ns)


def _attach_if_there(name: str, ns: str) -> Segment | None:
    """An optional input: the segment if it exists now (the supervisor creates ``arms_command`` before it spawns
    the driver, only for an operator-driven stack with arm bodies), else None (never waited for)."""
    try:
        return Segment.attach(name, SCHEMAS[name], namespace=ns)
    except ShmError:
        return None


def drive(comp, outs, ins, args, health: LoopHealth, gate: Gate, stop) -> dict[str, Any]:
    """The driver's loop, the stack's clock: lockstep (wait for each command) or real time (absolute deadlines)."""
    n_ticks = int(round(args.duration / comp.settings.control_dt))
    order = [n for n in ("user", "arms", "joints", "sense", "hw_health") if n in outs]   # arms: #25
    outs = {n: outs[n] for n in order}
    recs = comp.start()
    _publish(outs, recs, 0, 0)
    cmd_seg = ins["command_joints"]
    sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=args.robot, timeout=5.0)
    arms_seg = _attach_if_there("arms_command", args.robot) if "arms" in outs else None   # operator arm goals
    lock = LockstepClock(cmd_seg, stop)
    clock = RealtimeClock(1.0 / comp.settings.control_dt)
    slow = SlowInjection(args.slow)
    dump = _Dumper(args.stats, health, args.runner == "realtime")

    def faulted() -> bool:
        """The supervisor saw a control process die or stop: stop waiting for commands."""
        return int(sup.read()[0]["stack_state"]) == int(ProcState.FAULT)

    lost = False
    stalls = 0
    pauses = sorted(float(x) for x in args.pause_at.split(",")) if args.pause_at else []
    t_wall0 = time.monotonic()
    clock.start()
    for k in range(n_ticks):
        t0 = time.monotonic_ns()
        if stop():
            break
        if args.runner == "lockstep":
            rec = lock.wait_tick(k, 0.0 if lost else args.stall_timeout, faulted)
            if rec is None:
                if stop():
                    break
                if not lost:
                    stalls += 1
                lost = True
            else:
                lost = False
        rec, _, w_cmd = cmd_seg.read()
        t_ns = int(round(comp.t * 1e9))
        if args.runner == "lockstep":
            # freshness on the stack's tick: the write stamp the low level passed (its trigger's tick time)
            written, now = {"command_joints": w_cmd}, t_ns
        else:
            # freshness on the monotonic clock: the time the blackboard layer recorded at the write
            written, now = {"command_joints": cmd_seg.last_write_ns()}, time.monotonic_ns()
        if lost:
            # the control pipeline is broken: what its surviving stages publish now depends on scheduling, so it is
            # no longer logged (the physics, and so the outcome, stays deterministic)
            inputs = {"command_joints": rec, "state": None, "plan": None}
        else:
            inputs = {"command_joints": rec, "state": ins["state"].read()[0], "plan": ins["plan"].read()[0]}
        written.update({"state": written["command_joints"], "plan": written["command_joints"]})
        if arms_seg is not None:
            a_rec, a_seq, _ = arms_seg.read()
            inputs["arms_command"] = a_rec if a_seq > 0 else None
        damp = gate.apply(inputs)
        recs = gate.filter_outputs(driver_step(comp, k + 1, comp.t, inputs, written, now, damp))
        slow(comp.t)
        while pauses and comp.t >= pauses[0] - 1e-9:
            # deterministic fault injection: hold the clock before publishing this tick until the supervisor has
            # applied the faults scheduled at this time (it answers on our stdin)
            os.write(args.ready_fd, f"pause {pauses.pop(0)!r} {comp.t!r}\n".encode())
            if sys.stdin.readline().strip() != "go":
                break
        t_pub = int(round(comp.t * 1e9))
        _publish(outs, recs, k + 1, t_pub)
        health.account(t0, time.monotonic_ns(), k + 1, t_pub)
        dump()
        if args.runner == "realtime":
            clock.wait()
    wall = time.monotonic() - t_wall0
    sup.close()
    if arms_seg is not None:
        arms_seg.close()
    m = comp.metrics.summary()
    flags = 0
    for f in comp.log.sensor_faults:
        flags |= int(f)
    return {"metrics": m, "t": comp.t, "wall_s": wall, "stalls": stalls, "sensor_faults": flags,
            "controller": comp.controller_counters, "fell_fault": fell_fault(gate),
            "damping_events": comp.damping_events, "steps": int(max(comp.log.steps_plan, default=0)),
            "arms": comp.arms_summary()}


def control(comp, outs, ins, args, health: LoopHealth, gate: Gate, stop) -> None:
    """A control component's loop: lockstep (each new trigger record) or real time (absolute deadlines, latest)."""
    trig = ins[comp.trigger]
    lock = LockstepClock(trig, stop)
    every = comp.every              # lockstep: step at the driver's ticks k % every == 0 (bruce.threads.stack)
    sync = (ins[comp.sync[0]], comp.sync[1]) if comp.sync is not None else None
    sync_lock = LockstepClock(sync[0], stop) if sync is not None else None
    clock = RealtimeClock(comp.rate_hz)
    slow = SlowInjection(args.slow)
    dump = _Dumper(args.stats, health, args.runner == "realtime")
    last = -1
    clock.start()
    while not stop():
        if args.runner == "lockstep":
            nxt = last + 1
            rec = lock.wait_tick(nxt + (-nxt) % every, 0.5)
            if rec is None:
                continue
            if sync_lock is not None:   # the plan of this state tick (the trigger is the driver's every tick)
                k = int(rec["tick"])
                if sync_lock.wait_tick(k - k % sync[1], 0.5) is None:
                    continue
        else:
            clock.wait()
            rec, seq, _ = trig.read()
            if seq <= _INITIAL_SEQ or (sync is not None and sync[0].seq() <= _INITIAL_SEQ):
                # only its producer's initial record (zeros): nothing measured yet. The loops start together at
                # RUNNING, so the first ticks of estimation can come before the driver's first publication: a state
                # estimated from zero sensors once tripped the fall rule at t = 8 ms
                continue
        t0 = time.monotonic_ns()
        k = int(rec["tick"])
        t_ns = int(rec["t_ns"])
        inputs = {n: (rec if n == comp.trigger else s.read()[0]) for n, s in ins.items()}
        gate.apply(inputs)
        out = comp.step(k, t_ns * 1e-9, inputs)
        slow(t_ns * 1e-9)
        _publish({n: outs[n] for n in out}, out, k, t_ns)
        health.account(t0, time.monotonic_ns(), k, t_ns)
        dump()
        last = k


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bruce.threads.process", description=__doc__.splitlines()[0])
    p.add_argument("name", help="component: driver, estimation, high_level, low_level")
    p.add_argument("--robot", required=True, help="namespace")
    p.add_argument("--runner", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--driver", choices=("sim", "hil"), default="sim", help="driver: MuJoCo, or MuJoCo behind the "
                   "emulated hardware (hardware in the loop)")
    p.add_argument("--gait", default="walk")
    p.add_argument("--wbc-rate", type=int, default=None, help="the low level's rate [Hz] (config/runtime.toml "
                   "[rates] wbc_hz; default: the stack's one rate)")
    p.add_argument("--scenario", help="scenario JSON file (driver)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (driver)")
    p.add_argument("--result", help="result JSON file (driver)")
    p.add_argument("--stats", help="loop statistics JSON file")
    p.add_argument("--ready-fd", type=int)
    p.add_argument("--sched-policy", choices=("fifo", "other"), help="override config/runtime.toml's policy")
    p.add_argument("--parent", type=int, help="the supervisor's pid: exit when it is no longer our parent")
    p.add_argument("--corrupt", default="", help="T:DUR,... windows in which the outputs are NaN (fault injection)")
    p.add_argument("--slow", default="", help="T:MS: add MS milliseconds of work to every tick from stack time T "
                   "(fault injection)")
    p.add_argument("--inject", action="append", default=[], metavar="KIND:RATE", help="HIL driver: device faults")
    p.add_argument("--seed", type=int, default=0, help="HIL driver: fault injection seed")
    p.add_argument("--arm-ports-file", help="HIL driver with arm bodies: write the arms' emulated Dynamixel pty here")
    p.add_argument("--bringup", action="store_true", help="HIL driver: bring-up mode (torque limits x hardware.toml "
                   "[health] bringup_torque_scale, shown in `bruce shm ls`)")
    p.add_argument("--pause-at", default="", help="driver: comma-separated simulated times at which to hold the "
                   "clock and ask the supervisor (on --ready-fd, answer on stdin) to inject its faults")
    p.add_argument("--stall-timeout", type=float, default=60.0,
                   help="lockstep driver: wall seconds to wait for a command before free-running (a last resort: "
                        "a dead or stopped controller is reported by the supervisor at once)")
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
