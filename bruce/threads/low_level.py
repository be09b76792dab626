"""Low-level process: the QP whole-body controller (:mod:`bruce.control.wbc`) over the blackboard."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.wbc import WbcReferences, WholeBodyController, load_wbc_params
from bruce.control.wbc.command import MODE_DAMPING
from bruce.enums import WalkMode
from bruce.shm.schemas import COMMAND_JOINTS
from bruce.threads.component import Component
from bruce.threads.records import StateView, command_to_record, plan_to_references


class LowLevelComponent(Component):
    name = "low_level"
    inputs = ("state", "plan")
    outputs = ("command_joints",)
    trigger = "plan"

    def __init__(self, robot: RobotConfig, deadline_s: float = 0.010) -> None:
        self.wbc = WholeBodyController(robot, load_wbc_params())
        self.view = StateView()
        self.ref = WbcReferences()
        self.rec = COMMAND_JOINTS.zeros()
        self.deadline_ns = int(deadline_s * 1e9)

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        st = self.view.load(inputs["state"])
        plan = inputs["plan"]
        plan_to_references(plan, st, self.ref)
        c = self.wbc.step(t, st, self.ref)
        command_to_record(c, self.rec, int(t * 1e9) + self.deadline_ns)
        if int(plan["mode"]) == WalkMode.DAMPING:   # operator asked for damping / e-stop
            self.rec["mode"] = MODE_DAMPING
        return {"command_joints": self.rec}

    def safe_outputs(self, tick: int, t: float) -> dict[str, np.void]:
        rec = COMMAND_JOINTS.zeros()
        rec["mode"] = MODE_DAMPING
        return {"command_joints": rec}
