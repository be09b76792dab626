"""``bruce sim``: run a scenario of the full stack in MuJoCo, headless by default, and summarise it (printing,
plots and video live here; the runs themselves in :mod:`bruce.threads.simrun` and :mod:`bruce.threads.supervisor`)."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace


from bruce.cli.common import finite_float, gait_name_arg, output_file, positive_int, run_duration
from bruce.errors import UserError
from bruce.sim.run_plot import plot_run

RUNNERS = ("inline", "lockstep", "realtime")


def corrupt_spec(text: str) -> tuple[str, float, float]:
    """``PROC@T[:DUR]`` for ``--corrupt``."""
    proc, sep, rest = text.partition("@")
    parts = rest.split(":")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if not sep or proc not in ("estimation", "high_level", "low_level") or len(vals) not in (1, 2) \
            or not all(v >= 0 and v < float("inf") for v in vals):
        raise argparse.ArgumentTypeError(f"expected PROC@T[:DUR] with PROC one of estimation, high_level, "
                                         f"low_level and T, DUR >= 0, got {text!r}")
    return proc, vals[0], vals[1] if len(vals) == 2 else 0.05


def slow_spec(text: str) -> tuple[str, float, float]:
    """``PROC@T:MS`` for ``--slow``: MS milliseconds of extra work on every tick of PROC from stack time T."""
    proc, sep, rest = text.partition("@")
    parts = rest.split(":")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    procs = ("estimation", "high_level", "low_level", "driver")
    if not sep or proc not in procs or len(vals) != 2 or not all(0 <= v < float("inf") for v in vals) \
            or vals[1] > 1000:
        raise argparse.ArgumentTypeError(f"expected PROC@T:MS with PROC one of {', '.join(procs)}, T >= 0 s and "
                                         f"0 <= MS <= 1000, got {text!r}")
    return proc, vals[0], vals[1]


def add_scenario_arguments(p: argparse.ArgumentParser, default_runner: str, runners: tuple[str, ...] = RUNNERS,
                           video: bool = True) -> None:
    """Options shared by ``bruce sim`` and ``bruce launch sim|robot``. ``runners``: the runners the command can run
    (only those are offered); ``video``: whether ``--video`` exists (an offscreen render of a simulated run)."""
    from bruce.sim.scenario import SCENARIOS
    from bruce.sim.terrain import TERRAINS

    p.add_argument("--scenario", metavar="NAME",
                   help="named scenario: " + "; ".join(f"{k}: {v.description}" for k, v in SCENARIOS.items())
                   + " (default: demo; with a --gait other than walk: march)")
    p.add_argument("--duration", type=run_duration, metavar="S", help="simulated seconds (default: the scenario's)")
    p.add_argument("--vx", type=finite_float, metavar="V", help="forward velocity command [m/s] while walking")
    p.add_argument("--vy", type=finite_float, metavar="V", help="lateral velocity command [m/s] (left positive)")
    p.add_argument("--yaw-rate", type=finite_float, metavar="W", help="yaw rate command [rad/s] (CCW positive)")
    p.add_argument("--push", action="append", default=[], metavar="T:F:ANGLE[:DUR[:BODY]]",
                   help="push at time T [s], F [N], ANGLE [deg] in the heading frame (0 forward, 90 left, 180 back, "
                        "-90 right), for DUR [s] (default 0.1), at the COM of BODY: torso (default), thigh_r, "
                        "thigh_l, shank_r, shank_l, foot_r, foot_l; repeatable; replaces the scenario's")
    p.add_argument("--random-pushes", metavar="N:FMIN-FMAX:DURMIN-DURMAX",
                   help="N pushes at random times, angles, forces [N], durations [s] and bodies (deterministic for "
                        "bruce sim --seed); with --push: both; replaces the scenario's")
    p.add_argument("--terrain", choices=TERRAINS, help="terrain (default: the scenario's): flat, slats, seesaw, rough "
                   "(+-1.5 cm height field), soft (compliant mat, 1-2 cm sink), sliding (loose boards)")
    p.add_argument("--terrain-seed", type=int, metavar="S", help="seed of the random terrains (rough, slats, sliding; "
                   "default: config/sim.toml)")
    p.add_argument("--gait", metavar="G", type=gait_name_arg,
                   help="gait: walk, run, hop1, hop2 or dance (parameter sets of config/gait.toml; default: walk)")
    what = {"inline": "inline: one process", "lockstep": "lockstep: one process per component, the simulator is "
            "the clock (deterministic)", "realtime": "realtime: processes paced by the wall clock",
            "auto": "auto: lockstep with --emulated, realtime on the robot"}
    p.add_argument("--runner", choices=runners, default=default_runner,
                   help="; ".join(what[r] for r in runners) + f" (default: {default_runner})")
    p.add_argument("--robot", metavar="NAME", help="robot name = shared-memory namespace (default: from config, "
                   "with a per-run suffix for sim)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--plot", type=output_file, metavar="FILE", help="write a plot like dissertation fig. 4.4 (PNG)")
    p.add_argument("--cycle-plot", type=output_file, metavar="FILE",
                   help="write a plot of two gait cycles from the middle of the run "
                   "(CoM height, foot contacts and flight, planned stance duration; PNG)")
    if video:
        p.add_argument("--video", type=output_file, metavar="FILE",
                       help="render an offscreen MP4 (needs an OpenGL backend: EGL or OSMesa)")
    p.add_argument("--record", type=output_file, metavar="FILE", help="record every blackboard segment to MCAP")
    p.add_argument("--sensor-fault", action="append", default=[], metavar="SPEC",
                   help="simulated sensor failure: imu_stop@T[:DUR] or switch_stuck@T:POINT[:DUR] (POINT toe_r, "
                        "heel_r, toe_l, heel_l); repeatable")
    p.add_argument("--corrupt", action="append", default=[], type=corrupt_spec, metavar="PROC@T[:DUR]",
                   help="fault injection: the outputs of PROC (estimation, high_level, low_level) are NaN from T "
                        "for DUR s (default 0.05); repeatable")
    p.add_argument("--slow", action="append", default=[], type=slow_spec, metavar="PROC@T:MS",
                   help="fault injection: MS milliseconds of extra work on every tick of PROC (estimation, "
                        "high_level, low_level, driver) from stack time T [s]; with --runner realtime the overrun "
                        "rule names it (config/runtime.toml); repeatable (one per process)")
    p.add_argument("--keep-run-dir", action="store_true",
                   help="keep the run folder (/tmp/bruce-run-*: loop statistics, the driver's result) and print it")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run a scenario in MuJoCo (headless) and print a summary",
                       description="Run the full stack (estimation, DCM planner, whole-body QP) on the simulated "
                       "BRUCE. With no options: the default demo (stand, walk at 0.3 m/s, four 12 N pushes, stop), "
                       "writing bruce-sim.png. Everything in the JSON outside 'timing' is a pure function of the "
                       "scenario (inline and lockstep runners).")
    add_scenario_arguments(p, default_runner="lockstep")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of --random-pushes (default 0)")
    p.add_argument("--preview", type=positive_int, metavar="N", help="the footstep planner plans N preview steps "
                   "(fig. 4.5: 1, 2, 3; default the gait set's, 3); --runner inline")
    p.add_argument("--realism", choices=("on", "off"), help="the realistic sim (IMU noise and bias drift, encoder "
                   "quantization, a bus cycle of latency, per-motor torque limits, a perturbed plant: config/sim.toml "
                   "[realism]) on or off (default: its 'enabled')")
    p.set_defaults(func=run)


def corrupt_windows(args: argparse.Namespace) -> dict[str, list[tuple[float, float]]]:
    """``--corrupt`` as per-process windows."""
    corrupt: dict[str, list[tuple[float, float]]] = {}
    for proc, t, d in getattr(args, "corrupt", None) or []:
        corrupt.setdefault(proc, []).append((t, d))
    return corrupt


def slow_faults(args: argparse.Namespace) -> dict[str, tuple[float, float]]:
    """``--slow`` as ``{process: (t, ms)}`` (one per process)."""
    slow: dict[str, tuple[float, float]] = {}
    for proc, t, ms in getattr(args, "slow", None) or []:
        if proc in slow:
            raise UserError(f"--slow: {proc} given twice")
        slow[proc] = (t, ms)
    return slow


def human_summary(s: dict) -> str:
    lines = [f"scenario {s['scenario']} ({s['duration_s']:.2f} s simulated, terrain {s['terrain']}): "
             + ("FAILED at t = %.2f s: %s" % (s["t_fell"], s["failure"]) if s.get("failure")
                else "FELL at t = %.2f s" % s["t_fell"] if s["fell"] else "stayed up"),
             f"  distance {s['distance_m']:.2f} m, mean velocity vx {s['mean_velocity'][0]:+.3f} m/s, "
             f"vy {s['mean_velocity'][1]:+.3f} m/s, yaw rate {s['mean_velocity'][2]:+.3f} rad/s "
             f"(walking part after its first second)",
             f"  steps {s['steps']}, max torso tilt {s['max_tilt_deg']:.1f} deg",
             f"  sensors: {s.get('sensor_faults', 'ok')}; controller: "
             + ", ".join(f"{k} {v}" for k, v in s.get("controller", {}).items())]
    for p in s["pushes"]:
        lines.append(f"  push t={p['t']:.2f} s {p['force']:.0f} N at {p['angle']:.0f} deg for {p['duration']:.2f} s: "
                     + ("survived" if p["survived"] else ("not applied" if not p["applied"] else "FELL")))
    for f in s.get("faults", []):
        lines.append(f"  fault: {f['process']} {f['kind']} at t = {f['t']:.3f} s"
                     + (f" ({f.get('cause') or f.get('reason')})" if f.get("cause") or f.get("reason") else ""))
    tm = s["timing"]
    lines.append(f"  wall {tm['wall_s']:.1f} s, real-time factor {tm['realtime_factor']:.2f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``bruce sim``."""
    import json

    from bruce.cli.common import to_jsonable
    from bruce.cli.compiling import install_compile_notice
    from bruce.config import load_robot
    from bruce.threads.simrun import build_scenario, run_inline_scenario

    scenario = build_scenario(args)
    if getattr(args, "realism", None):     # to the driver, in whichever process it runs
        scenario = replace(scenario, extra={**scenario.extra, "realism": args.realism})
    preview = getattr(args, "preview", None)
    if preview is not None and args.runner != "inline":
        raise UserError("--preview sets the planner of the inline runner: add --runner inline")
    if args.record and args.runner == "inline":
        raise UserError("--record records the blackboard: use --runner lockstep or realtime (inline has none)")
    robot = load_robot()
    gait = args.gait or "walk"
    corrupt = corrupt_windows(args)
    slow = slow_faults(args)
    inline = args.runner == "inline" or bool(scenario.extra.get("pipeline"))   # the demos run inline only
    ns = None if inline else (args.robot or f"sim{os.getpid()}")
    # say what is about to happen (the first run on a fresh install compiles numba kernels for about a minute)
    sys.stderr.write(f"bruce sim: scenario {scenario.name}, {scenario.duration:g} s simulated, gait {gait}, runner "
                     f"{'inline' if inline else args.runner}"
                     + (f", namespace {ns} (bruce shm ls --robot {ns})" if ns else "") + "\n")
    sys.stderr.flush()
    notice = install_compile_notice("bruce sim")   # a line while the first run compiles (nothing once cached)
    if inline:
        from bruce.campaign.run import preview_hook

        if slow:
            raise UserError("--slow adds work to a process's ticks: use --runner realtime (or lockstep)")
        drv, summary = run_inline_scenario(robot, scenario, gait=gait, corrupt=corrupt, wrap=preview_hook(preview))
        log = drv.log.arrays()
    else:
        from bruce.threads.supervisor import StackSpec, Supervisor

        res = Supervisor.run(StackSpec(ns, scenario, args.runner, "sim", gait,
                                       corrupt=corrupt, slow=slow, record=args.record,
                                       keep_run_dir=args.keep_run_dir))
        summary, log = res.summary, res.log
        if res.run_dir:
            summary["run_dir"] = res.run_dir
        if "fell" not in summary:   # interrupted, or the driver stopped on a fault it named (#19): no trajectory
            print(json.dumps(to_jsonable(summary)) if args.json else "interrupted" if res.interrupted else
                  "stopped on a fault: " + "; ".join(f"{f['process']}: {f['reason']}" for f in summary["faults"]))
            return 130 if res.interrupted else 1     # the exit codes of README "Exit codes"
    notice.finish()
    plot = args.plot
    if plot is None and scenario.name == "demo" and not args.json:
        plot = "bruce-sim.png"
    if plot:
        plot_run(log, summary, plot)
        summary["plot"] = os.path.abspath(plot)
    if getattr(args, "cycle_plot", None):
        from bruce.sim.gait_plot import plot_gait_cycles

        t0, t1 = plot_gait_cycles({gait: log}, args.cycle_plot, t_from=0.5 * float(log["t"][-1]))[gait]
        summary["cycle_plot"] = {"path": os.path.abspath(args.cycle_plot), "t": [t0, t1]}
    if args.video:
        from bruce.sim.render import render_video

        from bruce.model.mjcf import build_mjcf
        from bruce.sim.settings import load_sim_settings
        from bruce.sim.terrain import terrain_model

        settings = load_sim_settings()
        tr = terrain_model(scenario.terrain, settings.terrain)
        xml = build_mjcf(robot, timestep=settings.timestep, **tr.mjcf_kwargs())
        frames = render_video(xml, log, args.video)
        summary["video"] = {"path": os.path.abspath(args.video), "frames": frames}
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        print(human_summary(summary))
        if plot:
            print(f"  plot written to {plot}")
        if "cycle_plot" in summary:
            print(f"  gait cycles written to {args.cycle_plot}")
        if args.video:
            print(f"  video written to {args.video}")
        if "record" in summary:
            r = summary["record"]
            print(f"  recorded {r['messages']} records to {args.record} ({r['gaps']} sequence gaps)")
    return 1 if summary["fell"] and not slow else 0
