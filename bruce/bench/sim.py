"""Simulated seconds per wall second of the default scenario through the inline and the lockstep runners."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="demo", help="scenario to time (default: demo)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")


def run(args: argparse.Namespace) -> dict:
    from bruce.config import load_robot
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.simrun import run_inline_scenario
    from bruce.threads.supervisor import run_process_scenario

    robot = load_robot()
    sc = with_overrides(scenario(args.scenario), duration=args.duration)
    _, s_inline = run_inline_scenario(robot, sc)
    _, s_lock = run_process_scenario(robot, sc, runner="lockstep")
    procs = s_lock["timing"]["processes"]
    return {"inline": {"realtime_factor": s_inline["timing"]["realtime_factor"], "fell": s_inline["fell"]},
            "lockstep": {"realtime_factor": s_lock["timing"]["realtime_factor"], "fell": s_lock["fell"],
                         "work_p99_us": {k: (v or {}).get("work_p99_us") for k, v in procs.items()}},
            "scenario": sc.name, "simulated_s": sc.duration}
