"""``bruce launch sim|robot``: start the full stack as supervised processes (front-ends over
:meth:`bruce.threads.supervisor.Supervisor.run`)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from bruce.cli.common import Parser, to_jsonable
from bruce.cli.sim import add_scenario_arguments, corrupt_windows, human_summary, plot_run, slow_faults
from bruce.config import load_runtime
from bruce.errors import UserError
from bruce.threads.stack import stack_rates

ROBOT_DOC = """``bruce launch robot [--emulated]``: the full stack on the hardware driver (registered by ``bruce launch``).

- ``--emulated`` (default runner lockstep): estimation, high level and low level as usual, and as the driver
  ``python -m bruce.threads.process driver --driver hil``: MuJoCo world, BEAR chain and IMU board emulated byte-exactly on pseudo-terminals,
  the real driver code in between (``--inject KIND:RATE`` faults). Prints the ``bruce sim`` summary plus
  ``hw_faults`` (driver state and per-device counters, faults injected).
- without ``--emulated``: the real robot, real time only: the control processes, :mod:`bruce.hw.process` (its loop:
  :mod:`bruce.threads.hardware`) and the arms (:mod:`bruce.threads.arms`) on the ports of config/hardware.toml.
  With ``--duration``/``--vx`` the launcher is the operator (writes ``user`` from the scenario on the wall clock);
  otherwise it runs until Ctrl-C and takes commands from ``bruce teleop`` / ``bruce shm set user``. Every exit path
  ends in damping (the driver's own stop, and the actuator watchdog)."""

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

    conv.__name__ = "PROC@T"
    return conv


def register(sub: argparse._SubParsersAction) -> None:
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
    add_scenario_arguments(s, default_runner="realtime", runners=("realtime", "lockstep"), video=False)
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
    _wbc_rate_argument(s)
    s.set_defaults(func=run_sim)
    register_robot(targets)


def _wbc_rate_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--wbc-rate", type=int, default=None, metavar="HZ",
                   help="the low level's (whole-body QP's) rate, one of config/runtime.toml [rates] wbc_hz (default: "
                   "the estimation's rate). Above it the low level steps on the latest state; the simulated driver "
                   "ticks at this rate (the robot's driver runs its 1 kHz bus cycle in any case)")


def _tools(args: argparse.Namespace, ns: str) -> list[tuple[str, list[str]]]:
    """Extra processes requested on the command line (the Zenoh bridge, the gain monitor)."""
    tools: list[tuple[str, list[str]]] = []
    if getattr(args, "gains", False):
        tools.append(("gains", [sys.executable, "-I", "-m", "bruce.threads.gain_monitor", "--robot", ns,
                                "--parent", str(os.getpid())]))
    if args.bridge is None:
        if args.bridge_allow_commands:
            raise UserError("--bridge-allow-commands needs --bridge")
        return tools
    from bruce.bridge.launch import bridge_argv

    tools.append(("bridge", bridge_argv(ns, allow_commands=args.bridge_allow_commands,
                                        listen=[args.bridge] if args.bridge else [],
                                        rt_priority=load_runtime().priority.get("bridge", 0))))
    return tools


