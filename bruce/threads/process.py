"""One component per OS process over the blackboard: ``python -m bruce.threads.process NAME [options]``.

Runners
    ``lockstep``: the simulator is the clock. The driver publishes tick k; each control process blocks (futex wait in
    :meth:`bruce.shm.Segment.wait_newer`, no busy poll) until its trigger input of a newer tick arrives, steps, and
    publishes its outputs stamped with the same tick; the driver waits for the command of tick k before advancing.
    The result is bit-identical between runs. If the command does not come within ``--stall-timeout`` wall seconds
    (a controller died or was stopped) the driver stops waiting and keeps simulating: the stale command turns into
    damping after its deadline, as on the robot.
    ``realtime``: every process loops at its own rate, sleeping to its deadline, on the latest inputs.

Start-up handshake: a process creates its outputs, attaches its inputs, warms up (numba, OSQP), writes ``ready`` on
``--ready-fd`` and waits for the supervisor segment to say RUNNING. It stops on SIGTERM/SIGINT or when its parent
dies (PR_SET_PDEATHSIG), closing and unlinking its own segments. Loop statistics go to ``--stats FILE`` at exit.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import signal
import sys
import time
from typing import Any

import numpy as np

from bruce.shm import Segment
from bruce.shm.schemas import SCHEMAS, ProcState
from bruce.threads.inline import stamp

_STOP = {"flag": False}


def _on_signal(signum, frame) -> None:  # noqa: ARG001
    _STOP["flag"] = True


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux; no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


class LoopStats:
    """Step durations and loop periods [us] and deadline overruns of one process."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.work: list[int] = []
        self.periods: list[int] = []
        self.overruns = 0
        self._last: int | None = None

    def tick(self, t0_ns: int, t1_ns: int) -> None:
        self.work.append(t1_ns - t0_ns)
        if self._last is not None:
            p = t0_ns - self._last
            self.periods.append(p)
            if p > 1.5 * self.period_s * 1e9:
                self.overruns += 1
        self._last = t0_ns

    def maybe_dump(self, path: str | None, every_s: float = 1.0) -> None:
        """Publish the statistics of the last window to ``path`` about once per ``every_s`` (the supervisor copies
        them into the ``supervisor`` segment)."""
        now = time.monotonic()
        if path is None or now < getattr(self, "_next_dump", 0.0):
            return
        self._next_dump = now + every_s
        w = self.periods[-1000:]
        d = {"period_p50_us": float(np.percentile(w, 50)) / 1e3 if w else None,
             "period_p99_us": float(np.percentile(w, 99)) / 1e3 if w else None,
             "overruns": self.overruns, "ticks": len(self.work), "live": True}
        tmp = path + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(d, fh)
        os.replace(tmp, path)

    def summary(self) -> dict[str, Any]:
        def pct(a: list[int], q: float) -> float | None:
            return float(np.percentile(np.asarray(a) / 1e3, q)) if a else None

        return {"ticks": len(self.work), "work_p50_us": pct(self.work, 50), "work_p99_us": pct(self.work, 99),
                "period_p50_us": pct(self.periods, 50), "period_p99_us": pct(self.periods, 99),
                "overruns": self.overruns}


def _wait_running(ns: str, parent: int) -> None:
    sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=ns, timeout=60.0)
    try:
        rec, seq, _ = sup.read()
        while int(rec["stack_state"]) != int(ProcState.RUNNING):
            if _STOP["flag"] or os.getppid() != parent:
                raise SystemExit(0)
            try:
                rec, seq, _ = sup.wait_newer(seq, timeout=0.2)
            except TimeoutError:
                pass
    finally:
        sup.close()


def _wait_tick(seg: Segment, seq: int, tick_min: int, timeout: float, parent: int, abort=None):
    """Block until ``seg`` holds a record with ``tick >= tick_min``; ``None`` after ``timeout`` wall seconds, on a
    stop request, or when ``abort()`` says so."""
    rec, s, t = seg.read()
    deadline = time.monotonic() + timeout
    while int(rec["tick"]) < tick_min:
        if _STOP["flag"] or os.getppid() != parent or (abort is not None and abort()):
            return None
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        try:
            rec, s, t = seg.wait_newer(s, timeout=min(left, 0.2))
        except TimeoutError:
            pass
    return rec


