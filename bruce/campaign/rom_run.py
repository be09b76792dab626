"""One campaign run on the reduced-order walker (``[campaign] model = "rom"``): the same sampled inputs as the full
robot's run, through :func:`bruce.control.rom.sim.simulate` (LIP + the same footstep planner, the same gait set
``bruce.<gait>`` of ``config/gait.toml``), as a row with the full robot's keys.

What maps and what does not (a run that cannot be mapped is a :class:`UserError`, checked when the file is parsed):

- The scenario must be one constant walking command from t = 0 without yaw rate (``walk`` with ``vx``/``vy``): the
  walker starts on the nominal periodic gait of that velocity in right stance at t = 0 (the full robot starts from
  standing and walks from t = 0, so the step phase at a given push time differs; the push times are uniform over
  many steps, so the phase distributions are the same).
- At most one push, on the torso (the walker is a point mass: the push acts on its CoM).
- Flat ground, no sensor faults.
- ``dt``, ``fall_factor`` and ``recovery_tol`` are the ``[rom.experiment]`` table's (``config/gait.toml``); "fell"
  is :mod:`bruce.control.rom.sim`'s definition (the DCM left every viable state), not the full robot's tilt rule.

Heading frame = world here (the walker goes along +x): push angles mean the same as on the full robot.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bruce.control.dcm.params import GaitParams, experiment_table, load_gait
from bruce.control.gaits import load_style
from bruce.control.rom.experiments import Experiment
from bruce.control.rom.sim import Push as RomPush
from bruce.control.rom.sim import RomResult, simulate
from bruce.errors import UserError
from bruce.sim.scenario import Scenario

MODELS = ("full", "rom")
"""``[campaign] model``: the full robot in MuJoCo (the inline runner) or the reduced-order walker."""

JUDGE_AFTER_S = 2.0
"""A push is survived if the walker has not fallen within this long after its end (as the full robot's metrics)."""


def rom_setup(scen: Scenario, gait: str, preview: int | None = None) -> tuple[GaitParams, Experiment,
                                                                              RomPush | None]:
    """The gait set, experiment and push of a run's scenario on the reduced-order walker (:class:`UserError` if the
    scenario is not one the walker can run: see the module docstring)."""
    walks = [c for c in scen.commands if c.walk]
    if len(scen.commands) != 1 or len(walks) != 1 or walks[0].t > 0.0:
        raise UserError(f"model rom: scenario {scen.name!r} is not one walking command from t = 0 (the reduced-order "
                        "walker walks at one velocity: use scenario = \"walk\" with vx/vy)")
    cmd = walks[0]
    if cmd.yaw_rate != 0.0:
        raise UserError("model rom: the reduced-order walker does not turn (yaw_rate must be 0)")
    if scen.terrain != "flat" or scen.sensor_faults:
        raise UserError("model rom: flat ground and no sensor faults only")
    if len(scen.pushes) > 1:
        raise UserError(f"model rom: at most one push per run ({len(scen.pushes)} given)")
    name = gait.removeprefix("bruce.")
    if load_style(f"bruce.{name}").kind != "biped":
        raise UserError(f"model rom: gait {name!r} is not a biped gait (the walker has two point feet)")
    params = load_gait(f"bruce.{name}", **({} if preview is None else {"preview": int(preview)}))
    base = Experiment.from_table(experiment_table("rom"))
    exp = Experiment(velocity=(float(cmd.vx), float(cmd.vy)), dt=base.dt, duration=float(scen.duration),
                     fall_factor=base.fall_factor, recovery_tol=base.recovery_tol,
                     push_time=scen.pushes[0].t if scen.pushes else 0.0,
                     push_duration=scen.pushes[0].duration if scen.pushes else 0.0)
    exp.validate()
    push = None
    if scen.pushes:
        p = scen.pushes[0]
        if p.body != "torso":
            raise UserError(f"model rom: pushes on the torso only (the walker is a point mass), got {p.body!r}")
        a = math.radians(p.angle_deg)
        push = RomPush(p.force * np.array([math.cos(a), math.sin(a)]), p.t, p.duration)
    return params, exp, push


def rom_phase(res: RomResult, t_push: float) -> tuple[float | None, int | None]:
    """``(fraction of the current step elapsed [0, 1], stance leg 0 right / 1 left)`` at ``t_push``, as
    :func:`bruce.campaign.run.push_phase` (``(None, None)`` if the run ended before the push)."""
    if not len(res.t) or t_push > res.t[-1]:
        return None, None
    k = int(np.searchsorted(res.t, t_push, side="right")) - 1
    k = max(k, 0)
    tds = [s["t"] for s in res.steps if s["t"] <= t_push]
    t0 = tds[-1] if tds else 0.0
    T = float(res.T_s[k] + res.T_f[k])
    frac = float(np.clip((t_push - t0) / T, 0.0, 1.0)) if T > 0 else 0.0
    return frac, int(res.leg[k])


def rom_row(scen: Scenario, gait: str, preview: int | None = None) -> dict[str, Any]:
    """The ``sim.*`` and ``phase.*`` columns of one run on the reduced-order walker (keys as the full robot's where
    they mean the same: ``sim.fell``, ``sim.t_fell``, ``sim.pushes.0.*``, ``sim.steps``, ``sim.mean_velocity``...)."""
    params, exp, push = rom_setup(scen, gait, preview)
    res = simulate(params, exp.velocity, push, exp.duration, exp.dt, fall_factor=exp.fall_factor)
    out: dict[str, Any] = {"sim.scenario": scen.name, "sim.model": "rom", "sim.gait": params.name,
                           "sim.preview": int(preview if preview is not None else params.preview),
                           "sim.fell": bool(res.fell), "sim.t_fell": res.t_fell, "sim.failure": None,
                           "sim.duration_s": float(res.t[-1]) if len(res.t) else 0.0, "sim.terrain": scen.terrain,
                           "sim.steps": len(res.steps), "sim.qp_solves": res.solve_count,
                           "sim.qp_failures": res.fail_count}
    span = res.t[-1] - res.t[0] if len(res.t) > 1 else 0.0
    v = (res.c[-1] - res.c[0]) / span if span > 0 else np.zeros(2)
    out.update({"sim.mean_velocity.0": float(v[0]), "sim.mean_velocity.1": float(v[1]), "sim.mean_velocity.2": 0.0,
                "sim.distance_m": float(np.linalg.norm(res.c[-1] - res.c[0])) if len(res.t) else 0.0})
    for i, p in enumerate(scen.pushes):
        applied = bool(len(res.t) and res.t[-1] >= p.t)
        judge = p.t + p.duration + JUDGE_AFTER_S
        survived = applied and not (res.fell and res.t_fell is not None and res.t_fell <= judge)
        out.update({f"sim.pushes.{i}.t": p.t, f"sim.pushes.{i}.force": p.force, f"sim.pushes.{i}.angle": p.angle_deg,
                    f"sim.pushes.{i}.duration": p.duration, f"sim.pushes.{i}.body": p.body,
                    f"sim.pushes.{i}.applied": applied, f"sim.pushes.{i}.survived": bool(survived)})
        after = res.t >= p.t
        if np.any(after):
            out[f"sim.pushes.{i}.max_dcm_offset"] = float(np.max(np.linalg.norm(res.xi[after] - res.p[after], axis=1)))
        frac, leg = rom_phase(res, p.t)
        out[f"phase.{i}.fraction"], out[f"phase.{i}.stance"] = frac, leg
    return out
