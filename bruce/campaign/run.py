"""One campaign run on a worker: the ``bruce sim`` scenario of a run's inputs with the inline runner, as a flat row.

The inline runner is one process and deterministic (no blackboard, no shared memory, no child processes), so a run's
row outside ``wall_s``/``worker`` is a pure function of its inputs whichever worker runs it.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import time
import traceback
from dataclasses import replace
from collections.abc import Callable
from typing import Any

import numpy as np

from bruce.campaign.rom_run import rom_row
from bruce.config import load_robot
from bruce.control.gaits import GAIT_NAMES
from bruce.errors import UserError
from bruce.sim.settings import load_sim_settings
from bruce.sim.terrain import TERRAINS
from bruce.threads.simrun import build_scenario, run_inline_scenario

VERSIONED = ("bruce", "numpy", "scipy", "numba", "osqp", "pin", "mujoco")
"""Packages whose versions go into every row (the numbers of a run depend on them)."""


def sim_args(fixed: dict[str, Any], inputs: dict[str, Any]) -> argparse.Namespace:
    """The ``bruce sim`` arguments of a run: the file's fixed options, overridden by the run's inputs; a sampled push
    (``push_*``) is added to the fixed ones as ``T:F:ANGLE:DUR[:BODY]`` (``push_body``, a ``[grid]`` key)."""
    v = {**fixed, **{k: x for k, x in inputs.items() if k not in ("push_force", "push_angle", "push_time",
                                                                    "push_duration", "push_body",
                                                                    "terrain_seed", "push_seed")}}
    gait = v.get("gait")
    if gait is not None and gait.removeprefix("bruce.") not in GAIT_NAMES:
        raise UserError(f"unknown gait {gait!r} (known: {', '.join(GAIT_NAMES)})")
    if v.get("terrain") is not None and v["terrain"] not in TERRAINS:
        raise UserError(f"unknown terrain {v['terrain']!r} (choose from {', '.join(TERRAINS)})")
    pushes = list(v.get("push") or [])
    if "push_force" in inputs:
        # repr() of a float round-trips exactly: the push is the sampled one to the bit
        pushes.append(":".join(repr(float(x)) for x in (inputs["push_time"], inputs["push_force"],
                                                         inputs["push_angle"],
                                                         inputs.get("push_duration", 0.1)))
                      + (f":{inputs['push_body']}" if "push_body" in inputs else ""))
    return argparse.Namespace(scenario=v.get("scenario"), duration=v.get("duration"), vx=v.get("vx"),
                              vy=v.get("vy"), yaw_rate=v.get("yaw_rate"), push=pushes, terrain=v.get("terrain"),
                              gait=gait.removeprefix("bruce.") if gait else None,
                              sensor_fault=list(v.get("sensor_fault") or []),
                              random_pushes=v.get("random_pushes"), seed=int(inputs.get("push_seed", 0)))


def build_run_scenario(fixed: dict[str, Any], inputs: dict[str, Any]):
    """The :class:`bruce.sim.scenario.Scenario` of a run (:class:`UserError` if the options do not make one)."""
    return build_scenario(sim_args(fixed, inputs))


def flatten(prefix: str, x: Any, out: dict[str, Any]) -> None:
    """Scalars of a nested JSON-like value as ``prefix.key.index`` columns (numpy scalars to plain Python)."""
    if isinstance(x, dict):
        for k, v in x.items():
            flatten(f"{prefix}.{k}", v, out)
    elif isinstance(x, (list, tuple, np.ndarray)):
        for i, v in enumerate(list(x)):
            flatten(f"{prefix}.{i}", v, out)
    elif isinstance(x, (np.bool_, bool)):
        out[prefix] = bool(x)
    elif isinstance(x, (np.integer, int)):
        out[prefix] = int(x)
    elif isinstance(x, (np.floating, float)):
        out[prefix] = float(x)
    else:
        out[prefix] = x


def push_phase(log: dict[str, np.ndarray], t_push: float) -> tuple[float | None, int | None]:
    """Gait phase at a push from the driver's log: ``(fraction of the current step elapsed [0, 1], stance leg)``
    (stance -1 double support, 0 right, 1 left); ``(None, None)`` if the run ended before the push, fraction
    ``None`` before the first step began."""
    t = log["t"]
    if not len(t) or t_push > t[-1]:
        return None, None
    k = int(np.searchsorted(t, t_push))
    steps = log["steps_plan"]
    starts = np.flatnonzero(np.diff(steps[: k + 1]) != 0)
    if not len(starts):         # no step has started yet (standing, or the first step): no phase
        return None, int(log["stance_plan"][k])
    t0 = t[starts[-1] + 1]
    T = float(log["T_step_plan"][k])
    frac = float(np.clip((t_push - t0) / T, 0.0, 1.0)) if T > 0 else 0.0
    return frac, int(log["stance_plan"][k])


def versions() -> dict[str, str]:
    out = {}
    for p in VERSIONED:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = ""
    return out


def preview_hook(preview: int | None) -> Callable[[Any], Any] | None:
    """The ``wrap`` of :func:`bruce.threads.simrun.run_inline_scenario` that makes the walking controller plan
    ``preview`` steps (``bruce sim --preview``; ``None``: the gait set's)."""
    if preview is None:
        return None

    def wrap(comp: Any) -> Any:
        if getattr(comp, "name", "") == "high_level" and hasattr(comp, "walk"):
            comp.walk.set_preview(int(preview))
        return comp

    return wrap


def run_one(index: int, seed: int, fixed: dict[str, Any], inputs: dict[str, Any],
            model: str = "full") -> dict[str, Any]:
    """Run ``index`` of a campaign as one row, on the full robot (``model`` ``"full"``: the inline runner) or on the
    reduced-order walker (``"rom"``: :mod:`bruce.campaign.rom_run`). A run that raises is a row with ``status =
    "failed"`` and the error (never an exception out of here: the row is the record of the run)."""
    row: dict[str, Any] = {"run": index, "seed": seed}
    for k, v in inputs.items():
        row[f"in.{k}"] = v
    t0 = time.perf_counter()
    try:
        scen = build_run_scenario(fixed, inputs)
        if model == "rom":
            row.update(rom_row(scen, sim_args(fixed, inputs).gait or "walk", fixed.get("preview")))
            row["status"], row["error"], row["survived"] = "ok", None, not row["sim.fell"]
        else:
            _run_full(fixed, inputs, scen, row)
    except Exception as e:        # the run's failure is data: recorded in its row, the campaign goes on
        row["status"], row["error"], row["survived"] = "failed", f"{type(e).__name__}: {e}", None
        row["traceback"] = traceback.format_exc(limit=8)
    row["wall_s"] = time.perf_counter() - t0
    for k, v in versions().items():
        row[f"versions.{k}"] = v
    return row


def _run_full(fixed: dict[str, Any], inputs: dict[str, Any], scen: Any, row: dict[str, Any]) -> None:
    """The full robot's run (the inline runner) into ``row``."""
    settings = load_sim_settings()
    if "terrain_seed" in inputs:
        terr = {k: dict(v) if isinstance(v, dict) else v for k, v in settings.terrain.items()}
        terr[scen.terrain] = {**terr.get(scen.terrain, {}), "seed": int(inputs["terrain_seed"])}
        settings = replace(settings, terrain=terr)
    drv, summary = run_inline_scenario(load_robot(), scen, settings=settings,
                                       gait=(sim_args(fixed, inputs).gait or "walk"),
                                       wrap=preview_hook(fixed.get("preview")))
    summary.pop("timing", None)
    flatten("sim", summary, row)
    log = drv.log.arrays()
    for i, p in enumerate(summary["pushes"]):
        frac, leg = push_phase(log, p["t"])
        row[f"phase.{i}.fraction"], row[f"phase.{i}.stance"] = frac, leg
    row["status"], row["error"] = "ok", None
    row["survived"] = not summary["fell"]
