"""Chapter 2 kinematic demos as components over the blackboard (issue 10): they replace the high and low levels.

``seesaw``: :class:`~bruce.control.seesaw.SeesawBalancer` (IMU-estimated board orientation, leg IK, joint PD).
``openloop``: :class:`~bruce.control.openloop.OpenLoopWalker` (LIP pattern generator tracked by IK alone).
Both read the estimator's ``state`` (and ``joints``) and write ``command_joints`` (PD mode, no feed-forward torque).
A scenario selects them with ``extra = {"pipeline": "seesaw" | "openloop"}`` (:data:`DEMO_PIPELINES`); they run with
the inline runner only.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.openloop import OpenLoopWalker, load_openloop_params
from bruce.control.seesaw import SeesawBalancer, load_seesaw_gains
from bruce.control.wbc.command import MODE_PD
from bruce.shm.schemas import COMMAND_JOINTS
from bruce.threads.component import Component
from bruce.threads.stack import make_component

DEMO_PIPELINES = ("seesaw", "openloop")


class _IKComponent(Component):
    inputs = ("state", "joints")
    outputs = ("command_joints",)
    trigger = "state"
    deadline_s = 0.010

    def __init__(self) -> None:
        self.rec = COMMAND_JOINTS.zeros()
        self._t_prev: float | None = None

    def _command(self, t: float, q_ref: np.ndarray, dq_ref: np.ndarray, kp: float, kd: float,
                 tau_ff: np.ndarray | float = 0.0) -> dict[str, np.void]:
        r = self.rec
        r["mode"] = MODE_PD
        r["tau_ff"] = tau_ff
        r["q_ref"] = q_ref
        r["dq_ref"] = dq_ref
        r["kp"] = kp
        r["kd"] = kd
        r["deadline_ns"] = int(t * 1e9) + int(self.deadline_s * 1e9)
        return {"command_joints": r}

    def _dt(self, t: float) -> float:
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        return dt


class SeesawComponent(_IKComponent):
    name = "seesaw"

    def __init__(self, robot: RobotConfig) -> None:
        super().__init__()
        self.bal = SeesawBalancer(robot, load_seesaw_gains())

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        st, j = inputs["state"], inputs["joints"]
        dt = self._dt(t)
        if not self.bal.ready:
            self.bal.reset(j["q"], st["R_wb"])
        q = self.bal.step(dt, st["R_wb"], st["w_bb"])
        g = self.bal.gains
        tau = self.bal.gravity_torques(j["q"], st["R_wb"]) if g.gravity_ff else 0.0
        return self._command(t, q, np.zeros(10), g.joint_kp, g.joint_kd, tau)


class OpenLoopComponent(_IKComponent):
    name = "openloop"

    def __init__(self, robot: RobotConfig) -> None:
        super().__init__()
        self.walker = OpenLoopWalker(robot, load_openloop_params())

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        j = inputs["joints"]
        if not self.walker.ready:
            self.walker.reset(t, j["q"])
        q, dq = self.walker.step(t)
        return self._command(t, q, dq, self.walker.params.joint_kp, self.walker.params.joint_kd)


def make_demo_components(pipeline: str, robot: RobotConfig) -> list[Component]:
    """``[estimation, demo]`` for a demo pipeline name."""
    demo = {"seesaw": SeesawComponent, "openloop": OpenLoopComponent}[pipeline]
    return [make_component("estimation", robot), demo(robot)]
