"""Scenarios and run summaries shared by every runner (the printing, plots and video are in :mod:`bruce.cli.sim`).

The summary is a pure function of the scenario for the inline and lockstep runners; every wall-clock figure is under
``"timing"``. ``"faults"`` lists what the stack detected: ``{"process", "kind", "t"}`` (``kind`` "fell" with its
``cause``, "overrun", "exited", "stopped"), ``t`` in stack time [s].
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Callable

from bruce.control.sensor_health import describe
from bruce.sim.scenario import (
    parse_push,
    parse_random_pushes,
    parse_sensor_fault,
    scenario,
    with_overrides,
)
from bruce.sim.settings import load_sim_settings
from bruce.threads.stack import PIPELINE, driver_settings, make_component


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
    pushes = [parse_push(p) for p in (args.push or [])]
    rnd = parse_random_pushes(args.random_pushes) if getattr(args, "random_pushes", None) else None
    faults = [parse_sensor_fault(f) for f in (getattr(args, "sensor_fault", None) or [])]
    return with_overrides(scenario(default_scenario(args)), duration=args.duration, vx=args.vx, vy=args.vy,
                          yaw_rate=args.yaw_rate, pushes=pushes, terrain=args.terrain, gait=args.gait,
                          sensor_faults=faults, random=rnd, seed=getattr(args, "seed", 0),
                          terrain_seed=getattr(args, "terrain_seed", None))


def safe_after(faults: list[dict[str, Any]], damping_events: list[float]) -> dict[str, Any] | None:
    """How the stack ended up safe: the driver's first entry into damping at or after the first detected fault."""
    ts = [f["t"] for f in faults if f.get("t") is not None]
    if not ts:
        return None
    damp = [t for t in damping_events if t >= min(ts) - 1e-9]
    return {"first_fault_t": min(ts), "damping_t": damp[0] if damp else None}


def summarize(driver, scenario, wall_s: float, timing_extra: dict | None = None,
              faults: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The JSON summary of a finished run (``driver``: the :class:`SimDriverComponent`; ``faults``: what the stack
    detected, see the module)."""
    s = driver.metrics.summary()
    log = driver.log.arrays()
    steps = int(log["steps_plan"].max()) if len(log["steps_plan"]) else 0
    t_sim = driver.t
    flags = 0
    for f in log["sensor_faults"]:
        flags |= int(f)
    out = {"scenario": scenario.name, "sensor_faults": describe(flags), "fell": s["fell"], "t_fell": s["t_fell"],
           "failure": s.get("failure"), "duration_s": round(t_sim, 6),
           "distance_m": s["distance_m"], "mean_velocity": s["mean_velocity"], "max_tilt_deg": s["max_tilt_deg"],
           "steps": steps, "pushes": s["pushes"], "terrain": scenario.terrain,
           "flight_fraction": s.get("flight_fraction", 0.0),
           **({"arms": driver.arms_summary()} if driver.arms_summary() is not None else {}),   # #25
           "controller": driver.controller_counters, "faults": list(faults or []),
           "safe": safe_after(list(faults or []), driver.damping_events),
           "timing": {"wall_s": wall_s, "realtime_factor": t_sim / wall_s if wall_s > 0 else None,
                      **(timing_extra or {})}}
    return out


def summary_from_result(scenario, result: dict, wall_s: float, stats: dict, total_wall_s: float,
                        faults: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The JSON summary of a process run from the driver's result file, the processes' loop statistics and the
    faults the supervisor saw (the driver's fall comes from its result, so that it is deterministic)."""
    found = [result["fell_fault"]] if result.get("fell_fault") else []
    found = sorted([*found, *(faults or [])], key=lambda f: f["t"] if f.get("t") is not None else float("inf"))
    m = result["metrics"]
    t_sim = float(result["t"])
    # an operator-driven stack (bruce launch sim without a scenario) has no scenario: it is "interactive"
    name, terrain = (scenario.name, scenario.terrain) if scenario is not None else ("interactive", "flat")
    return {"scenario": name, "sensor_faults": describe(int(result.get("sensor_faults", 0))),
            "fell": m["fell"], "t_fell": m["t_fell"],
            "failure": m.get("failure"), "duration_s": round(t_sim, 6),
            "distance_m": m["distance_m"], "mean_velocity": m["mean_velocity"], "max_tilt_deg": m["max_tilt_deg"],
            "steps": int(result["steps"]), "pushes": m["pushes"], "terrain": terrain,
            "flight_fraction": m.get("flight_fraction", 0.0),
            **({"arms": result["arms"]} if result.get("arms") is not None else {}),   # #25
            "controller": result.get("controller", {}), "faults": found,
            "safe": safe_after(found, result.get("damping_events", [])),
            "timing": {"wall_s": wall_s, "realtime_factor": t_sim / wall_s if wall_s > 0 else None,
                       "total_wall_s": total_wall_s, "driver_stalls": result["stalls"], "processes": stats}}


def run_inline_scenario(robot, scenario, settings=None, gait: str = "walk",
                        corrupt: dict[str, list[tuple[float, float]]] | None = None,
                        wrap: Callable[[Any], Any] | None = None, rates=None) -> tuple[Any, dict]:
    """Run a scenario with the inline runner; returns ``(driver_component, summary)``. ``corrupt``: per component,
    windows ``(t, duration)`` in which its outputs are NaN (fault injection). ``wrap``: called on the driver and on
    each component, the runner steps what it returns (``bruce bench sim`` times each step this way). ``rates``: a
    :class:`bruce.threads.stack.Rates` of ``--wbc-rate`` (None: the default stack; ``settings`` then ticks at the
    WBC rate, :func:`bruce.threads.stack.apply_rates`)."""
    from bruce.threads.inline import run_inline
    from bruce.threads.loop import Gate, fall_rule, fell_fault
    from bruce.threads.sim_driver import SimDriverComponent

    settings = settings or load_sim_settings()
    if rates is not None:
        settings = driver_settings(rates, settings)
    drv = SimDriverComponent(robot, settings, scenario)
    comps = [make_component(n, robot, gait, corrupt=(corrupt or {}).get(n), rates=rates) for n in PIPELINE]
    if scenario.extra.get("pipeline"):          # chapter 2 demos (bruce.threads.demos): estimation + one component
        from bruce.threads.demos import make_demo_components

        comps = make_demo_components(scenario.extra["pipeline"], robot)
    n = int(round(scenario.duration / settings.control_dt))
    gate = Gate(None, fall_rule(robot))          # the process driver's gate: a fall damps at the same tick
    stepped = (drv, comps) if wrap is None else (wrap(drv), [wrap(c) for c in comps])
    t0 = time.perf_counter()
    run_inline(*stepped, n, gate=gate)
    wall = time.perf_counter() - t0
    fell = fell_fault(gate)
    return drv, summarize(drv, scenario, wall, faults=[fell] if fell else [])
