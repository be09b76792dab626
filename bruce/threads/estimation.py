"""Estimation process: the complementary-filter estimator (:mod:`bruce.control.estimator`) over the blackboard."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.estimator import Estimator, load_estimator_params
from bruce.shm.schemas import STATE
from bruce.threads.component import Component
from bruce.threads.records import state_to_record


class EstimationComponent(Component):
    name = "estimation"
    inputs = ("sense", "joints", "plan")
    outputs = ("state",)
    trigger = "sense"

    def __init__(self, robot: RobotConfig) -> None:
        self.est = Estimator(robot, load_estimator_params())
        self.rec = STATE.zeros()

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        s, j, p = inputs["sense"], inputs["joints"], inputs["plan"]
        phase = int(p["phase"])
        o = self.est.step(t, s["accel"], s["gyro"], j["q"], j["dq"], s["contacts"].astype(bool), phase_hint=phase)
        state_to_record(o, self.rec, phase)
        return {"state": self.rec}
