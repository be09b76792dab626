"""State-estimator tick (:class:`bruce.control.estimator.Estimator.step`): filters, orientation, leg odometry, CoM.

Inputs: >= 10^4 recorded raw sensor readings (IMU, joint encoders in joint space, foot switches, planner phase) of a
MuJoCo closed-loop run (:mod:`bruce.bench._lowlevel_states`; default: the full stack walking at 0.3 m/s),
replayed in order into a fresh estimator. The garbage collector is disabled while timing. Extra figures
``cpu_p50_us``/``cpu_p99_us``: the same calls on the thread CPU clock (robust to preemption).
"""

from __future__ import annotations

import argparse
import gc
from typing import Any


def add_arguments(p: argparse.ArgumentParser) -> None:
    from bruce.bench._lowlevel_states import add_state_arguments

    add_state_arguments(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bruce.bench._lowlevel_states import describe, record_states, time_cpu
    from bruce.bench.harness import time_case
    from bruce.config import load_robot
    from bruce.control.estimator import Estimator

    robot = load_robot()
    ticks, source = record_states(robot, float(getattr(args, "seconds", 25.0)), getattr(args, "states", "walk"))
    n = len(ticks)
    est = Estimator(robot)
    cur = {"i": 0}

    def setup(i: int) -> None:
        cur["i"] = i % n

    def tick() -> None:
        k = ticks[cur["i"]]
        est.step(k.t, k.acc, k.gyr, k.q, k.dq, k.contacts, k.phase)

    gc.collect()
    gc.disable()
    try:
        res = time_case(tick, n=n, warmup=200, setup=setup)
        res.update(time_cpu(tick, n, setup))
    finally:
        gc.enable()
    res["target_p99_us"] = 200.0
    return {"states": n, "states_source": source, "recorded": describe(ticks), "estimator_tick": res}