def run(args: argparse.Namespace) -> int:
    from bruce.config import load_robot
    from bruce.threads.stack import make_component

    parent = os.getppid()
    set_parent_death_signal()
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    robot = load_robot()
    ns = args.robot
    if args.name == "driver":
        from bruce.sim.scenario import scenario_from_json
        from bruce.sim.settings import load_sim_settings
        from bruce.threads.sim_driver import SimDriverComponent

        sc = scenario_from_json(open(args.scenario).read()) if args.scenario else None
        comp = SimDriverComponent(robot, load_sim_settings(), sc)
    else:
        windows = [tuple(float(x) for x in w.split(":")) for w in args.corrupt.split(",")] if args.corrupt else None
        comp = make_component(args.name, robot, args.gait, corrupt=windows)
    if args.runner == "realtime" and args.name != "driver":   # the clock will not wait for a slow first tick
        from bruce.threads.warmup import warm_up_controllers

        warm_up_controllers(robot, args.gait)
    comp.warmup()
    outs = {n: Segment.create(n, SCHEMAS[n], namespace=ns) for n in comp.outputs}
    for n, seg in outs.items():      # a defined initial record (tick -1) before anybody reads
        seg.write(SCHEMAS[n].zeros(), t_ns=0)
    ins: dict[str, Segment] = {}
    try:
        for n in comp.inputs:
            ins[n] = Segment.attach(n, SCHEMAS[n], namespace=ns, timeout=60.0)
        if args.ready_fd is not None:
            os.write(args.ready_fd, f"ready {args.name} {os.getpid()}\n".encode())
            if not args.pause_at:
                os.close(args.ready_fd)
        _wait_running(ns, parent)
        stats = LoopStats(1.0 / comp.rate_hz)
        if args.name == "driver":
            result = _drive(comp, outs, ins, args, stats, parent)
            if args.result:
                np.savez(args.result + ".npz", **comp.log.arrays())
                with open(args.result, "w") as fh:
                    json.dump(result, fh)
        else:
            _control_loop(comp, outs, ins, args, stats, parent)
        if args.stats:
            with open(args.stats, "w") as fh:
                json.dump(stats.summary(), fh)
    finally:
        for n, seg in outs.items():
            try:
                last = comp.safe_outputs(-1, 0.0).get(n)
                if last is not None:
                    seg.write(last)
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
            seg.close(unlink=True)
        for seg in ins.values():
            seg.close()
        if args.name == "driver" and os.getppid() != parent:
            # the supervisor died (SIGKILL): nobody else will remove its own segments
            import posix_ipc

            for n in ("supervisor", "user"):
                try:
                    posix_ipc.unlink_shared_memory(f"/bruce.{ns}.{n}")
                except posix_ipc.ExistentialError:
                    pass
    return 0


def _publish(outs: dict[str, Segment], records: dict[str, np.void], tick: int, t_ns: int) -> None:
    for n in outs:           # creation order = the component's declared output order (user, joints, sense last)
        rec = records.get(n)
        if rec is not None:
            stamp(rec, tick, t_ns)
            outs[n].write(rec, t_ns=t_ns)


