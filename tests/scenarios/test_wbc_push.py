"""Closed loop in MuJoCo: BRUCE stands through a 5 N, 0.1 s push on the torso in each of four directions."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.rotations import log3
from bruce.sim.driver import Push
from tests.mj_harness import Loop


@pytest.mark.parametrize("angle_deg", [0.0, 90.0, 180.0, -90.0])
def test_survives_push(robot, angle_deg):
    loop = Loop(robot, pushes=(Push(t=1.0, force=5.0, angle_deg=angle_deg, duration=0.1),))
    log = loop.run(3.0)
    tilt = np.degrees([np.linalg.norm(log3(R)) for R in log["R_true"]])
    assert tilt.max() < 5.0
    c = log["com_true"]
    during = (log["t"] > 1.0) & (log["t"] < 1.6)
    # the push did move the CoM (the test is not vacuous) in the push direction ...
    a = np.radians(angle_deg)
    d = (c[during, :2] - c[0, :2]) @ np.array([np.cos(a), np.sin(a)])
    assert d.max() > 0.003
    # ... and the controller brought it back, without the feet moving
    assert np.linalg.norm(c[-1] - c[0]) < 0.01
    feet = log["feet_true"]
    settled = log["t"] > 0.5
    assert np.abs(feet[settled] - feet[settled][0]).max() < 0.005
    assert not np.any(log["fallback"])
