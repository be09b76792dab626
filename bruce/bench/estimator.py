"""State-estimator tick (:class:`bruce.control.estimator.Estimator.step`): filters, orientation, leg odometry, CoM.

Inputs: >= 10^4 recorded raw sensor readings (IMU, joint encoders in joint space, foot switches, planner phase) of a
MuJoCo closed-loop run (:mod:`bruce.bench._lowlevel_states`; default: the full stack walking at 0.3 m/s),
replayed in order into a fresh estimator. The garbage collector is disabled while timing. Extra figures
``cpu_p50_us``/``cpu_p99_us``: the same calls on the thread CPU clock (robust to preemption).

In-run baseline ``estimator_pinocchio_calls``, timed alternately with ``estimator_tick`` on the same recorded state
(:func:`bruce.bench.harness.time_pair`): the leg kinematics and CoM the straightforward way, pinocchio's own calls
alone (outputs left in pinocchio's data): forwardKinematics at the base-frame configuration and velocity,
updateFramePlacements, the placement and getFrameVelocity (LOCAL_WORLD_ALIGNED) of the 8 foot frames (toe, heel,
mid, ankle of both legs) and centerOfMass. It leaves out the filters, orientation update, debouncing and odometry
arithmetic that ``estimator_tick`` also does; ``estimator_tick_over_pinocchio_calls`` is the ratio.
"""

from __future__ import annotations

import argparse
import gc
from typing import Any

from bruce.bench._lowlevel_states import add_state_arguments, describe, record_states
from bruce.bench.harness import time_pair
from bruce.config import load_robot


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_state_arguments(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np
    import pinocchio as pin

    from bruce.control.estimator import Estimator, load_estimator_params

    robot = load_robot()
    ticks, source = record_states(robot, float(getattr(args, "seconds", 25.0)), getattr(args, "states", "walk"))
    n = len(ticks)
    est = Estimator(robot, load_estimator_params())
    cur = {"i": 0}

    def setup(i: int) -> None:
        cur["i"] = i % n

    def tick() -> None:
        k = ticks[cur["i"]]
        est.step(k.t, k.acc, k.gyr, k.q, k.dq, k.contacts, k.phase)

    pm = est.model
    pd = pm.createData()
    fids = [pm.getFrameId(f"{pt}_{leg}") for leg in "rl" for pt in ("toe", "heel", "mid", "ankle")]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    qb = np.zeros(pm.nq)
    qb[6] = 1.0
    vb = np.zeros(pm.nv)

    def pinocchio_calls() -> None:
        k = ticks[cur["i"]]
        qb[7:] = k.q
        vb[3:6] = k.gyr
        vb[6:] = k.dq
        pin.forwardKinematics(pm, pd, qb, vb)
        pin.updateFramePlacements(pm, pd)
        for f in fids:
            pd.oMf[f].translation
            pin.getFrameVelocity(pm, pd, f, lwa)
        pin.centerOfMass(pm, pd, qb, vb, False)

    gc.collect()
    gc.disable()
    try:
        res, base, ratio = time_pair(tick, pinocchio_calls, n=n, warmup=200, setup=setup)
    finally:
        gc.enable()
    res["target_p99_us"] = 40.0
    return {"states": n, "states_source": source, "recorded": describe(ticks), "estimator_tick": res,
            "estimator_pinocchio_calls": base, "estimator_tick_over_pinocchio_calls": ratio}
