"""Whole-body controller tick: model terms + task Jacobians + QP update + OSQP solve + torques + joint references.

Inputs: >= 10^4 recorded closed-loop states (:mod:`bruce.bench._lowlevel_states`; default: the full stack walking
at 0.3 m/s in MuJoCo), replayed in order into a fresh WholeBodyController so warm starts
see realistic successive problems. The garbage collector is disabled while timing (as in the real-time loops).
Cases: ``wbc_tick`` (the whole ``step``), ``wbc_model_terms`` (RobotDynamics.update alone), ``wbc_qp_solve``
(QP value update + solve + residual check alone, re-solving the tick's own problem: warm, few iterations).
In-run baseline ``wbc_library_calls``: for the same recorded state, only the library calls a tick cannot avoid,
timed alternately with ``wbc_tick`` (:func:`bruce.bench.harness.time_pair`): pinocchio's crba, nonLinearEffects and
computeCentroidalMapTimeVariation, and OSQP's update_data_vec + update_data_mat + solve of the very QP the
controller built at that tick, on a second solver warm-started through the same sequence.
``wbc_tick_over_library_calls`` is the ratio (p50, p99, CPU clock): what the controller's own Python/numba work
adds on top of the two libraries. Extra figures: mean OSQP iterations, solver failures, and
``cpu_p50_us``/``cpu_p99_us`` (thread CPU time: robust to preemption on the shared machine).
"""

from __future__ import annotations

import argparse
import gc
from typing import Any

import numpy as np

from bruce.bench._lowlevel_states import add_state_arguments, describe, record_states
from bruce.bench.harness import time_case, time_pair
from bruce.config import load_robot


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_state_arguments(p)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import pinocchio as pin

    from bruce.control.wbc import WholeBodyController, load_wbc_params
    from bruce.control.wbc.qp import WbcQP

    robot = load_robot()
    ticks, source = record_states(robot, float(getattr(args, "seconds", 25.0)), getattr(args, "states", "walk"))
    n = len(ticks)
    wbc = WholeBodyController(robot, load_wbc_params())
    cur = {"i": 0}
    iters: list[int] = []

    def setup(i: int) -> None:
        cur["i"] = i % n

    def tick() -> None:
        k = ticks[cur["i"]]
        c = wbc.step(k.t, k.est, k.ref)
        iters.append(c.status.solver_iterations)

    # the QP data each tick pushes (one untimed pass of a separate controller), for the library-calls baseline
    rec = WholeBodyController(robot, load_wbc_params())
    qps: list[tuple[np.ndarray, ...]] = []
    for k in ticks:
        rec.step(k.t, k.est, k.ref)
        qp = rec.qp
        qps.append((qp._Px.copy(), qp._Ax.copy(), qp.q.copy(), qp.l.copy(), qp.u.copy()))
    p = wbc.params
    lib = WbcQP(p.mu, p.osqp, p.residual_check)
    ext = lib._ext if lib._ext is not None else lib.solver._solver
    pm = wbc.dyn.model
    pd = pm.createData()

    def library_calls() -> None:
        k = ticks[cur["i"]]
        Px, Ax, q, l, u = qps[cur["i"]]
        pin.crba(pm, pd, k.est.q)
        pin.nonLinearEffects(pm, pd, k.est.q, k.est.v)
        pin.computeCentroidalMapTimeVariation(pm, pd, k.est.q, k.est.v)
        ext.update_data_vec(q, l, u)
        ext.update_data_mat(Px, None, Ax, None)
        ext.solve()

    out: dict[str, Any] = {"states": n, "states_source": source, "recorded": describe(ticks)}
    gc.collect()
    gc.disable()
    try:
        out["wbc_tick"], out["wbc_library_calls"], out["wbc_tick_over_library_calls"] = time_pair(
            tick, library_calls, n=n, warmup=200, setup=setup)
        iters_tick = iters[200:]
        fails = wbc.cmd.status.solver_failures
        dyn = wbc.dyn

        def model_terms() -> None:
            k = ticks[cur["i"]]
            dyn.update(k.est.q, k.est.v)

        out["wbc_model_terms"] = time_case(model_terms, n=n, warmup=200, setup=setup)
        # QP alone: re-assemble each recorded problem outside the timed region, then time update + solve
        ctl = WholeBodyController(robot, load_wbc_params())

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
    out["wbc_tick"]["target_p99_us"] = 250.0
    return out