def _drive(comp, outs, ins, args, stats: LoopStats, parent: int) -> dict[str, Any]:
    """The clock: lockstep (wait for each command) or real time (paced by the wall clock)."""
    n_ticks = int(round(args.duration / comp.settings.control_dt))
    order = [n for n in ("user", "joints", "sense") if n in outs]
    outs = {n: outs[n] for n in order}
    recs = comp.start()
    _publish(outs, recs, 0, 0)
    cmd_seg = ins["command_joints"]
    sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=args.robot, timeout=5.0)

    def faulted() -> bool:
        """The supervisor saw a control process die or stop: stop waiting for commands."""
        return int(sup.read()[0]["stack_state"]) == int(ProcState.FAULT)

    lost = False
    stalls = 0
    dt = comp.settings.control_dt
    pauses = sorted(float(x) for x in args.pause_at.split(",")) if args.pause_at else []
    t_wall0 = time.monotonic()
    for k in range(n_ticks):
        t0 = time.perf_counter_ns()
        if _STOP["flag"] or os.getppid() != parent:
            break
        if args.runner == "lockstep":
            rec = _wait_tick(cmd_seg, 0, k, 0.0 if lost else args.stall_timeout, parent, faulted)
            if rec is None:
                if _STOP["flag"] or os.getppid() != parent:
                    break
                if not lost:
                    stalls += 1
                lost = True
            else:
                lost = False
            # the command and the tick time the blackboard recorded at its write (the driver judges its age on
            # the stack's clock; in lockstep nothing newer can be written until this tick is published)
            rec, _, written = cmd_seg.read()
            now_ns = int(round(comp.t * 1e9))
        else:
            rec = cmd_seg.read()[0]
            written, now_ns = cmd_seg.last_write_ns(), time.monotonic_ns()   # real time: the monotonic clock
        if lost:
            # the control pipeline is broken: what its surviving stages publish now depends on scheduling, so it is
            # no longer logged (the physics, and so the outcome, stays deterministic)
            inputs = {"command_joints": rec, "state": None, "plan": None}
        else:
            inputs = {"command_joints": rec, "state": ins["state"].read()[0], "plan": ins["plan"].read()[0]}
        recs = comp.step(k + 1, comp.t, inputs, written_ns={"command_joints": written}, now_ns=now_ns)
        while pauses and comp.t >= pauses[0] - 1e-9:
            # deterministic fault injection: hold the clock before publishing this tick until the supervisor has
            # applied the faults scheduled at this time (it answers on our stdin)
            os.write(args.ready_fd, f"pause {pauses.pop(0)!r} {comp.t!r}\n".encode())
            if sys.stdin.readline().strip() != "go":
                break
        _publish(outs, recs, k + 1, int(round(comp.t * 1e9)))
        stats.tick(t0, time.perf_counter_ns())
        stats.maybe_dump(args.stats)
        if args.runner == "realtime":
            target = t_wall0 + (k + 1) * dt
            now = time.monotonic()
            if target - now > 0.0003:
                time.sleep(target - now - 0.0002)
            while time.monotonic() < target:
                pass
    wall = time.monotonic() - t_wall0
    sup.close()
    m = comp.metrics.summary()
    flags = 0
    for f in comp.log.sensor_faults:
        flags |= int(f)
    return {"metrics": m, "t": comp.t, "wall_s": wall, "stalls": stalls, "sensor_faults": flags,
            "controller": comp.controller_counters,
            "damping_events": comp.damping_events, "steps": int(max(comp.log.steps_plan, default=0))}


def _control_loop(comp, outs, ins, args, stats: LoopStats, parent: int) -> None:
    trig = ins[comp.trigger]
    last = -1
    period = 1.0 / comp.rate_hz
    t_next = time.monotonic()
    while not _STOP["flag"] and os.getppid() == parent:
        if args.runner == "lockstep":
            rec = _wait_tick(trig, 0, last + 1, 0.5, parent)
            if rec is None:
                continue
        else:
            t_next += period
            now = time.monotonic()
            if t_next - now > 0.0003:
                time.sleep(t_next - now - 0.0002)
            elif now - t_next > period:
                t_next = now
            rec = trig.read()[0]
        t0 = time.perf_counter_ns()
        k = int(rec["tick"])
        t = int(rec["t_ns"]) * 1e-9
        inputs = {n: (rec if n == comp.trigger else s.read()[0]) for n, s in ins.items()}
        out = comp.step(k, t, inputs)
        _publish({n: outs[n] for n in out}, out, k, int(rec["t_ns"]))
        stats.tick(t0, time.perf_counter_ns())
        stats.maybe_dump(args.stats)
        last = k


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bruce.threads.process", description=__doc__.splitlines()[0])
    p.add_argument("name", help="component: driver, estimation, high_level, low_level")
    p.add_argument("--robot", required=True, help="namespace")
    p.add_argument("--runner", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--gait", default="walk")
    p.add_argument("--scenario", help="scenario JSON file (driver)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (driver)")
    p.add_argument("--result", help="result JSON file (driver)")
    p.add_argument("--stats", help="loop statistics JSON file")
    p.add_argument("--ready-fd", type=int)
    p.add_argument("--corrupt", default="", help="T:DUR,... windows in which the outputs are NaN (fault injection)")
    p.add_argument("--pause-at", default="", help="driver: comma-separated simulated times at which to hold the "
                   "clock and ask the supervisor (on --ready-fd, answer on stdin) to inject its faults")
    p.add_argument("--stall-timeout", type=float, default=60.0,
                   help="lockstep driver: wall seconds to wait for a command before free-running (a last resort: "
                        "a dead or stopped controller is reported by the supervisor at once)")
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
