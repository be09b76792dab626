"""Footstep-planner re-plan timing: one FootstepPlanner.update (QP update + OSQP solve) per call, N = 1, 2, 3, 5.

The inputs are a recorded reduced-order walk with the gait set (default ``bruce.walk``, the robot's 500 Hz case)
including a lateral push, so every call sees a new state; ticks inside the cut-off window (plan frozen, no solve)
are skipped, so every timed call solves a QP. The garbage collector is disabled while timing (as in the real-time
loops). Extra figures per case: ``cpu_p50_us``/``cpu_p99_us`` (the same calls timed with the thread CPU clock, which
excludes preemption by other processes: on a shared 2-core machine the wall-clock p99 is dominated by it), mean OSQP
iterations, solved fraction, failures.

In-run baseline per N, ``qp_nN_osqp_calls``: OSQP's own calls alone (``update_data_vec`` + ``update_data_mat`` +
``solve`` of the extension object) on the very values the planner pushed at that call (recorded in an untimed pass),
on a second solver warm-started through the same sequence, timed alternately with the planner call
(:func:`bruce.bench.harness.time_pair`); ``qp_nN_over_osqp_calls`` is the ratio (p50, p99, CPU clock): what the
planner's Python/numba work (input checks, assembly, plan record) adds on top of the solver.
"""

from __future__ import annotations

import argparse
import gc
from typing import Any

import numpy as np

from bruce import GRAVITY
from bruce.bench.harness import time_pair
from bruce.control.dcm.params import load_gait


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gait", default="bruce.walk", help="gait set (default bruce.walk)")
    p.add_argument("--n", type=int, default=5000, help="timed calls per case (default 5000)")
    p.add_argument("--fixed-timing", action="store_true", help="benchmark the fixed-timing QP")


def _record(params: Any, N: int, fixed: bool) -> list[tuple]:
    from bruce.control.dcm.footstep_qp import FootstepPlanner
    from bruce.control.rom.sim import Push, simulate

    calls: list[tuple] = []

    class Rec(FootstepPlanner):
        def update(self, *a: Any, **k: Any):  # type: ignore[override]
            plan = super().update(*a, **k)
            if plan.status == "solved":
                calls.append(tuple(np.array(x, copy=True) if isinstance(x, np.ndarray) else x for x in a))
            return plan

    f = 0.3 * GRAVITY * params.mass
    pl = Rec(params, preview=N, fixed_timing=fixed)
    simulate(params, (0.1, 0.0), Push(np.array([0.0, f]), 1.0, 0.1), 4.0, 0.002, planner=pl)
    return calls


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bruce.control.dcm.footstep_qp import FootstepPlanner, FootstepQP

    params = load_gait(getattr(args, "gait", "bruce.walk"))
    n = int(getattr(args, "n", 5000))
    fixed = bool(getattr(args, "fixed_timing", False))
    out: dict[str, Any] = {"gait": params.name, "fixed_timing": fixed}
    for N in (1, 2, 3, 5):
        calls = _record(params, N, fixed)
        pl = FootstepPlanner(params, preview=N, fixed_timing=fixed)
        state = {"i": 0}
        iters: list[int] = []
        status: list[str] = []

        def setup(i: int) -> None:
            state["i"] = i % len(calls)

        def fn() -> None:
            plan = pl.update(*calls[state["i"]])
            iters.append(plan.iterations)
            status.append(plan.status)

        # the values each call pushes to OSQP (an untimed pass of a separate planner), for the baseline
        pushed: list[tuple[np.ndarray, ...]] = []
        rec = FootstepPlanner(params, preview=N, fixed_timing=fixed)
        q = rec.qp
        for a in calls:
            rec.update(*a)
            pushed.append((q._Px.copy(), q._Ax.copy(), q.q.copy(), q.l.copy(), q.u.copy()))
        ext = FootstepQP(N)._ext

        def osqp_calls() -> None:
            Px, Ax, qv, lv, uv = pushed[state["i"]]
            ext.update_data_vec(qv, lv, uv)
            ext.update_data_mat(Px, None, Ax, None)
            ext.solve()

        gc.collect()
        gc.disable()                     # as in the real-time loops (dependency-notes: gc.freeze/disable)
        try:
            res, base, ratio = time_pair(fn, osqp_calls, n=n, warmup=500, setup=setup)
        finally:
            gc.enable()
        res["mean_iterations"] = float(np.mean(iters))
        res["solved_fraction"] = float(np.mean([s == "solved" for s in status]))
        res["failures"] = pl.fail_count
        out[f"qp_n{N}"] = res
        out[f"qp_n{N}_osqp_calls"] = base
        out[f"qp_n{N}_over_osqp_calls"] = ratio
    out["targets_p99_us"] = {"qp_n3": 80.0}
    return out
