"""Low-level process: the QP whole-body controller (:mod:`bruce.control.wbc`) over the blackboard."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.arm_swing import ArmSwing, load_arm_behaviour
from bruce.control.locked_arms import LockedArms
from bruce.control.wbc import WbcReferences, WholeBodyController, load_wbc_params
from bruce.control.wbc.command import MODE_DAMPING
from bruce.enums import WalkMode
from bruce.model.arms import load_arms
from bruce.shm.schemas import COMMAND_JOINTS
from bruce.threads.component import Component
from bruce.threads.records import PlanReferences, StateView, command_to_record


class LowLevelComponent(Component):
    name = "low_level"
    inputs = ("state", "plan")
    outputs = ("command_joints",)
    trigger = "plan"

    def __init__(self, robot: RobotConfig, deadline_s: float = 0.010) -> None:
        self.wbc = WholeBodyController(robot, load_wbc_params())
        self.view = StateView()
        self.ref = WbcReferences()
        self.plan_to_references = PlanReferences()   # records.plan_to_references, bit for bit (#22)
        self.rec = COMMAND_JOINTS.zeros()
        self.deadline_ns = int(deadline_s * 1e9)
        # arm bodies with the swing on (#25): the WBC's locked arms follow the swing posture the driver asks of the
        # servos (the same rule from the same plan); otherwise (lumped arms, or held) the model is never touched
        self.robot = robot
        self.arm_swing: ArmSwing | None = None
        arms = load_arms(robot) if robot.arms else None
        swing = load_arm_behaviour().swing if arms is not None and arms.bodies else None
        if arms is not None and swing is not None and swing.enabled:
            self.arm_swing = ArmSwing(swing, arms)
            self.locked_arms = LockedArms(robot, arms, swing.model_tol_rad)
        self._t_prev: float | None = None

    def follow_arms(self, t: float, plan: np.void) -> None:
        """Move the WBC model's locked arms to ``hold`` + the swing offsets of ``plan`` at time ``t`` [s]."""
        if self.arm_swing is None:
            return
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        off = self.arm_swing.step(plan, dt)
        self.locked_arms.apply(self.wbc.dyn.model, self.locked_arms.arms.hold + off)

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        st = self.view.load(inputs["state"])
        plan = inputs["plan"]
        self.plan_to_references(plan, st, self.ref)
        self.follow_arms(t, plan)
        c = self.wbc.step(t, st, self.ref)
        command_to_record(c, self.rec, int(t * 1e9) + self.deadline_ns)
        if int(plan["mode"]) == WalkMode.DAMPING:   # operator asked for damping / e-stop
            self.rec["mode"] = MODE_DAMPING
        return {"command_joints": self.rec}

    def safe_outputs(self, tick: int, t: float) -> dict[str, np.void]:
        rec = COMMAND_JOINTS.zeros()
        rec["mode"] = MODE_DAMPING
        return {"command_joints": rec}
