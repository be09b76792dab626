"""Estimation process: the complementary-filter estimator (:mod:`bruce.control.estimator`) over the blackboard."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.kalman import make_estimator
from bruce.control.sensor_health import SensorHealth, load_sensor_health_params
from bruce.shm.schemas import STATE
from bruce.threads.component import Component
from bruce.threads.records import state_to_record


class EstimationComponent(Component):
    name = "estimation"
    inputs = ("sense", "joints", "plan")
    outputs = ("state",)
    trigger = "sense"

    def __init__(self, robot: RobotConfig, gait: str) -> None:
        # config/estimator.toml kind: complementary (default) or kalman; the gait gives the DCM's LIP height
        self.est = make_estimator(robot, gait)
        self.health = SensorHealth(load_sensor_health_params())
        self._zero3 = np.zeros(3)
        self.rec = STATE.zeros()

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        s, j, p = inputs["sense"], inputs["joints"], inputs["plan"]
        phase = int(p["phase"])
        contacts = s["contacts"].astype(bool)
        gyro = s["gyro"] if s["imu_fresh"] else self._zero3    # stale IMU: hold the orientation, do not integrate
        o = self.est.step(t, s["accel"], gyro, j["q"], j["dq"], contacts, phase_hint=phase)
        state_to_record(o, self.rec, phase)
        self.rec["sensor_faults"] = self.health.update(t, bool(s["imu_fresh"]), int(s["t_sample_ns"]), contacts, o.p_wc)
        self.rec["imu_lost"] = self.health.imu_lost
        return {"state": self.rec}
