"""``bruce launch robot [--emulated]``: the full stack on the hardware driver (registered by ``bruce launch``).

- ``--emulated`` (default runner lockstep): estimation, high level and low level as usual, and as the driver
  :mod:`bruce.hw.hil_process`: MuJoCo world, BEAR chain and IMU board emulated byte-exactly on pseudo-terminals,
  the real driver code in between (``--inject KIND:RATE`` faults). Prints the ``bruce sim`` summary plus
  ``hw_faults`` (driver state and per-device counters, faults injected).
- without ``--emulated``: the real robot, real time only: the control processes and :mod:`bruce.hw.process` on the
  ports of config/hardware.toml. With ``--duration``/``--vx`` the launcher is the operator (writes ``user`` from
  the scenario on the wall clock); otherwise it runs until Ctrl-C and takes commands from ``bruce teleop`` /
  ``bruce shm set user``. Every exit path ends in damping (the driver's own stop, and the actuator watchdog).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from bruce.errors import UserError


def register(targets: argparse._SubParsersAction) -> None:
    from bruce.cli.sim import add_scenario_arguments

    r = targets.add_parser("robot", help="the stack on the hardware driver (real robot, or --emulated HIL)",
                           description=__doc__.split("\n\n")[0] + " The real robot and --emulated use the same "
                           "control processes; only the driver changes.")
    add_scenario_arguments(r, default_runner="auto")
    r.set_defaults(scenario=None)
    r.add_argument("--emulated", action="store_true",
                   help="emulated BEARs and IMU board on pseudo-terminals, backed by MuJoCo (hardware in the loop)")
    r.add_argument("--inject", action="append", default=[], metavar="KIND:RATE",
                   help="with --emulated: fault injection into both emulators: corrupt (per byte), drop, delay, "
                        "wrong_id, garbage (per packet), e.g. --inject corrupt:0.005 --inject drop:0.01")
    r.add_argument("--seed", type=int, default=0, help="fault injection seed (default 0)")
    r.set_defaults(func=run_robot)


def _spawn(sup, name: str, cmd: list[str]):
    """Start one of our driver processes under the runtime's supervisor (its ready-pipe handshake)."""
    from bruce.threads.supervisor import Child

    rfd, wfd = os.pipe()
    stats = os.path.join(sup.workdir, f"{name}.stats.json")
    proc = subprocess.Popen([*cmd, "--ready-fd", str(wfd)], pass_fds=(wfd,), stdin=subprocess.DEVNULL)
    os.close(wfd)
    c = Child(name, proc, stats)
    c._ready_fd = rfd  # type: ignore[attr-defined]
    c._keep = False  # type: ignore[attr-defined]
    sup.children.append(c)
    return c, stats


def run_robot(args: argparse.Namespace) -> int:
    from bruce.config import load_robot
    from bruce.hw.faults import Faults

    runner = args.runner
    if runner == "auto":
        runner = "lockstep" if args.emulated else "realtime"
    if runner == "inline":
        raise UserError("bruce launch runs processes: --runner must be lockstep or realtime")
    if runner == "lockstep" and not args.emulated:
        raise UserError("the real robot runs in real time: --runner lockstep needs --emulated")
    if args.inject and not args.emulated:
        raise UserError("--inject needs --emulated (faults are injected by the emulators)")
    if args.video or args.viewer or args.record:
        raise UserError("--video/--viewer/--record: not available for launch robot")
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
        ns = args.robot or f"hil{os.getpid()}"
        return _run_emulated(args, robot, sc, runner, ns)
    return _run_hardware(args, robot, sc, args.robot or robot.name)


def _print(args, summary: dict) -> None:
    from bruce.cli.common import to_jsonable

    if args.json:
        print(json.dumps(to_jsonable(summary)))
        return
    from bruce.threads.simrun import human_summary

    if "fell" in summary:
        print(human_summary(summary))
    h = summary.get("hw_faults", {})
    bus = h.get("actuators", {}).get("bus", {})
    print(f"  hardware: {h.get('state')} ({h.get('reason') or 'ok'}); bus cycles {bus.get('cycles', 0)}, "
          f"timeouts {bus.get('timeouts', 0)}, retries {bus.get('retries', 0)}, checksum errors "
          f"{bus.get('checksum_errors', 0)}; injected {h.get('injected', {})}")


