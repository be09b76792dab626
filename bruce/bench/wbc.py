"""Whole-body controller tick: model terms + task Jacobians + QP update + OSQP solve + torques + joint references.

Inputs: >= 10^4 recorded closed-loop states (:mod:`bruce.bench._lowlevel_states`; default: the full stack walking
at 0.3 m/s in MuJoCo), replayed in order into a fresh WholeBodyController so warm starts
see realistic successive problems. The garbage collector is disabled while timing (as in the real-time loops).
Cases: ``wbc_tick`` (the whole ``step``), ``wbc_model_terms`` (RobotDynamics.update alone), ``wbc_qp_solve``
(QP value update + solve + residual check alone). Extra figures: mean OSQP iterations, solver failures, and
``cpu_p50_us``/``cpu_p99_us`` of ``wbc_tick`` (thread CPU time: robust to preemption on the shared machine).
"""

from __future__ import annotations

import argparse
import gc
from typing import Any

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    from bruce.bench._lowlevel_states import add_state_arguments

    add_state_arguments(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from bruce.bench._lowlevel_states import describe, record_states, time_cpu
    from bruce.bench.harness import time_case
    from bruce.config import load_robot
    from bruce.control.wbc import WholeBodyController

    robot = load_robot()
    ticks, source = record_states(robot, float(getattr(args, "seconds", 25.0)), getattr(args, "states", "walk"))
    n = len(ticks)
    wbc = WholeBodyController(robot)
    cur = {"i": 0}
    iters: list[int] = []

    def setup(i: int) -> None:
        cur["i"] = i % n

    def tick() -> None:
        k = ticks[cur["i"]]
        c = wbc.step(k.t, k.est, k.ref)
        iters.append(c.status.solver_iterations)

    out: dict[str, Any] = {"states": n, "states_source": source, "recorded": describe(ticks)}
    gc.collect()
    gc.disable()
    try:
        out["wbc_tick"] = time_case(tick, n=n, warmup=200, setup=setup)
        iters_tick = iters[200:]
        fails = wbc.cmd.status.solver_failures
        out["wbc_tick"].update(time_cpu(tick, n, setup))
        dyn = wbc.dyn

        def model_terms() -> None:
            k = ticks[cur["i"]]
            dyn.update(k.est.q, k.est.v)

        out["wbc_model_terms"] = time_case(model_terms, n=n, warmup=200, setup=setup)
        # QP alone: re-assemble each recorded problem outside the timed region, then time update + solve
        ctl = WholeBodyController(robot)

        def qp_setup(i: int) -> None:
            k = ticks[i % n]
            ctl.step(k.t, k.est, k.ref)      # fills the QP matrices for state i (and solves once)

        out["wbc_qp_solve"] = time_case(ctl.qp.solve, n=min(n, 5000), warmup=100, setup=qp_setup)
    finally:
        gc.enable()
    out["wbc_tick"]["mean_osqp_iterations"] = float(np.mean(iters_tick))
    out["wbc_tick"]["p99_osqp_iterations"] = float(np.percentile(iters_tick, 99))
    out["wbc_tick"]["solver_failures"] = int(fails)
    out["wbc_tick"]["fallback_or_safety_ticks"] = int(wbc.cmd.status.fallback_ticks)
    out["wbc_tick"]["target_p99_us"] = 1000.0
    return out
