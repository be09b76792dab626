"""High-level process: the walking state machine and DCM footstep planner (:mod:`bruce.control.walking`)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.walking import OperatorCommand, WalkingController
from bruce.control.walking_params import load_walking_params
from bruce.enums import UserMode
from bruce.shm.schemas import PLAN, USER, RecordGuard
from bruce.threads.component import Component
from bruce.threads.records import PlanWriter, StateView, user_to_command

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
        self.write_plan = PlanWriter()   # walking_to_plan through views of self.rec (#22)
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
        self.write_plan(w, self.rec)
        self.rec["input_faults"] = self.user_guard.faults
        return {"plan": self.rec}
