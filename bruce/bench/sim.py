"""Simulated seconds per wall second of the default scenario through the inline and the lockstep runners.

``inline`` also gives, per control tick, the work of the driver and of each component (``work_us``: wall and
thread-CPU p50/p99 [us]) and, timed in the same run on the same ticks, the driver's baseline ``physics_us``: the
physics alone (:meth:`bruce.sim.driver.MujocoDriver.step`, i.e. ``substeps`` MuJoCo steps and the actuator law at
each), with ``driver_over_physics`` (driver tick / physics, p50 and CPU p50: what the driver spends beyond MuJoCo).
``cpu_realtime_factor`` is simulated seconds per thread-CPU second of the inline run (on a shared machine the wall
figure counts the time the run waits for a core; the CPU figure mostly does not). ``lockstep`` adds the
processes' ``work_p50_us``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from bruce.bench.harness import percentiles_us
from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="demo", help="scenario to time (default: demo)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")


class TimedStep:
    """A component (or driver) whose ``step`` is timed, wall and thread CPU, call by call; every other attribute
    is the component's own (the runner sees the same component)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.wall_ns: list[int] = []
        self.cpu_ns: list[int] = []
        self._step = inner.step

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def step(self, *args: Any, **kwargs: Any) -> Any:
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        out = self._step(*args, **kwargs)
        t1, c1 = time.perf_counter_ns(), time.thread_time_ns()
        self.wall_ns.append(t1 - t0)
        self.cpu_ns.append(c1 - c0)
        return out

    def stats(self) -> dict[str, float | int]:
        """``{p50_us, p99_us, n, cpu_p50_us, cpu_p99_us}`` of the calls so far."""
        out = percentiles_us(np.asarray(self.wall_ns))
        cpu = np.asarray(self.cpu_ns, dtype=float) / 1e3
        out["cpu_p50_us"] = float(np.percentile(cpu, 50))
        out["cpu_p99_us"] = float(np.percentile(cpu, 99))
        return out


def run_inline_timed(robot: Any, sc: Any) -> dict[str, Any]:
    """The inline run of ``sc`` with every step timed (see the module docstring)."""
    timed: dict[str, TimedStep] = {}

    def wrap(comp: Any) -> TimedStep:
        t = timed[comp.name] = TimedStep(comp)
        if comp.name == "driver":   # the physics inside the driver's tick: an instance attribute shadows the method
            phys = timed["physics"] = TimedStep(comp.drv)
            comp.drv.step = phys.step
        return t

    c0 = time.thread_time()
    _, s = run_inline_scenario(robot, sc, wrap=wrap)
    cpu_s = time.thread_time() - c0
    work = {name: t.stats() for name, t in timed.items() if name != "physics"}
    phys = timed["physics"].stats()
    drv = work["driver"]
    return {"realtime_factor": s["timing"]["realtime_factor"], "fell": s["fell"],
            "cpu_realtime_factor": s["duration_s"] / cpu_s if cpu_s > 0 else None,
            "work_us": work, "physics_us": phys,
            "driver_over_physics": {"p50": drv["p50_us"] / phys["p50_us"],
                                    "cpu_p50": drv["cpu_p50_us"] / phys["cpu_p50_us"]}}


def run(args: argparse.Namespace) -> dict:
    from bruce.threads.supervisor import run_process_scenario

    robot = load_robot()
    sc = with_overrides(scenario(args.scenario), duration=args.duration)
    inline = run_inline_timed(robot, sc)
    _, s_lock = run_process_scenario(robot, sc, runner="lockstep")
    procs = s_lock["timing"]["processes"]
    return {"inline": inline,
            "lockstep": {"realtime_factor": s_lock["timing"]["realtime_factor"], "fell": s_lock["fell"],
                         "work_p99_us": {k: (v or {}).get("work_p99_us") for k, v in procs.items()},
                         "work_p50_us": {k: (v or {}).get("work_p50_us") for k, v in procs.items()}},
            "scenario": sc.name, "simulated_s": sc.duration}