def run_sim(args: argparse.Namespace) -> int:
    from bruce.threads.simrun import build_scenario, default_scenario
    from bruce.threads.supervisor import StackSpec, Supervisor

    scripted = any(v is not None for v in (args.scenario, args.duration, args.vx, args.vy, args.yaw_rate)) \
        or args.push or args.terrain
    stack_rates(args.wbc_rate)      # a rate the stack does not support: one line, exit 2
    faults = [*args.kill, *args.stop]
    slow = slow_faults(args)
    if not scripted and faults:
        raise UserError("--kill/--stop need a scripted run (--duration S, --vx V or --scenario NAME)")
    sc = None
    if scripted:
        args.scenario = default_scenario(args, moving="walk", still="stand")
        sc = build_scenario(args)
        ns = args.robot or f"sim{os.getpid()}"
    else:
        from bruce.config import load_robot

        ns = args.robot or load_robot().name

    def announce(ns: str) -> None:
        if sc is None:
            print(f"stack running in namespace {ns!r} ({args.runner}). Inspect: bruce shm ls --robot {ns}; "
                  f"drive: bruce teleop --robot {ns}; stop: Ctrl-C", file=sys.stderr, flush=True)

    res = Supervisor.run(StackSpec(ns, sc, args.runner, "sim", args.gait or "walk", faults=tuple(faults),
                                   corrupt=corrupt_windows(args), slow=slow, record=args.record,
                                   tools=tuple((n, tuple(a)) for n, a in _tools(args, ns)),
                                   keep_run_dir=args.keep_run_dir, on_running=announce,
                                   on_starting=_starting(args.runner), wbc_rate=args.wbc_rate))
    summary = res.summary
    if res.interrupted or sc is None:
        left = summary.get("segments_left")
        print("stopped: every process ended, " + (f"segments left: {', '.join(left)}" if left else
                                                  "every segment was removed")
              + (f"; run folder kept: {res.run_dir}" if res.run_dir else ""), file=sys.stderr)
        # README "Exit codes": Ctrl-C is how a stack without a scenario ends (0); a scenario cut short is 130
        return 130 if res.interrupted and sc is not None else 0
    if "fell" not in summary:    # the driver stopped on a fault it named (#19): no trajectory to summarise
        print(json.dumps(to_jsonable(summary)) if args.json else "stopped on a fault: " + "; ".join(
            f"{f['process']}: {f['reason']}" for f in summary["faults"]))
        return 1
    if args.plot:
        plot_run(res.log, summary, args.plot)
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        print(human_summary(summary))
        if "fault" in summary:
            print(f"  fault: {summary['fault']}; damping after {summary['damping_after_ms']} ms")
    return 1 if summary["fell"] and not (faults or slow) else 0


def register_robot(targets: argparse._SubParsersAction) -> None:
    r = targets.add_parser("robot", help="the stack on the hardware driver (real robot, or --emulated HIL)",
                           description=ROBOT_DOC.split("\n\n")[0] + " The real robot and --emulated use the same "
                           "control processes; only the driver changes.")
    add_scenario_arguments(r, default_runner="auto", runners=("auto", "realtime", "lockstep"), video=False)
    r.set_defaults(scenario=None)
    r.add_argument("--emulated", action="store_true",
                   help="emulated BEARs and IMU board on pseudo-terminals, backed by MuJoCo (hardware in the loop)")
    r.add_argument("--inject", action="append", default=[], metavar="KIND:RATE",
                   help="with --emulated: fault injection into both emulators: corrupt (per byte), drop, delay, "
                        "wrong_id, garbage (per packet), e.g. --inject corrupt:0.005 --inject drop:0.01")
    r.add_argument("--seed", type=int, default=0, help="fault injection seed (default 0)")
    r.add_argument("--bringup", action="store_true",
                   help="bring-up mode (robot on a stand): every joint torque limit x config/hardware.toml [health] "
                        "bringup_torque_scale (0.2); shown in bruce shm ls; never a config default (docs/safety.md)")
    _wbc_rate_argument(r)
    r.set_defaults(func=run_robot)


def run_robot(args: argparse.Namespace) -> int:
    from bruce.config import load_robot
    from bruce.hw.faults import Faults

    stack_rates(args.wbc_rate)      # a rate the stack does not support: one line, before any hardware check
    runner = args.runner
    if runner == "auto":
        runner = "lockstep" if args.emulated else "realtime"
    if runner == "lockstep" and not args.emulated:
        raise UserError("the real robot runs in real time: --runner lockstep needs --emulated")
    if args.inject and not args.emulated:
        raise UserError("--inject needs --emulated (faults are injected by the emulators)")
    if args.record:
        raise UserError("--record: not available for launch robot")
    try:
        Faults.parse(args.inject)
    except ValueError as e:
        raise UserError(str(e)) from None
    robot = load_robot()
    scripted = any(v is not None for v in (args.scenario, args.duration, args.vx, args.vy, args.yaw_rate)) \
        or args.push or args.terrain
    sc = None
    if scripted:
        from bruce.threads.simrun import build_scenario, default_scenario

        args.scenario = default_scenario(args, moving="walk", still="stand")
        sc = build_scenario(args)
    if not args.emulated and (args.push or args.terrain):
        raise UserError("--push/--terrain exist only in simulation: use --emulated")
    if args.emulated:
        return _run(args, sc, runner, args.robot or f"hil{os.getpid()}", "hil")
    _check_hardware_present()
    return _run(args, sc, "realtime", args.robot or robot.name, "hardware")


