"""Balance-gain benchmarks: the 5-link biped's 12 objectives on the N = 5 grid, and one gain-monitor tick."""

from __future__ import annotations

import argparse

import numpy as np

from bruce.bench.harness import time_case
from bruce.config import load_robot


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grid-runs", type=int, default=15, help="timed runs of biped5_grid5 (default 15)")
    p.add_argument("--ticks", type=int, default=5000, help="timed monitor ticks (default 5000)")


def run(args) -> dict:
    from bruce.analysis import biped5 as B
    from bruce.analysis.monitor import GainMonitor

    cfg = B.load_biped5()
    p = B.baseline_params()
    out: dict[str, object] = {}
    res = {}

    def grid() -> None:
        res["r"] = B.grid_objectives(p, 5, cfg)  # 4 gains x 3 rows x 3 norms over 78,125 poses

    case = time_case(grid, n=max(1, int(args.grid_runs)), warmup=2)
    r = res["r"]
    case.update({"poses": r.n_poses, "objectives": 12, "norms_per_objective": 3, "n_singular_pinv": r.n_singular,
                 "per_pose_us": case["p50_us"] / r.n_poses})
    out["biped5_grid5"] = case

    robot = load_robot()
    mon = GainMonitor(robot)
    rng = np.random.default_rng(0)
    lo, hi = np.tile(robot.joints.lower, 2), np.tile(robot.joints.upper, 2)
    n = max(1, int(args.ticks))
    thetas = lo + (0.2 + 0.6 * rng.random((n + 200, 10))) * (hi - lo)
    quats = np.column_stack([0.05 * rng.normal(size=(n + 200, 3)), np.ones(n + 200)])
    k = [0]

    def setup(i: int) -> None:
        k[0] = i

    def tick() -> None:
        mon.compute(quats[k[0]], thetas[k[0]])  # both stance legs: 2 x (4 gain matrices + 36 norms)

    out["bruce_monitor_tick"] = time_case(tick, n=n, warmup=200, setup=setup)
    return out
