"""The lockstep (or tick-paced real-time) HIL driver process for ``bruce launch robot --emulated``.

The same start-up handshake and clock loop as the MuJoCo driver process of the runtime
(:mod:`bruce.threads.process`), with :class:`bruce.hw.hil_component.HilDriverComponent` as the driver: the stack's
commands reach simulated BEARs through the real serial protocol and driver, and the readings come back the same way.

    python -m bruce.hw.hil_process --robot NS [--runner lockstep|realtime] [--duration S] [--scenario F]
                                   [--result F] [--stats F] [--ready-fd FD] [--inject KIND:RATE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys

import numpy as np


def run(args: argparse.Namespace) -> int:
    from bruce.config import load_robot
    from bruce.hw.hil_component import HilDriverComponent
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS
    from bruce.sim.scenario import scenario_from_json
    from bruce.sim.settings import load_sim_settings
    from bruce.threads import process as rt

    parent = os.getppid()
    rt.set_parent_death_signal()
    signal.signal(signal.SIGTERM, rt._on_signal)
    signal.signal(signal.SIGINT, rt._on_signal)
    robot = load_robot()
    ns = args.robot
    sc = scenario_from_json(open(args.scenario).read()) if args.scenario else None
    comp = HilDriverComponent(robot, load_sim_settings(), sc, inject=tuple(args.inject), seed=args.seed)
    outs: dict = {}
    ins: dict = {}
    try:
        comp.warmup()
        outs = {n: Segment.create(n, SCHEMAS[n], namespace=ns) for n in comp.outputs}
        for n, seg in outs.items():
            seg.write(SCHEMAS[n].zeros(), t_ns=0)
        for n in comp.inputs:
            ins[n] = Segment.attach(n, SCHEMAS[n], namespace=ns, timeout=60.0)
        if args.ready_fd is not None:
            os.write(args.ready_fd, f"ready driver {os.getpid()}\n".encode())
            os.close(args.ready_fd)
        rt._wait_running(ns, parent)
        stats = rt.LoopStats(1.0 / comp.rate_hz)
        result = rt._drive(comp, outs, ins, args, stats, parent)
        state_at_end = comp.hwd.state.name.lower()
        comp.close()  # the hardware driver ends in damping
        result["hw_faults"] = comp.hw_faults()
        result["hw_faults"]["state_at_end_of_run"] = state_at_end
        if args.result:
            from bruce.cli.common import to_jsonable

            np.savez(args.result + ".npz", **comp.log.arrays())
            with open(args.result, "w") as fh:
                json.dump(to_jsonable(result), fh)
        if args.stats:
            with open(args.stats, "w") as fh:
                json.dump(stats.summary(), fh)
    finally:
        try:
            comp.close()  # the hardware driver ends in damping
        finally:
            for n, seg in outs.items():
                seg.close(unlink=True)
            for seg in ins.values():
                seg.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bruce.hw.hil_process", description=__doc__.splitlines()[0])
    p.add_argument("--robot", required=True, help="namespace")
    p.add_argument("--runner", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--scenario", help="scenario JSON file")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    p.add_argument("--result", help="result JSON file")
    p.add_argument("--stats", help="loop statistics JSON file")
    p.add_argument("--ready-fd", type=int)
    p.add_argument("--inject", action="append", default=[], metavar="KIND:RATE")
    p.add_argument("--seed", type=int, default=0, help="fault injection seed")
    p.add_argument("--stall-timeout", type=float, default=60.0)
    p.add_argument("--pause-at", default="", help=argparse.SUPPRESS)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
