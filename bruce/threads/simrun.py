"""Running a simulation scenario end to end (``bruce sim``): pick the runner, collect the summary, plot.

The summary is a pure function of the scenario for the inline and lockstep runners; every wall-clock figure is under
``"timing"``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.control.sensor_health import describe
from bruce.errors import UserError


@dataclass
class SimResult:
    summary: dict[str, Any]
    log: dict[str, np.ndarray]


def default_scenario(args: argparse.Namespace, moving: str = "demo", still: str = "demo") -> str:
    """The scenario when ``--scenario`` is not given: a gait other than walking runs ``march`` (the gait in place, or
    at ``--vx``; the walking demo's 12 N pushes are for walking); walking runs ``moving`` when a velocity is given,
    else ``still``."""
    if args.scenario is not None:
        return args.scenario
    if (args.gait or "walk") != "walk":      # --gait is validated and unprefixed (cli.common.gait_name_arg)
        return "march"
    return moving if any(getattr(args, k, None) is not None for k in ("vx", "vy", "yaw_rate")) else still


def build_scenario(args: argparse.Namespace):
    """The scenario named by ``--scenario`` (:func:`default_scenario` when not given) with the command-line
    overrides applied."""
    from bruce.sim.scenario import parse_push, parse_random_pushes, scenario, with_overrides

    from bruce.sim.scenario import parse_sensor_fault

    pushes = [parse_push(p) for p in (args.push or [])]
    rnd = parse_random_pushes(args.random_pushes) if getattr(args, "random_pushes", None) else None
    faults = [parse_sensor_fault(f) for f in (getattr(args, "sensor_fault", None) or [])]
    return with_overrides(scenario(default_scenario(args)), duration=args.duration, vx=args.vx, vy=args.vy,
                          yaw_rate=args.yaw_rate, pushes=pushes, terrain=args.terrain, gait=args.gait,
                          sensor_faults=faults, random=rnd, seed=getattr(args, "seed", 0))


def summarize(driver, scenario, wall_s: float, timing_extra: dict | None = None) -> dict[str, Any]:
    """The JSON summary of a finished run (``driver``: the :class:`SimDriverComponent`)."""
    s = driver.metrics.summary()
    log = driver.log.arrays()
    steps = int(log["steps_plan"].max()) if len(log["steps_plan"]) else 0
    t_sim = driver.t
    flags = 0
    for f in log["sensor_faults"]:
        flags |= int(f)
    out = {"scenario": scenario.name, "sensor_faults": describe(flags), "fell": s["fell"], "t_fell": s["t_fell"], "duration_s": round(t_sim, 6),
           "distance_m": s["distance_m"], "mean_velocity": s["mean_velocity"], "max_tilt_deg": s["max_tilt_deg"],
           "steps": steps, "pushes": s["pushes"], "terrain": scenario.terrain,
           "flight_fraction": s.get("flight_fraction", 0.0),
           "controller": driver.controller_counters,
           "timing": {"wall_s": wall_s, "realtime_factor": t_sim / wall_s if wall_s > 0 else None,
                      **(timing_extra or {})}}
    return out


def summary_from_result(scenario, result: dict, wall_s: float, stats: dict, total_wall_s: float) -> dict[str, Any]:
    """The JSON summary of a process run from the driver's result file and the processes' loop statistics."""
    m = result["metrics"]
    t_sim = float(result["t"])
    return {"scenario": scenario.name, "sensor_faults": describe(int(result.get("sensor_faults", 0))), "fell": m["fell"], "t_fell": m["t_fell"], "duration_s": round(t_sim, 6),
            "distance_m": m["distance_m"], "mean_velocity": m["mean_velocity"], "max_tilt_deg": m["max_tilt_deg"],
            "steps": int(result["steps"]), "pushes": m["pushes"], "terrain": scenario.terrain,
            "flight_fraction": m.get("flight_fraction", 0.0),
            "controller": result.get("controller", {}),
            "timing": {"wall_s": wall_s, "realtime_factor": t_sim / wall_s if wall_s > 0 else None,
                       "total_wall_s": total_wall_s, "driver_stalls": result["stalls"], "processes": stats}}


def run_inline_scenario(robot, scenario, settings=None, gait: str = "walk",
                        corrupt: dict[str, list[tuple[float, float]]] | None = None) -> tuple[Any, dict]:
    """Run a scenario with the inline runner; returns ``(driver_component, summary)``. ``corrupt``: per component,
    windows ``(t, duration)`` in which its outputs are NaN (fault injection)."""
    from bruce.sim.settings import load_sim_settings
    from bruce.threads.inline import run_inline
    from bruce.threads.sim_driver import SimDriverComponent
    from bruce.threads.stack import PIPELINE, make_component

    settings = settings or load_sim_settings()
    drv = SimDriverComponent(robot, settings, scenario)
    comps = [make_component(n, robot, gait, corrupt=(corrupt or {}).get(n)) for n in PIPELINE]
    if scenario.extra.get("pipeline"):          # chapter 2 demos (bruce.threads.demos): estimation + one component
        from bruce.threads.demos import make_demo_components

        comps = make_demo_components(scenario.extra["pipeline"], robot)
    n = int(round(scenario.duration / settings.control_dt))
    t0 = time.perf_counter()
    run_inline(drv, comps, n)
    wall = time.perf_counter() - t0
    return drv, summarize(drv, scenario, wall)


def plot_run(log: dict[str, np.ndarray], summary: dict, path: str) -> None:
    """Figure in the style of dissertation fig. 4.4: (a) CoM, DCM and feet in the plane, (b) planned step duration
    over time with stance shading and push markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 7.5), gridspec_kw={"height_ratios": [1.3, 1]})
    com, dcm, feet = log["com"], log["dcm_est"], log["feet"]
    a.plot(com[:, 0], com[:, 1], label="CoM (truth)", lw=1.5)
    a.plot(dcm[:, 0], dcm[:, 1], label="DCM (estimated)", lw=1.0, alpha=0.8)
    for leg, (name, col) in enumerate((("right foot", "tab:green"), ("left foot", "tab:orange"))):
        on = log["contact"][:, leg]
        a.plot(feet[on, leg, 0], feet[on, leg, 1], ".", ms=2, color=col, label=name)
    for p in summary["pushes"]:
        k = int(np.searchsorted(log["t"], p["t"]))
        if k < len(com):
            ang = np.deg2rad(p["angle"])
            a.annotate("", xy=(com[k, 0], com[k, 1]),
                       xytext=(com[k, 0] - 0.08 * np.cos(ang), com[k, 1] - 0.08 * np.sin(ang)),
                       arrowprops=dict(arrowstyle="->", color="red"))
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.legend(loc="upper left", fontsize=8)
    a.set_title(f"{summary['scenario']}: fell={summary['fell']}, steps={summary['steps']}, "
                f"v={summary['mean_velocity'][0]:.2f} m/s")
    t = log["t"]
    st = log["stance_plan"]
    T = np.where(st >= 0, log["T_step_plan"], np.nan)
    b.plot(t, T, color="k", lw=1.2, label="planned step duration T_s")
    for leg, col in ((0, "tab:green"), (1, "tab:orange")):
        b.fill_between(t, 0, 1, where=st == leg, color=col, alpha=0.25, transform=b.get_xaxis_transform(),
                       label=("right" if leg == 0 else "left") + " stance")
    for p in summary["pushes"]:
        b.axvspan(p["t"], p["t"] + p["duration"], color="gray", alpha=0.5)
    b.set_xlabel("t [s]")
    b.set_ylabel("T_s [s]")
    b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def human_summary(s: dict) -> str:
    lines = [f"scenario {s['scenario']} ({s['duration_s']:.2f} s simulated, terrain {s['terrain']}): "
             + ("FELL at t = %.2f s" % s["t_fell"] if s["fell"] else "stayed up"),
             f"  distance {s['distance_m']:.2f} m, mean velocity vx {s['mean_velocity'][0]:+.3f} m/s, "
             f"vy {s['mean_velocity'][1]:+.3f} m/s, yaw rate {s['mean_velocity'][2]:+.3f} rad/s "
             f"(walking part after its first second)",
             f"  steps {s['steps']}, max torso tilt {s['max_tilt_deg']:.1f} deg",
             f"  sensors: {s.get('sensor_faults', 'ok')}; controller: "
             + ", ".join(f"{k} {v}" for k, v in s.get("controller", {}).items())]
    for p in s["pushes"]:
        lines.append(f"  push t={p['t']:.2f} s {p['force']:.0f} N at {p['angle']:.0f} deg for {p['duration']:.2f} s: "
                     + ("survived" if p["survived"] else ("not applied" if not p["applied"] else "FELL")))
    tm = s["timing"]
    lines.append(f"  wall {tm['wall_s']:.1f} s, real-time factor {tm['realtime_factor']:.2f}")
    return "\n".join(lines)


