"""High-level process: the walking state machine and DCM footstep planner (:mod:`bruce.control.walking`)."""

from __future__ import annotations

import os
from dataclasses import fields
from typing import Mapping

import numpy as np

from bruce.config import RobotConfig, check_keys, load_toml, number
from bruce.control.walking import OperatorCommand, WalkingController, WalkingParams
from bruce.enums import LEGS, UserMode
from bruce.errors import ConfigError
from bruce.shm.schemas import PLAN, USER, RecordGuard
from bruce.threads.component import Component
from bruce.threads.records import StateView, user_to_command, walking_to_plan

WALKING_RANGES: dict[str, tuple[float, float]] = {
    "shift_time": (0.0, 5.0), "shift_fraction": (0.0, 1.0), "settle_time": (0.0, 5.0), "vx_max": (0.0, 2.0),
    "vy_max": (0.0, 2.0), "yaw_rate_max": (0.0, 10.0), "early_touchdown": (0.0, 0.5), "velocity_ki": (0.0, 2.0),
    "velocity_corr_max": (0.0, 2.0), "velocity_err_gate": (0.0, 2.0), "flight_timeout": (0.0, 1.0),
    "dcm_filter_tc": (0.0, 1.0), "landing_blank": (0.0, 1.0), "landing_predict": (0.0, 1.0),
    "landing_predict_speed": (0.0, 10.0)}
"""Accepted range of each number of ``config/walking.toml`` [s, m/s, rad/s, 1]: what the state machine can run
with (a negative time or a 1e9 m/s clamp is a typo, not a tuning)."""


def load_walking_params(path: str | None = None) -> WalkingParams:
    """``config/walking.toml`` -> :class:`WalkingParams`: an unknown key, a non-number or a value out of
    :data:`WALKING_RANGES` is a ConfigError naming the file and the key (#19)."""
    where = os.path.basename(path) if path else "walking.toml"
    d = check_keys(load_toml(path or "walking"), [f.name for f in fields(WalkingParams)], where)
    for k in d:
        if k == "first_stance":
            if d[k] not in LEGS:
                raise ConfigError(f"{where}.first_stance: must be one of {', '.join(LEGS)}, got {d[k]!r}")
        else:
            lo, hi = WALKING_RANGES[k]
            number(d, k, where, lo=lo, hi=hi)
    return WalkingParams(**d)


class HighLevelComponent(Component):
    name = "high_level"
    inputs = ("state", "user")
    outputs = ("plan",)
    trigger = "state"

    def __init__(self, robot: RobotConfig, gait: str = "walk") -> None:
        self.walk = WalkingController.from_config(gait, load_walking_params(), a5=robot.kin.a5)
        self.view = StateView()
        self.cmd = OperatorCommand()
        self.rec = PLAN.zeros()
        self.user_guard = RecordGuard(USER)  # a NaN or out-of-range user record never reaches the planner (#19)

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        st = self.view.load(inputs["state"])
        user_to_command(self.user_guard.accept(inputs["user"]), self.cmd)
        rec = inputs["state"]
        if int(rec["sensor_faults"]):
            self.cmd.walk = False          # a sensor fault: stop walking, balance (bruce.control.sensor_health)
        if int(rec["imu_lost"]):
            self.cmd.mode = int(UserMode.DAMPING)  # orientation unknown: damp
        w = self.walk.step(t, st, self.cmd)
        walking_to_plan(w, self.rec)
        self.rec["input_faults"] = self.user_guard.faults
        return {"plan": self.rec}
