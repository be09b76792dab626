"""``bruce launch sim|robot``: start the full stack as supervised processes."""

from __future__ import annotations

import argparse
import importlib.util
import os

from bruce.cli.common import Parser
from bruce.errors import UserError

PROCESSES = ("estimation", "high_level", "low_level", "driver")


def _fault(kind: str):
    def conv(text: str) -> tuple[str, str, float]:
        proc, sep, t = text.partition("@")
        if not sep or proc not in PROCESSES:
            raise argparse.ArgumentTypeError(f"expected PROC@T with PROC one of {', '.join(PROCESSES)}, got {text!r}")
        try:
            tf = float(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: T must be a number of seconds") from None
        if not (tf >= 0 and tf < float("inf")):
            raise argparse.ArgumentTypeError(f"{text!r}: T must be >= 0 and finite")
        return (proc, kind, tf)

    conv.__name__ = f"PROC@T"
    return conv


def register(sub: argparse._SubParsersAction) -> None:
    from bruce.cli.sim import add_scenario_arguments

    p = sub.add_parser("launch", help="start the full stack as supervised processes (sim or robot)",
                       description="Start the stack (estimation, high level, low level, driver) as supervised "
                       "processes over the blackboard. Ctrl-C stops everything and removes every segment.")
    p.set_defaults(_parser=p)
    targets = p.add_subparsers(dest="target", metavar="<target>", parser_class=Parser)
    s = targets.add_parser("sim", help="the stack on the MuJoCo driver",
                           description="The stack on the MuJoCo driver. Without --scenario/--duration/--vx it runs "
                           "until Ctrl-C and takes operator commands from the 'user' segment (bruce teleop, "
                           "bruce shm set user ...); watch it with bruce shm ls/watch --robot NAME. With a scenario "
                           "or --duration it runs that and prints the bruce sim summary.")
    add_scenario_arguments(s, default_runner="realtime")
    s.set_defaults(scenario=None)
    s.add_argument("--kill", action="append", default=[], type=_fault("kill"), metavar="PROC@T",
                   help="SIGKILL process PROC at simulated time T (fault injection; repeatable)")
    s.add_argument("--stop", action="append", default=[], type=_fault("stop"), metavar="PROC@T",
                   help="SIGSTOP process PROC at simulated time T (fault injection; repeatable)")
    s.add_argument("--bridge", nargs="?", const="", default=None, metavar="ENDPOINT",
                   help="also run the Zenoh bridge (bruce bridge zenoh), listening on ENDPOINT (default: loopback)")
    s.add_argument("--bridge-allow-commands", action="store_true",
                   help="let the bridge write the user segment from remote commands (validated)")
    s.add_argument("--gains", action="store_true",
                   help="also run the balance-gain monitor (writes the 'gains' segment at 50 Hz: bruce shm watch gains)")
    s.set_defaults(func=run_sim)
    if importlib.util.find_spec("bruce.hw.launch") is not None:
        from bruce.hw import launch as hw_launch

        hw_launch.register(targets)


def _tools(args: argparse.Namespace, ns: str) -> list[tuple[str, list[str]]]:
    """Extra processes requested on the command line (the Zenoh bridge, the gain monitor)."""
    import sys

    tools: list[tuple[str, list[str]]] = []
    if getattr(args, "gains", False):
        tools.append(("gains", [sys.executable, "-m", "bruce.analysis.monitor_process", "--robot", ns]))
    if args.bridge is None:
        if args.bridge_allow_commands:
            raise UserError("--bridge-allow-commands needs --bridge")
        return tools
    from bruce.bridge.launch import bridge_argv

    tools.append(("bridge", bridge_argv(ns, allow_commands=args.bridge_allow_commands,
                                        listen=[args.bridge] if args.bridge else [])))
    return tools


def run_sim(args: argparse.Namespace) -> int:
    import json
    import sys

    from bruce.cli.common import to_jsonable
    from bruce.config import load_robot
    from bruce.threads.simrun import build_scenario, default_scenario, human_summary, plot_run
    from bruce.threads.supervisor import run_process_scenario

    if args.runner == "inline":
        raise UserError("bruce launch runs processes: --runner must be lockstep or realtime (use bruce sim for inline)")
    if args.video or args.viewer:
        raise UserError("--video/--viewer: not available in this build (headless runs only)")
    scripted = any(v is not None for v in (args.scenario, args.duration, args.vx, args.vy, args.yaw_rate)) \
        or args.push or args.terrain
    faults = [*args.kill, *args.stop]
    robot = load_robot()
    tools: list[tuple[str, list[str]]] = []
    if scripted:
        args.scenario = default_scenario(args, moving="walk", still="stand")
        sc = build_scenario(args)
        corrupt: dict[str, list[tuple[float, float]]] = {}
        for proc, t, d in args.corrupt:
            corrupt.setdefault(proc, []).append((t, d))
        ns = args.robot or f"sim{os.getpid()}"
        tools = _tools(args, ns)
        drv, summary = run_process_scenario(robot, sc, runner=args.runner, gait=args.gait or "walk",
                                            robot_name=ns, faults=faults, corrupt=corrupt,
                                            record=args.record, tools=tools)
        if args.plot:
            plot_run(drv.log.arrays(), summary, args.plot)
        if args.json:
            print(json.dumps(to_jsonable(summary)))
        else:
            print(human_summary(summary))
            if "fault" in summary:
                print(f"  fault: {summary['fault']}; damping after {summary['damping_after_ms']} ms")
        return 1 if summary["fell"] and not faults else 0
    if faults:
        raise UserError("--kill/--stop need a scripted run (--duration S, --vx V or --scenario NAME)")
    name = args.robot or robot.name

    def announce(ns: str) -> None:
        print(f"stack running in namespace {ns!r} ({args.runner}). Inspect: bruce shm ls --robot {ns}; "
              f"drive: bruce teleop --robot {ns}; stop: Ctrl-C", file=sys.stderr, flush=True)

    try:
        run_process_scenario(robot, None, runner=args.runner, gait=args.gait or "walk", robot_name=name,
                             on_running=announce, record=args.record, tools=_tools(args, name))
    except KeyboardInterrupt:
        print("stopped: every process ended and every segment was removed", file=sys.stderr)
        return 0
    return 0