def _run_emulated(args, robot, sc, runner: str, ns: str) -> int:
    from bruce.sim.scenario import scenario_to_json
    from bruce.threads.simrun import plot_run, summary_from_result
    from bruce.threads.stack import PIPELINE
    from bruce.threads.supervisor import Supervisor, _create_user_segment, _refuse_live_writer

    _refuse_live_writer(ns)
    sup = Supervisor(ns, runner)
    result_path = os.path.join(sup.workdir, "result.json")
    cmd = [sys.executable, "-m", "bruce.hw.hil_process", "--robot", ns, "--runner", runner, "--result",
           result_path, "--seed", str(args.seed)]
    for x in args.inject:
        cmd += ["--inject", x]
    if sc is not None:
        scen_path = os.path.join(sup.workdir, "scenario.json")
        Path(scen_path).write_text(scenario_to_json(sc))
        cmd += ["--scenario", scen_path, "--duration", repr(sc.duration)]
    else:
        _create_user_segment(ns)
        cmd += ["--duration", "1e9"]
    t0 = time.perf_counter()
    wall = 0.0
    try:
        for name in PIPELINE:
            sup.spawn(name, ["--gait", args.gait or "walk"])
        driver, stats = _spawn(sup, "driver", cmd + ["--stats", os.path.join(sup.workdir, "driver.stats.json")])
        sup.wait_ready()
        if sc is None:
            print(f"emulated robot running in namespace {ns!r} ({runner}). Inspect: bruce shm ls --robot {ns}; "
                  f"drive: bruce teleop --robot {ns}; stop: Ctrl-C", file=sys.stderr, flush=True)
        t_start = time.perf_counter()
        try:
            while driver.proc.poll() is None:
                time.sleep(0.05)
                sup.poll()
        except KeyboardInterrupt:
            print("stopped: the driver damped, every process ended, every segment was removed", file=sys.stderr)
            return 0
        sup.poll()
        wall = time.perf_counter() - t_start
        if driver.proc.returncode != 0 or not os.path.exists(result_path):
            raise RuntimeError(f"the HIL driver process failed (exit code {driver.proc.returncode})")
    finally:
        sup.stop()
    result = json.loads(Path(result_path).read_text())
    summary = summary_from_result(sc, result, wall, sup.stats(), time.perf_counter() - t0)
    summary["hw_faults"] = result["hw_faults"]
    summary["emulated"] = True
    if args.plot:
        import numpy as np

        plot_run(dict(np.load(result_path + ".npz")), summary, args.plot)
    _print(args, summary)
    return 1 if summary["fell"] else 0


def _run_hardware(args, robot, sc, ns: str) -> int:
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS, Source, UserMode
    from bruce.threads.stack import PIPELINE
    from bruce.threads.supervisor import Supervisor, _create_user_segment, _refuse_live_writer

    _refuse_live_writer(ns)
    sup = Supervisor(ns, "realtime")
    summary_path = os.path.join(sup.workdir, "hw-summary.json")
    cmd = [sys.executable, "-m", "bruce.hw.process", "--robot", ns, "--summary-file", summary_path]
    user = None
    if sc is not None:
        cmd += ["--duration", repr(sc.duration)]
        user = Segment.create("user", SCHEMAS["user"], namespace=ns)
        user.write(SCHEMAS["user"].record(mode=int(UserMode.STAND), source=int(Source.SCRIPT),
                                          t_ns=time.monotonic_ns()))
    else:
        _create_user_segment(ns)
    t0 = time.perf_counter()
    try:
        for name in PIPELINE:
            sup.spawn(name, ["--gait", args.gait or "walk"])
        driver, _ = _spawn(sup, "driver", cmd)
        sup.wait_ready(timeout=300.0)
        if sc is None:
            print(f"robot stack running in namespace {ns!r}. Inspect: bruce shm ls --robot {ns}; drive: bruce teleop "
                  f"--robot {ns}; stop: Ctrl-C (ends in damping)", file=sys.stderr, flush=True)
        t_start = time.monotonic()
        try:
            while driver.proc.poll() is None:
                if user is not None:  # the scenario as operator, on the wall clock
                    c = sc.command_at(time.monotonic() - t_start)
                    user.write(SCHEMAS["user"].record(mode=int(UserMode.STAND), source=int(Source.SCRIPT),
                                                      walk=int(c.walk), vx=c.vx, vy=c.vy, yaw_rate=c.yaw_rate,
                                                      t_ns=time.monotonic_ns()))
                time.sleep(0.02)
                sup.poll()
        except KeyboardInterrupt:
            pass
        wall = time.monotonic() - t_start
    finally:
        sup.stop()  # SIGTERM: the driver ends in damping and removes its segments
        if user is not None:
            user.close(unlink=True)
    out = {"scenario": sc.name if sc else None, "wall_s": wall, "total_wall_s": time.perf_counter() - t0,
           "processes": sup.stats()}
    if os.path.exists(summary_path):
        hw = json.loads(Path(summary_path).read_text())
        out.update({"hw_faults": hw.get("hw_faults", {}), "final_state": hw.get("final_state"),
                    "cycle_p50_us": hw.get("cycle_p50_us"), "cycle_p99_us": hw.get("cycle_p99_us"),
                    "overruns": hw.get("overruns")})
    _print(args, out)
    return 0 if out.get("final_state") == "damped" else 1