def run_sim_command(args: argparse.Namespace) -> int:
    """``bruce sim``."""
    import json

    from bruce.cli.common import to_jsonable
    from bruce.config import load_robot

    scenario = build_scenario(args)
    if args.viewer:
        raise UserError("--viewer: the interactive viewer is not available in this build (use --video FILE.mp4)")
    if args.record and args.runner == "inline":
        raise UserError("--record records the blackboard: use --runner lockstep or realtime (inline has none)")
    robot = load_robot()
    gait = args.gait or "walk"
    corrupt: dict[str, list[tuple[float, float]]] = {}
    for proc, t, d in getattr(args, "corrupt", None) or []:
        corrupt.setdefault(proc, []).append((t, d))
    if args.runner == "inline" or scenario.extra.get("pipeline"):   # the demos run inline only
        drv, summary = run_inline_scenario(robot, scenario, gait=gait, corrupt=corrupt)
    else:
        from bruce.threads.supervisor import run_process_scenario

        drv, summary = run_process_scenario(robot, scenario, runner=args.runner, gait=gait, robot_name=args.robot,
                                            corrupt=corrupt, record=args.record)
    plot = args.plot
    if plot is None and scenario.name == "demo" and not args.json:
        plot = "bruce-sim.png"
    if plot:
        plot_run(drv.log.arrays() if hasattr(drv, "log") else drv["log"], summary, plot)
        summary["plot"] = os.path.abspath(plot)
    if getattr(args, "cycle_plot", None):
        from bruce.sim.gait_plot import plot_gait_cycles

        log = drv.log.arrays() if hasattr(drv, "log") else drv["log"]
        t0, t1 = plot_gait_cycles({gait: log}, args.cycle_plot, t_from=0.5 * float(log["t"][-1]))[gait]
        summary["cycle_plot"] = {"path": os.path.abspath(args.cycle_plot), "t": [t0, t1]}
    if args.video:
        from bruce.sim.render import render_video

        from bruce.model.mjcf import build_mjcf
        from bruce.sim.settings import load_sim_settings
        from bruce.sim.terrain import terrain_xml

        settings = load_sim_settings()
        world, act, _ = terrain_xml(scenario.terrain, settings.terrain)
        xml = build_mjcf(robot, timestep=settings.timestep, extra_world=world, extra_actuator=act)
        frames = render_video(xml, drv.log.arrays(), args.video)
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
    return 1 if summary["fell"] else 0
