"""``bruce sim``: run a scenario of the full stack in MuJoCo, headless by default, and summarise it."""

from __future__ import annotations

import argparse

from bruce.cli.common import Parser, finite_float, gait_name_arg, positive_float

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


def add_scenario_arguments(p: argparse.ArgumentParser, default_runner: str) -> None:
    """Options shared by ``bruce sim`` and ``bruce launch sim``."""
    from bruce.sim.scenario import SCENARIOS
    from bruce.sim.terrain import TERRAINS

    p.add_argument("--scenario", metavar="NAME",
                   help="named scenario: " + "; ".join(f"{k}: {v.description}" for k, v in SCENARIOS.items())
                   + " (default: demo; with a --gait other than walk: march)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="simulated seconds (default: the scenario's)")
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
    p.add_argument("--terrain", choices=TERRAINS, help="terrain (default: the scenario's)")
    p.add_argument("--gait", metavar="G", type=gait_name_arg,
                   help="gait: walk, run, hop1, hop2 or dance (parameter sets of config/gait.toml; default: walk)")
    p.add_argument("--runner", choices=RUNNERS, default=default_runner,
                   help=f"inline: one process; lockstep: one process per component, the simulator is the clock "
                        f"(deterministic); realtime: processes paced by the wall clock (default: {default_runner})")
    p.add_argument("--robot", metavar="NAME", help="robot name = shared-memory namespace (default: from config, "
                   "with a per-run suffix for sim)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--plot", metavar="FILE", help="write a plot like dissertation fig. 4.4 (PNG)")
    p.add_argument("--cycle-plot", metavar="FILE", help="write a plot of two gait cycles from the middle of the run "
                   "(CoM height, foot contacts and flight, planned stance duration; PNG)")
    p.add_argument("--video", metavar="FILE", help="render an offscreen MP4 (needs an OpenGL backend: EGL or OSMesa)")
    p.add_argument("--viewer", action="store_true", help="open the interactive MuJoCo viewer (needs a display)")
    p.add_argument("--record", metavar="FILE", help="record every blackboard segment to MCAP")
    p.add_argument("--sensor-fault", action="append", default=[], metavar="SPEC",
                   help="simulated sensor failure: imu_stop@T[:DUR] or switch_stuck@T:POINT[:DUR] (POINT toe_r, "
                        "heel_r, toe_l, heel_l); repeatable")
    p.add_argument("--corrupt", action="append", default=[], type=corrupt_spec, metavar="PROC@T[:DUR]",
                   help="fault injection: the outputs of PROC (estimation, high_level, low_level) are NaN from T "
                        "for DUR s (default 0.05); repeatable")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run a scenario in MuJoCo (headless) and print a summary",
                       description="Run the full stack (estimation, DCM planner, whole-body QP) on the simulated "
                       "BRUCE. With no options: the default demo (stand, walk at 0.3 m/s, four 12 N pushes, stop), "
                       "writing bruce-sim.png. Everything in the JSON outside 'timing' is a pure function of the "
                       "scenario (inline and lockstep runners).")
    add_scenario_arguments(p, default_runner="lockstep")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of --random-pushes (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bruce.threads.simrun import run_sim_command

    return run_sim_command(args)