def _check_hardware_present() -> None:
    """Before any process starts: the robot's device nodes (config/hardware.toml) exist, else one line that says
    which and how to go on (`bruce hw scan` checks them in depth; `--emulated` runs without hardware)."""
    from bruce.hw.dynamixel_driver import load_dynamixel
    from bruce.hw.settings import load_hardware

    hw = load_hardware()
    ports = [("BEAR chain", hw.bear.port)] if hw.bear.backend == "bear" else []
    ports.append(("IMU/contact board", hw.imu.port))
    ports.append(("Dynamixel arm port", load_dynamixel().port))   # the arms process (#25)
    missing = [f"{what} {port}" for what, port in ports if not os.path.exists(port)]
    if hw.bear.backend != "bear" and hw.can.interface == "socketcan" \
            and not os.path.exists(f"/sys/class/net/{hw.can.channel}"):
        missing.append(f"CAN interface {hw.can.channel}")
    if missing:
        raise UserError(f"no robot hardware: {', '.join(missing)} not found (ports: config/hardware.toml; check "
                        "with `bruce hw scan`, or run the same stack against emulators: bruce launch robot --emulated)")


def _starting(runner: str):
    """The line before a start-up that takes seconds (processes, warm-up; the first run compiles the kernels)."""
    def say(ns: str) -> None:
        print(f"starting the stack in namespace {ns!r} ({runner}): processes and warm-up, up to a minute on a "
              "first run...", file=sys.stderr, flush=True)
    return say


def _run(args, sc, runner: str, ns: str, driver: str) -> int:
    """The stack through the one orchestrator (:meth:`bruce.threads.supervisor.Supervisor.run`)."""
    from bruce.threads.supervisor import StackSpec, Supervisor

    def announce(ns: str) -> None:
        if sc is None:
            what = "emulated robot" if driver == "hil" else "robot stack"
            if args.bringup:
                what += " in BRING-UP MODE (torque limits scaled down)"
            print(f"{what} running in namespace {ns!r} ({runner}). Inspect: bruce shm ls --robot {ns}; drive: "
                  f"bruce teleop --robot {ns}; stop: Ctrl-C (ends in damping)", file=sys.stderr, flush=True)

    res = Supervisor.run(StackSpec(ns, sc, runner, driver, args.gait or "walk", inject=tuple(args.inject),
                                   seed=args.seed, slow=slow_faults(args), keep_run_dir=args.keep_run_dir,
                                   on_running=announce, bringup=args.bringup, on_starting=_starting(runner),
                                   wbc_rate=args.wbc_rate))
    summary = res.summary
    if res.interrupted:
        left = summary.get("segments_left")
        print("stopped: the driver damped, every process ended, " + (f"segments left: {', '.join(left)}" if left
              else "every segment was removed"), file=sys.stderr)
        return 0
    if args.plot and res.log:
        plot_run(res.log, summary, args.plot)
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        if "fell" in summary:
            print(human_summary(summary))
        h = summary.get("hw_faults", {})
        bus = h.get("actuators", {}).get("bus", {})
        print(f"  hardware: {h.get('state')} ({h.get('reason') or 'ok'}); bus cycles {bus.get('cycles', 0)}, "
              f"timeouts {bus.get('timeouts', 0)}, retries {bus.get('retries', 0)}, checksum errors "
              f"{bus.get('checksum_errors', 0)}; injected {h.get('injected', {})}")
        arms = h.get("arms")
        if arms:    # the arms process (#25)
            abus = arms["health"]["bus"]
            print(f"  arms: {arms['fault'] or 'ok'}; cycles {arms['cycles']}, incomplete {arms['incomplete_cycles']}, "
                  f"timeouts {abus.get('timeouts', 0)}, corrupt {abus.get('corrupt', 0)}; "
                  f"max tracking error {arms['max_tracking_error_rad']:.4f} rad")
    if driver == "hardware":
        return 0 if summary.get("final_state") == "damped" else 1
    return 1 if summary.get("fell", True) else 0   # no "fell": the driver stopped on a fault it named
